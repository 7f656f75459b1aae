"""Raw Dynamixel readings to SI, per sample: :func:`decode_readings`.

Each register column goes through :mod:`dynamics.servo` at once (sample by
sample only when it holds a bad value); a value the register cannot hold, a
NaN, or a time that does not move forward makes its sample bad, either raised
(naming the first such sample and its field) or dropped and listed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dynamics.exceptions import DynamicsError
from dynamics.servo import ServoSpec

from .exceptions import BadSample


@dataclass(frozen=True)
class DecodedReadings:
    """What :func:`decode_readings` made of the registers (every sample).

    Attributes:
        keep: (N,) samples that are good.
        q: Joint angles (N, nq) [rad]. tau: Torques (N, nq) [N·m], servo
            sense. fraction: Load as a signed fraction of stall torque
            (N, nq). speed: Joint speeds (N, nq) [rad/s] (0 if not read).
        dropped: (index, field, reason) of every bad sample.
    """

    keep: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    fraction: np.ndarray
    speed: np.ndarray
    dropped: list


def decode_readings(
    t: np.ndarray,
    servos: Sequence[ServoSpec],
    ticks: np.ndarray,
    loads: np.ndarray,
    field_name: str,
    volts: np.ndarray,
    speeds: np.ndarray | None,
    on_bad: str,
) -> DecodedReadings:
    """Decode the readings; raise on the first bad sample or drop and list them.

    Args:
        t: Times (N,) [s]. servos: One spec per joint. ticks: Present
            Position (N, nq). loads: ROS load fractions or Present Load
            registers (N, nq), as ``field_name`` says (``"load"`` or
            ``"load_register"``). volts: Supply (N,) [V]. speeds: Present
            Speed registers (N, nq) or None. on_bad: ``"raise"`` or ``"drop"``.
    """
    n, nq = ticks.shape
    q, tau, fraction = (np.full((n, nq), np.nan) for _ in range(3))
    speed = np.zeros((n, nq))
    bad = np.zeros(n, dtype=bool)
    dropped = []

    def column(convert, name, *columns):
        """``convert(*columns)`` over the samples not yet bad, at once; only if
        that fails, sample by sample (NaN where a sample is bad)."""
        ok = ~bad
        out = np.full(n, np.nan)
        if not ok.any():
            return out
        try:
            out[ok] = convert(*(c[ok] for c in columns))
            return out
        except DynamicsError:
            pass
        for k in np.flatnonzero(ok):
            try:
                out[k] = convert(*(c[k] for c in columns))
            except DynamicsError as exc:
                dropped.append((int(k), name, str(exc)))
                bad[k] = True
        return out

    for j, servo in enumerate(servos):
        q[:, j] = column(servo.ticks_to_rad, f"position_ticks[{j}]", ticks[:, j])
        to_fraction = (
            servo.ros_load_to_fraction
            if field_name == "load"
            else servo.load_register_to_fraction
        )
        load_name = f"{field_name}[{j}]"
        fraction[:, j] = column(to_fraction, load_name, loads[:, j])
        if speeds is not None:
            speed[:, j] = column(
                servo.speed_register_to_rad_s, f"speed_register[{j}]", speeds[:, j]
            )
        # the supply is per sample too: a bad one drops its sample, named by
        # the load it scales
        tau[:, j] = column(servo.fraction_to_torque, load_name, fraction[:, j], volts)
    for k in np.flatnonzero(~np.isfinite(t)):
        dropped.append((int(k), "t", "NaN or inf"))
        bad[k] = True
    if dropped and on_bad == "raise":
        k, name, reason = min(dropped)
        raise BadSample(k, name, None, reason)
    keep = ~bad
    # time must increase over the kept samples: drop what goes backwards
    last = -np.inf
    for k in np.flatnonzero(keep):
        if t[k] <= last:
            if on_bad == "raise":
                raise BadSample(k, "t", t[k], f"not after the previous {last!r} s")
            keep[k] = False
            dropped.append((int(k), "t", f"not after the previous {last!r} s"))
        else:
            last = t[k]
    return DecodedReadings(keep, q, tau, fraction, speed, dropped)

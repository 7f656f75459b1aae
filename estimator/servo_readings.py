"""Raw Dynamixel readings to SI, sample by sample: :func:`decode_readings`.

Each register value goes through :mod:`dynamics.servo`; a value the register
cannot hold, a NaN, or a time that does not move forward makes its sample
bad, either raised (naming the sample and the field) or dropped and listed.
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
    """Decode every sample; raise on the first bad one or drop and list them.

    Args:
        t: Times (N,) [s]. servos: One spec per joint. ticks: Present
            Position (N, nq). loads: ROS load fractions or Present Load
            registers (N, nq), as ``field_name`` says (``"load"`` or
            ``"load_register"``). volts: Supply (N,) [V]. speeds: Present
            Speed registers (N, nq) or None. on_bad: ``"raise"`` or ``"drop"``.
    """
    n = len(t)
    speed = np.zeros((n, len(servos)))
    q = np.full((n, len(servos)), np.nan)
    tau = np.full((n, len(servos)), np.nan)
    fraction = np.full((n, len(servos)), np.nan)
    dropped = []
    for k in range(n):
        for j, servo in enumerate(servos):
            try:
                q[k, j] = servo.ticks_to_rad(ticks[k, j])
            except DynamicsError as exc:
                dropped.append((k, f"position_ticks[{j}]", str(exc)))
                continue
            try:
                if field_name == "load":
                    fraction[k, j] = servo.ros_load_to_fraction(loads[k, j])
                else:
                    fraction[k, j] = servo.load_register_to_fraction(loads[k, j])
                tau[k, j] = servo.fraction_to_torque(fraction[k, j], volts[k])
            except DynamicsError as exc:
                dropped.append((k, f"{field_name}[{j}]", str(exc)))
                continue
            if speeds is not None:
                try:
                    speed[k, j] = servo.speed_register_to_rad_s(speeds[k, j])
                except DynamicsError as exc:
                    dropped.append((k, f"speed_register[{j}]", str(exc)))
    if not np.isfinite(t).all():
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        dropped.append((k, "t", "NaN or inf"))
    if dropped and on_bad == "raise":
        k, name, reason = dropped[0]
        raise BadSample(k, name, None, reason)
    keep = np.ones(n, dtype=bool)
    for k, _, _ in dropped:
        keep[k] = False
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

"""Raw Dynamixel readings to SI, per sample: :func:`decode_readings`.

The torque reading is one of :data:`TORQUE_FIELDS`: ROS ``MotorState.load``
or the Present Load register (a fraction of stall torque), the motor current
[A] or the Present Current register, or the Present PWM register (its duty
through the DC motor model, which needs the speed).

Each register column goes through :mod:`dynamics.servo` at once (sample by
sample only when it holds a bad value); a value the register cannot hold, a
NaN, or a time that does not move forward makes its sample bad, either raised
(naming the first such sample and its field) or dropped and listed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dynamics.exceptions import DynamicsError, InvalidInput
from dynamics.servo import ServoSpec

from .exceptions import BadSample

#: Torque reading field → (the reading it is, what the field holds: the
#: register (``ServoSpec.register_value``), ROS ``MotorState.load`` or the
#: value in SI; the value's name in ``Recording.raw``).
TORQUE_FIELDS = {
    "load": ("load", "ros", "load_fraction"),
    "load_register": ("load", "register", "load_fraction"),
    "current": ("current", "si", "current"),
    "current_register": ("current", "register", "current"),
    "pwm_register": ("pwm", "register", "duty"),
}


def register_field(reading: str) -> str:
    """The :data:`TORQUE_FIELDS` field of a reading's register."""
    return next(
        f
        for f, (r, held, _) in TORQUE_FIELDS.items()
        if r == reading and held == "register"
    )


def _value_of(servo: ServoSpec, reading: str, held: str):
    """The conversion of a field's entries to the reading's value."""
    if held == "register":
        return lambda raw: servo.register_value(reading, raw)
    if held == "ros":
        return servo.ros_load_to_fraction
    return _finite_column


@dataclass(frozen=True)
class DecodedReadings:
    """What :func:`decode_readings` made of the registers (every sample).

    Attributes:
        keep: (N,) samples that are good.
        q: Joint angles (N, nq) [rad]. tau: Torques (N, nq) [N·m], servo
            sense. fraction: The reading before the torque (N, nq): load as
            a signed fraction of stall torque, current [A] or duty [-].
            speed: Joint speeds (N, nq) [rad/s] (0 if not read).
        saturated: (N, nq) the reading at its register's limit.
        dropped: (index, field, reason) of every bad sample.
    """

    keep: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    fraction: np.ndarray
    speed: np.ndarray
    dropped: list
    saturated: np.ndarray


def decode_readings(
    t: np.ndarray,
    servos: Sequence[ServoSpec],
    ticks: np.ndarray,
    loads: np.ndarray,
    field_name: str,
    volts: np.ndarray,
    speeds: np.ndarray | None,
    on_bad: str,
    velocity: np.ndarray | None = None,
) -> DecodedReadings:
    """Decode the readings; raise on the first bad sample or drop and list them.

    Args:
        t: Times (N,) [s]. servos: One spec per joint. ticks: Present
            Position (N, nq). loads: The torque readings (N, nq), of the
            :data:`TORQUE_FIELDS` kind ``field_name`` names. volts: Supply
            (N,) [V]. speeds: Present Speed registers (N, nq) or None (a PWM
            reading needs them, or ``velocity``). on_bad: ``"raise"`` or
            ``"drop"``. velocity: Joint speeds (N, nq) [rad/s] given
            otherwise (for a PWM reading without Present Speed).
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

    reading, held, _ = TORQUE_FIELDS[field_name]
    saturated = np.zeros((n, nq), dtype=bool)
    for j, servo in enumerate(servos):
        q[:, j] = column(servo.ticks_to_rad, f"position_ticks[{j}]", ticks[:, j])
        load_name = f"{field_name}[{j}]"
        try:
            servo.check_reading(reading)
        except InvalidInput as exc:
            raise BadSample(0, load_name, None, exc.reason) from None
        fraction[:, j] = column(_value_of(servo, reading, held), load_name, loads[:, j])
        if speeds is not None:
            speed[:, j] = column(
                servo.speed_register_to_rad_s, f"speed_register[{j}]", speeds[:, j]
            )
        elif velocity is not None:
            speed[:, j] = velocity[:, j]
        elif reading == "pwm":
            raise BadSample(
                0, load_name, None, "a PWM reading needs the speed (back-EMF)"
            )

        def torque(value, w, volts, servo=servo):
            return servo.reading_torque(reading, value, w, volts)

        # the supply is per sample too: a bad one drops its sample, named by
        # the reading it scales
        tau[:, j] = column(torque, load_name, fraction[:, j], speed[:, j], volts)
        saturated[:, j] = servo.reading_saturated(reading, fraction[:, j])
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
    return DecodedReadings(keep, q, tau, fraction, speed, dropped, saturated)


def _finite_column(values: np.ndarray) -> np.ndarray:
    """Currents given in [A]: finite numbers."""
    arr = np.asarray(values, dtype=float)
    bad = ~np.isfinite(arr)
    if bad.any():
        raise InvalidInput(
            "current", arr.reshape(-1)[np.flatnonzero(bad)[0]], "must be finite"
        )
    return arr

"""Dynamixel servo datasheets and register conversions: :class:`ServoSpec`.

Converts what a Dynamixel reports over protocol 1.0 (Present Position,
Present Speed, Present Load, and the MX-64/106's Present Current) or 2.0
(Present Position, Present Velocity, Present Current, Present PWM) and the
ROS ``dynamixel_msgs/MotorState`` fields into joint angles, speeds and
uncalibrated torques, and back. The models themselves are in
:mod:`dynamics.servo.catalogue` (one module per family, each figure with its
e-manual source); per-joint calibrations, mapping those torques onto the URDF
joints, in :mod:`dynamics.servo.calibration`.

Three torque readings, by what the servo reports (:attr:`ServoSpec.reading`):

* Present Load (protocol 1.0): a signed fraction of the stall torque,
  ``τ = fraction · τ_stall(V)``;
* Present Current: ``τ = k_t · I`` (k_t at the output shaft, gear included);
* Present PWM: the duty d through the DC motor model,
  ``τ = k_t (d · V − k_t · ω) / R`` (ω the output speed).

Sign convention: a servo's reading sign (Present Load bit 10 set = CW;
protocol 2.0 two's complement, negative = CW) is in the servo's own sense,
and so is the sign of every fraction and torque a :class:`ServoSpec` method
returns. Mapping that sense onto the URDF joint's positive direction is the
job of :attr:`ServoCalibration.direction`. Position ticks above
``centre_tick`` give positive angles; if the servo is mounted against the
joint axis, the URDF must flip the axis to match.

Every conversion takes a scalar or an array (vectorised) and returns the same
kind. Out-of-range values raise :class:`~dynamics.exceptions.ServoRangeError`,
NaN, infinities, non-integer register values and voltages outside the
operating range raise :class:`~dynamics.exceptions.InvalidInput`; either names
the first offending element (C order).
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass

import numpy as np

from dynamics.exceptions import InvalidInput, ServoRangeError

#: Largest |Present Load| as a fraction of stall torque [-]: the register
#: shows 1023 of 1024 steps in each direction.
LOAD_LIMIT = 1023 / 1024
_LOAD_SIGN_BIT = 0x400
_LOAD_MAGNITUDE_MASK = 0x3FF


def _to_array(value, argument: str) -> tuple[np.ndarray, bool]:
    """Return ``value`` as an array and whether it was a scalar."""
    arr = np.asarray(value)
    # Booleans and objects convert silently to numbers, which hides caller bugs.
    if arr.dtype.kind not in "iuf":
        raise InvalidInput(argument, value, "must be a real number or array of them")
    return arr, arr.ndim == 0


def _first(arr: np.ndarray, mask: np.ndarray) -> object:
    """First element of ``arr`` (C order) where ``mask`` holds, as a scalar."""
    return arr.reshape(-1)[np.flatnonzero(mask)[0]].item()


def _finite(value, argument: str) -> tuple[np.ndarray, bool]:
    """Convert ``value`` to a float array, rejecting NaN and infinities."""
    arr, scalar = _to_array(value, argument)
    bad = ~np.isfinite(arr)
    if bad.any():
        raise InvalidInput(argument, _first(arr, bad), "must be finite")
    return arr.astype(np.float64), scalar


def _out(result: np.ndarray, scalar: bool):
    """Give back a Python float for scalar input, the array otherwise."""
    return float(result) if scalar else result


@dataclass(frozen=True)
class ServoSpec:
    """Datasheet data of one Dynamixel model and its register conversions.

    Attributes:
        name: Model name, e.g. ``"MX-28"``.
        ticks_max: Largest Present Position value in [ticks].
        centre_tick: Position taken as the joint's zero angle in [ticks].
        deg_per_tick: Position resolution in [deg/tick].
        stall_torque_points: Datasheet (voltage [V], stall torque [N·m])
            pairs, sorted by voltage.
        voltage_range: Operating supply voltage (min, max) in [V].
        gear_ratio: Gearbox reduction [-].
        no_load_speed: Output speed without load at ``rated_voltage`` [rad/s].
        mass_kg: Servo mass in [kg].
        size_m: Case width, height, depth in [m].
        rpm_per_speed_unit: Present Speed (1.0) or Present Velocity (2.0)
            resolution in [rpm/unit].
        protocol: The Dynamixel protocol the servo speaks: 1 or 2.
        reading: What the servo reports of its torque: ``"load"``,
            ``"current"`` or ``"pwm"`` (the one :attr:`readings` lists first).
        readings: Every torque reading it has.
        stall_current: Stall current at 12 V (or the rated voltage) [A].
        torque_constant: Output torque per motor current, k_t [N·m/A], gear
            included.
        resistance: Winding resistance R [Ω].
        current_unit: Present Current's resolution [A/count] (None: none).
        current_limit: Largest |Present Current| [counts].
        current_zero: The Present Current count of zero current (2048 on
            protocol 1.0's MX-64/106, 0 on protocol 2.0's signed register).
        pwm_limit: Present PWM counts at 100 % duty (None: not read).
        rated_voltage: The voltage the datasheet's figures are given at [V].
    """

    name: str
    ticks_max: int
    centre_tick: int
    deg_per_tick: float
    stall_torque_points: tuple[tuple[float, float], ...]
    voltage_range: tuple[float, float]
    gear_ratio: float
    no_load_speed: float
    mass_kg: float
    size_m: tuple[float, float, float]
    rpm_per_speed_unit: float = 0.114
    protocol: int = 1
    readings: tuple[str, ...] = ("load",)
    stall_current: float | None = None
    torque_constant: float | None = None
    resistance: float | None = None
    current_unit: float | None = None
    current_limit: int | None = None
    current_zero: int = 0
    pwm_limit: int | None = None
    rated_voltage: float = 12.0

    @property
    def reading(self) -> str:
        """The torque reading the servo reports first (``readings[0]``)."""
        return self.readings[0]

    def __post_init__(self) -> None:
        # np.interp silently gives nonsense for unsorted points.
        volts = [v for v, _ in self.stall_torque_points]
        if not volts or any(b <= a for a, b in itertools.pairwise(volts)):
            reason = "needs at least one point, with strictly increasing voltages"
            raise InvalidInput("stall_torque_points", self.stall_torque_points, reason)
        if self.protocol not in (1, 2):
            raise InvalidInput("protocol", self.protocol, "must be 1 or 2")
        known = ("load", "current", "pwm")
        if not self.readings or any(r not in known for r in self.readings):
            reason = f"each must be one of {', '.join(known)}"
            raise InvalidInput("readings", self.readings, reason)
        needs = {"current": ("current_unit", "current_limit", "torque_constant")}
        needs["pwm"] = ("pwm_limit", "torque_constant", "resistance")
        needs["load"] = () if self.protocol == 1 else ("protocol 1.0",)
        for reading in self.readings:
            for name in needs[reading]:
                if getattr(self, name, None) is None:
                    reason = f"the {reading} reading needs {name}"
                    raise InvalidInput("readings", self.readings, reason)

    def _register(self, value, argument: str, quantity: str, upper: int):
        """Validate integer register values in [0, upper]; return int64 array."""
        arr, scalar = self._register_any(value, argument)
        bad = (arr < 0) | (arr > upper)
        if bad.any():
            raise ServoRangeError(self.name, quantity, _first(arr, bad), 0, upper)
        return arr, scalar

    def _check_fraction(self, arr: np.ndarray, quantity: str) -> None:
        """Reject fractions the Present Load register cannot represent."""
        bad = np.abs(arr) > LOAD_LIMIT
        if bad.any():
            raise ServoRangeError(
                self.name, quantity, _first(arr, bad), -LOAD_LIMIT, LOAD_LIMIT
            )

    def ticks_to_rad(self, ticks):
        """Joint angle in [rad]: 0 at ``centre_tick`` (paper's POS(0, 0)), + above.

        ticks: Position register value in [ticks], integers in [0, ticks_max].
        """
        arr, scalar = self._register(ticks, "ticks", "position ticks", self.ticks_max)
        # Degrees first: tick offsets times deg_per_tick are exact in binary.
        angle = np.radians((arr - self.centre_tick) * self.deg_per_tick)
        return _out(angle, scalar)

    def rad_to_ticks(self, angle):
        """Nearest Present Position in [ticks] (numpy int64) for a joint angle.

        angle: Joint angle in [rad], zero at ``centre_tick``; up to half a tick
            beyond the register's ends rounds onto the end ticks.
        """
        arr, scalar = _finite(angle, "angle")
        ticks = np.rint(np.degrees(arr) / self.deg_per_tick) + self.centre_tick
        bad = (ticks < 0) | (ticks > self.ticks_max)
        if bad.any():
            ends = self.ticks_to_rad(0), self.ticks_to_rad(self.ticks_max)
            raise ServoRangeError(self.name, "angle [rad]", _first(arr, bad), *ends)
        ticks = ticks.astype(np.int64)
        return np.int64(ticks) if scalar else ticks

    @property
    def back_emf(self) -> float:
        """Torque lost per output speed at a fixed duty, in [N·m·s/rad].

        A DC motor's torque at a given PWM duty falls linearly with speed,
        from the stall torque at rest to zero at the no-load speed (12 V
        datasheet values at ``rated_voltage``; both scale with voltage, their
        ratio does not).
        In the units of the uncalibrated torque reading: a calibration's
        ``damping`` is ``gain · back_emf``.
        """
        return float(self.stall_torque(self.rated_voltage)) / self.no_load_speed

    def stall_torque(self, voltage=12.0):
        """Stall torque in [N·m], piecewise linear through the datasheet points.

        Beyond the outer points the end segments continue. With one datasheet
        point it is proportional to voltage (assumption: a DC motor's stall
        current, hence torque, scales with voltage).

        voltage: Supply voltage in [V], within ``voltage_range``.
        """
        arr, scalar = _finite(voltage, "voltage")
        low, high = self.voltage_range
        bad = (arr < low) | (arr > high)
        if bad.any():
            reason = f"outside the {self.name} operating range [{low}, {high}] V"
            raise InvalidInput("voltage", _first(arr, bad), reason)
        volts, torques = np.array(self.stall_torque_points, dtype=np.float64).T
        if volts.size == 1:
            # Proportional to voltage is a line through the origin.
            volts, torques = np.r_[0.0, volts], np.r_[0.0, torques]
        torque = np.interp(arr, volts, torques)
        # np.interp clamps outside the points; continue the end segments instead.
        for i, j, outside in ((0, 1, arr < volts[0]), (-1, -2, arr > volts[-1])):
            slope = (torques[j] - torques[i]) / (volts[j] - volts[i])
            torque = np.where(outside, torques[i] + slope * (arr - volts[i]), torque)
        return _out(torque, scalar)

    def speed_register_to_rad_s(self, raw):
        """Present Speed (1.0, address 38) or Present Velocity (2.0) [rad/s].

        Protocol 1.0: 0–1023 is CCW, the sense in which the position count
        grows (positive here); bit 10 set (1024–2047) is CW (negative).
        Protocol 2.0: a signed 32-bit count, given signed or as the unsigned
        word the bus carries (two's complement).

        raw: The register in [units] of :attr:`rpm_per_speed_unit`.
        """
        unit = self.rpm_per_speed_unit * np.pi / 30
        if self.protocol == 2:
            arr, scalar = self._signed(raw, "raw", "Present Velocity", 32)
            return _out(arr * unit, scalar)
        arr, scalar = self._register(raw, "raw", "Present Speed", 2047)
        magnitude = (arr & _LOAD_MAGNITUDE_MASK) * unit
        return _out(np.where(arr & _LOAD_SIGN_BIT, -magnitude, magnitude), scalar)

    def rad_s_to_speed_register(self, speed):
        """Present Speed in [units] (numpy int64, nearest step) for a speed [rad/s].

        Protocol 1.0: speeds beyond the register's 1023 units are clipped,
        as the servo does. Protocol 2.0: the signed count.
        """
        arr, scalar = _finite(speed, "speed")
        units = np.round(np.abs(arr) * 30 / np.pi / self.rpm_per_speed_unit)
        if self.protocol == 2:
            raw = (np.sign(arr) * units).astype(np.int64)
            return np.int64(raw) if scalar else raw
        units = np.minimum(units, 1023)
        raw = units.astype(np.int64) + np.where((arr < 0) & (units > 0), 1024, 0)
        return np.int64(raw) if scalar else raw

    def _signed(self, value, argument: str, quantity: str, bits: int, limit=None):
        """A protocol 2.0 signed register, signed or as its unsigned word:
        int64 array, checked against ``limit`` (|count|) if given."""
        word = 1 << bits
        arr, scalar = self._register_any(value, argument)
        bad = (arr < -(word >> 1)) | (arr >= word)
        if bad.any():
            raise ServoRangeError(
                self.name, quantity, _first(arr, bad), -(word >> 1), word - 1
            )
        arr = np.where(arr >= word >> 1, arr - word, arr)
        if limit is not None:
            bad = np.abs(arr) > limit
            if bad.any():
                raise ServoRangeError(
                    self.name, quantity, _first(arr, bad), -limit, limit
                )
        return arr, scalar

    def _register_any(self, value, argument: str):
        """Integer register values of any sign: int64 array."""
        arr, scalar = _to_array(value, argument)
        if arr.dtype.kind == "f":
            _finite(arr, argument)
            bad = arr != np.floor(arr)
            if bad.any():
                raise InvalidInput(argument, _first(arr, bad), "must be an integer")
        return arr.astype(np.int64), scalar

    def check_reading(self, reading: str) -> None:
        """Raise :class:`InvalidInput` unless the servo reports ``reading``
        (``"load"``, ``"current"`` or ``"pwm"``), naming what it reports."""
        if reading not in self.readings:
            raise InvalidInput(
                "reading",
                reading,
                f"the {self.name} reports {', '.join(self.readings)}, not {reading}",
            )

    def current_register_to_amps(self, raw):
        """Present Current as the motor current [A], servo sense.

        Protocol 2.0: a signed 16-bit count (signed or the unsigned word),
        |count| ≤ :attr:`current_limit`; protocol 1.0 (MX-64/106, address
        68): ``(raw − 2048)`` counts of :attr:`current_unit`.

        raw: The register [counts].
        """
        self.check_reading("current")
        if self.protocol == 2:
            arr, scalar = self._signed(
                raw, "raw", "Present Current", 16, self.current_limit
            )
        else:
            arr, scalar = self._register(raw, "raw", "Present Current", 4095)
            arr = arr - self.current_zero
            bad = np.abs(arr) > self.current_limit
            if bad.any():
                raise ServoRangeError(
                    self.name,
                    "Present Current",
                    _first(arr, bad) + self.current_zero,
                    self.current_zero - self.current_limit,
                    self.current_zero + self.current_limit,
                )
        return _out(arr * self.current_unit, scalar)

    def amps_to_current_register(self, amps):
        """Present Current [counts] (numpy int64, nearest) for a current [A],
        clipped at the register's limit as the servo's reading is."""
        self.check_reading("current")
        arr, scalar = _finite(amps, "amps")
        counts = np.clip(
            np.rint(arr / self.current_unit), -self.current_limit, self.current_limit
        ).astype(np.int64)
        counts = counts + self.current_zero
        return np.int64(counts) if scalar else counts

    def pwm_register_to_duty(self, raw):
        """Present PWM as the duty [-], −1 to 1, servo sense.

        raw: A signed 16-bit count (signed or the unsigned word), |raw| ≤
            :attr:`pwm_limit` (885 counts = 100 % on the X series).
        """
        self.check_reading("pwm")
        arr, scalar = self._signed(raw, "raw", "Present PWM", 16, self.pwm_limit)
        return _out(arr / self.pwm_limit, scalar)

    def duty_to_pwm_register(self, duty):
        """Present PWM [counts] (numpy int64, nearest) for a duty in [−1, 1]."""
        self.check_reading("pwm")
        arr, scalar = _finite(duty, "duty")
        bad = np.abs(arr) > 1.0
        if bad.any():
            raise ServoRangeError(self.name, "duty", _first(arr, bad), -1.0, 1.0)
        counts = np.rint(arr * self.pwm_limit).astype(np.int64)
        return np.int64(counts) if scalar else counts

    def current_to_torque(self, amps):
        """Uncalibrated output torque k_t · I [N·m], servo sense.

        amps: Motor current [A], servo sense.
        """
        self.check_reading("current")
        arr, scalar = _finite(amps, "amps")
        return _out(arr * self.torque_constant, scalar)

    def duty_to_torque(self, duty, speed, voltage):
        """Uncalibrated output torque of a PWM duty [N·m], servo sense: the
        DC motor's k_t (d · V − k_t · ω) / R, ω the output speed [rad/s].

        duty: PWM duty [-] (−1 to 1). speed: Output speed [rad/s].
        voltage: Supply [V], > 0 (outside the datasheet's operating range a
            warning names it: a bench may run a servo beyond its rating).
        """
        self.check_reading("pwm")
        d, scalar_d = _finite(duty, "duty")
        w, scalar_w = _finite(speed, "speed")
        v, scalar_v = _finite(voltage, "voltage")
        self._check_supply(v)
        kt, r = self.torque_constant, self.resistance
        torque = kt * (d * v - kt * w) / r
        return _out(torque, scalar_d and scalar_w and scalar_v)

    def torque_to_duty(self, torque, speed, voltage):
        """The PWM duty [-] that gives ``torque`` [N·m] at ``speed`` [rad/s]
        and ``voltage`` [V] (inverse of :meth:`duty_to_torque`, unbounded)."""
        self.check_reading("pwm")
        tau, scalar_t = _finite(torque, "torque")
        w, scalar_w = _finite(speed, "speed")
        v, scalar_v = _finite(voltage, "voltage")
        self._check_supply(v)
        kt, r = self.torque_constant, self.resistance
        return _out((tau * r / kt + kt * w) / v, scalar_t and scalar_w and scalar_v)

    def register_value(self, reading: str, raw):
        """What a torque register holds: Present Load as a fraction of stall
        torque, Present Current in [A], Present PWM as a duty [-]."""
        self.check_reading(reading)
        convert = {
            "load": self.load_register_to_fraction,
            "current": self.current_register_to_amps,
            "pwm": self.pwm_register_to_duty,
        }[reading]
        return convert(raw)

    def reading_torque(self, reading: str, value, speed=0.0, voltage=None):
        """Uncalibrated torque [N·m], servo sense, of a reading's value: a
        load fraction (of the stall torque at ``voltage``), a current [A], or
        a PWM duty (the DC motor model at ``speed`` [rad/s] and ``voltage``).

        voltage: Supply [V]; ``None``: :attr:`rated_voltage`.
        """
        self.check_reading(reading)
        volts = self.rated_voltage if voltage is None else voltage
        if reading == "load":
            return self.fraction_to_torque(value, volts)
        if reading == "current":
            return self.current_to_torque(value)
        return self.duty_to_torque(value, speed, volts)

    def reading_saturated(self, reading: str, value) -> np.ndarray:
        """Where a reading's value (as :meth:`reading_torque` takes it) sits
        at its register's end: the torque is then only bounded."""
        self.check_reading(reading)
        limit = {
            "load": LOAD_LIMIT,
            "current": (self.current_limit or 0) * (self.current_unit or 0.0),
            "pwm": 1.0,
        }[reading]
        # the end value itself, allowing for its rounding through the units
        return np.abs(np.asarray(value, dtype=float)) >= limit * (1 - 1e-12)

    def _check_supply(self, volts: np.ndarray) -> None:
        bad = volts <= 0
        if bad.any():
            raise InvalidInput("voltage", _first(volts, bad), "must be > 0 V")
        low, high = self.voltage_range
        outside = (volts < low) | (volts > high)
        if outside.any():
            warnings.warn(
                f"{self.name}: supply {_first(volts, outside)} V is outside its "
                f"operating range [{low}, {high}] V",
                stacklevel=3,
            )

    def load_register_to_fraction(self, raw):
        """Present Load as a signed fraction of stall torque [-], servo sense.

        The magnitude is (raw & 0x3FF)/1024, as in ROS ``MotorState.load``;
        negative when bit 10 (CW) is set, so 1024 gives -0.0.

        raw: Present Load (address 40, protocol 1.0) in [counts], 0–2047.
        """
        self.check_reading("load")
        arr, scalar = self._register(raw, "raw", "Present Load", 2047)
        magnitude = (arr & _LOAD_MAGNITUDE_MASK) / 1024
        fraction = np.where(arr & _LOAD_SIGN_BIT, -magnitude, magnitude)
        return _out(fraction, scalar)

    def fraction_to_load_register(self, fraction):
        """Present Load in [counts] (numpy int64, nearest step) for a fraction.

        Whatever rounds to zero magnitude (-0.0 included) encodes as 0, not 1024.

        fraction: Fraction of stall torque [-], |fraction| <= 1023/1024,
            negative for CW (servo sense).
        """
        self.check_reading("load")
        arr, scalar = _finite(fraction, "fraction")
        self._check_fraction(arr, "load fraction")
        magnitude = np.rint(np.abs(arr) * 1024).astype(np.int64)
        raw = np.where(
            (arr < 0) & (magnitude > 0), magnitude | _LOAD_SIGN_BIT, magnitude
        )
        return np.int64(raw) if scalar else raw

    def ros_load_to_fraction(self, load):
        """Fraction of stall torque [-] for ``dynamixel_msgs/MotorState.load``.

        The driver already divides by 1024 and never flips the sign for
        flipped joints, so this is the identity (after a range check).

        load: The message's ``load`` field [-], |load| <= 1023/1024.
        """
        self.check_reading("load")
        arr, scalar = _finite(load, "load")
        self._check_fraction(arr, "ROS load")
        return _out(arr, scalar)

    def fraction_to_ros_load(self, fraction):
        """``MotorState.load`` [-] the driver would publish: 1/1024 steps.

        fraction: Fraction of stall torque [-], |fraction| <= 1023/1024.
        """
        raw = self.fraction_to_load_register(fraction)
        return self.load_register_to_fraction(raw) + 0.0  # +0.0 turns -0.0 into 0.0

    def _broadcast(self, value, argument: str, voltage):
        """Validate ``value`` and the stall torque at ``voltage``, broadcast."""
        arr, scalar = _finite(value, argument)
        stall = np.asarray(self.stall_torque(voltage))
        try:
            np.broadcast_shapes(arr.shape, stall.shape)
        except ValueError:
            reason = f"does not broadcast with {argument} of shape {arr.shape}"
            raise InvalidInput("voltage", voltage, reason) from None
        return arr, stall, scalar and stall.ndim == 0

    def fraction_to_torque(self, fraction, voltage=12.0):
        """Uncalibrated torque in [N·m] = fraction × stall torque, servo sense.

        fraction: Fraction of stall torque [-], servo sense.
        voltage: Supply voltage in [V].
        """
        self.check_reading("load")
        arr, stall, scalar = self._broadcast(fraction, "fraction", voltage)
        return _out(arr * stall, scalar)

    def torque_to_fraction(self, torque, voltage=12.0):
        """Fraction of stall torque [-] (unbounded) for an uncalibrated torque.

        torque: Torque in [N·m], servo sense.
        voltage: Supply voltage in [V].
        """
        self.check_reading("load")
        arr, stall, scalar = self._broadcast(torque, "torque", voltage)
        return _out(arr / stall, scalar)

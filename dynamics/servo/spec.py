"""Dynamixel servo datasheets and register conversions: :class:`ServoSpec`.

Converts the raw values a Dynamixel MX-28 or AX-18A reports over protocol 1.0
(Present Position, Present Speed, Present Load) and the ROS
``dynamixel_msgs/MotorState`` fields into joint angles, speeds and
uncalibrated torques, and back. Per-joint calibrations, mapping those torques
onto the URDF joints, are in :mod:`dynamics.servo.calibration`.

Sign convention: a servo's Present Load sign (bit 10 set = CW) is in the
servo's own sense, and so is the sign of every fraction and torque a
:class:`ServoSpec` method returns. Mapping that sense onto the URDF joint's
positive direction is the job of :attr:`ServoCalibration.direction`. Position
ticks above ``centre_tick`` give positive angles; if the servo is mounted
against the joint axis, the URDF must flip the axis to match.

Every conversion takes a scalar or an array (vectorised) and returns the same
kind. Out-of-range values raise :class:`~dynamics.exceptions.ServoRangeError`,
NaN, infinities, non-integer register values and voltages outside the
operating range raise :class:`~dynamics.exceptions.InvalidInput`; either names
the first offending element (C order).
"""

from __future__ import annotations

import itertools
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
        no_load_speed: Output speed without load at 12 V in [rad/s].
        mass_kg: Servo mass in [kg].
        size_m: Case width, height, depth in [m].
        rpm_per_speed_unit: Present Speed resolution in [rpm/unit].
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

    def __post_init__(self) -> None:
        # np.interp silently gives nonsense for unsorted points.
        volts = [v for v, _ in self.stall_torque_points]
        if not volts or any(b <= a for a, b in itertools.pairwise(volts)):
            reason = "needs at least one point, with strictly increasing voltages"
            raise InvalidInput("stall_torque_points", self.stall_torque_points, reason)

    def _register(self, value, argument: str, quantity: str, upper: int):
        """Validate integer register values in [0, upper]; return int64 array."""
        arr, scalar = _to_array(value, argument)
        if arr.dtype.kind == "f":
            _finite(arr, argument)
            bad = arr != np.floor(arr)
            if bad.any():
                raise InvalidInput(argument, _first(arr, bad), "must be an integer")
        bad = (arr < 0) | (arr > upper)
        if bad.any():
            raise ServoRangeError(self.name, quantity, _first(arr, bad), 0, upper)
        return arr.astype(np.int64), scalar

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
        datasheet values; both scale with voltage, their ratio does not).
        In the units of the uncalibrated torque reading: a calibration's
        ``damping`` is ``gain · back_emf``.
        """
        return float(self.stall_torque(12.0)) / self.no_load_speed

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
        """Present Speed (address 38) as a joint speed [rad/s].

        0–1023 is CCW, the sense in which the position count grows (positive
        here); bit 10 set (1024–2047) is CW (negative).

        raw: Present Speed in [units], 0–2047.
        """
        arr, scalar = self._register(raw, "raw", "Present Speed", 2047)
        magnitude = (arr & _LOAD_MAGNITUDE_MASK) * self.rpm_per_speed_unit * np.pi / 30
        return _out(np.where(arr & _LOAD_SIGN_BIT, -magnitude, magnitude), scalar)

    def rad_s_to_speed_register(self, speed):
        """Present Speed in [units] (numpy int64, nearest step) for a speed [rad/s].

        Speeds beyond the register's 1023 units are clipped, as the servo does.
        """
        arr, scalar = _finite(speed, "speed")
        units = np.minimum(
            np.round(np.abs(arr) * 30 / np.pi / self.rpm_per_speed_unit), 1023
        )
        raw = units.astype(np.int64) + np.where((arr < 0) & (units > 0), 1024, 0)
        return np.int64(raw) if scalar else raw

    def load_register_to_fraction(self, raw):
        """Present Load as a signed fraction of stall torque [-], servo sense.

        The magnitude is (raw & 0x3FF)/1024, as in ROS ``MotorState.load``;
        negative when bit 10 (CW) is set, so 1024 gives -0.0.

        raw: Present Load (address 40, protocol 1.0) in [counts], 0–2047.
        """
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
        arr, stall, scalar = self._broadcast(fraction, "fraction", voltage)
        return _out(arr * stall, scalar)

    def torque_to_fraction(self, torque, voltage=12.0):
        """Fraction of stall torque [-] (unbounded) for an uncalibrated torque.

        torque: Torque in [N·m], servo sense.
        voltage: Supply voltage in [V].
        """
        arr, stall, scalar = self._broadcast(torque, "torque", voltage)
        return _out(arr / stall, scalar)


MX28 = ServoSpec(
    name="MX-28",
    ticks_max=4095,  # ROBOTIS e-manual MX-28: 12-bit position, 0–4095
    centre_tick=2048,  # e-manual: 2048 is the middle (180°) position
    # e-manual: 360° over 4096 ticks; the paper rounds this to 0.088°/tick.
    deg_per_tick=360 / 4096,
    # e-manual MX-28 stall torque at 11.1, 12 and 14.8 V.
    stall_torque_points=((11.1, 2.3), (12.0, 2.5), (14.8, 3.1)),
    voltage_range=(10.0, 14.8),  # e-manual operating voltage
    gear_ratio=193.0,  # e-manual: 193:1
    no_load_speed=55 * 2 * np.pi / 60,  # e-manual: 55 rpm at 12 V
    mass_kg=0.072,  # e-manual: 72 g for MX-28T/R (77 g for AT/AR)
    size_m=(0.0356, 0.0506, 0.0355),  # e-manual: 35.6 × 50.6 × 35.5 mm
    rpm_per_speed_unit=0.114,  # e-manual: Present Speed unit 0.114 rpm
)

AX18A = ServoSpec(
    name="AX-18A",
    ticks_max=1023,  # ROBOTIS e-manual AX-18A: 10-bit position, 0–1023
    centre_tick=512,  # e-manual: 512 is the 150° centre
    # 300° over 1024 ticks puts tick 512 exactly at the e-manual's 150° centre
    # (the e-manual and paper round this to 0.29°/tick).
    deg_per_tick=300 / 1024,
    stall_torque_points=((12.0, 1.8),),  # e-manual: 1.8 N·m at 12 V only
    voltage_range=(9.0, 12.0),  # e-manual operating voltage
    gear_ratio=254.0,  # e-manual: 254:1
    no_load_speed=97 * 2 * np.pi / 60,  # e-manual: 97 rpm at 12 V
    mass_kg=0.0559,  # e-manual: 55.9 g (AX-18F is 54.5 g)
    size_m=(0.032, 0.050, 0.040),  # e-manual: 32 × 50 × 40 mm
    rpm_per_speed_unit=0.111,  # e-manual: Present Speed unit about 0.111 rpm
)

SERVOS: dict[str, ServoSpec] = {"MX-28": MX28, "AX-18A": AX18A}

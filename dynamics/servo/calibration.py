"""Per-joint calibration of a servo's torque reading, and its file format."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from dynamics.atomic_file import atomic_write
from dynamics.exceptions import InvalidInput

from .spec import _finite, _out

_FILE_FORMAT = "skyscale-servo-calibration"
#: Version written (4 marks files that may hold ``load_friction``,
#: ``gain_std`` and ``hold``, 3 ``noise_std``, 2 ``damping``); the older
#: ones read too.
_FILE_VERSION = 4
_READ_VERSIONS = (1, 2, 3, 4)
_REAL_TYPES = (int, float, np.integer, np.floating)


def _real(name: str, value, *, positive: bool = False, non_negative: bool = False):
    """Validate a finite real calibration field and return it as float."""
    if isinstance(value, bool) or not isinstance(value, _REAL_TYPES):
        raise InvalidInput(name, value, "must be a real number")
    value = float(value)
    if not math.isfinite(value):
        raise InvalidInput(name, value, "must be finite")
    if positive and value <= 0:
        raise InvalidInput(name, value, "must be > 0")
    if non_negative and value < 0:
        raise InvalidInput(name, value, "must be >= 0")
    return value


@dataclass(frozen=True)
class ServoCalibration:
    """Maps a servo's uncalibrated torque reading to the URDF joint torque.

    Attributes:
        gain: Correction factor [-] (the paper's 2.4 for the MX-28, 1.65 for
            the AX-18A).
        offset: Joint torque at a zero reading in [N·m].
        friction: Half-width of the friction band in [N·m]: with the joint
            static, the true joint torque lies within ±friction of the
            calibrated reading (less the ``coulomb`` term, when the direction
            of the last motion is known).
        direction: +1 if the servo's sense matches the URDF joint axis, else -1.
        coulomb: Gear Coulomb friction whose sign follows the last motion, in
            [N·m]: a joint that came to rest moving in direction d (±1) reads
            ``d·coulomb`` more than its load (lifted into place it reads
            high, sagged into place low); see :meth:`load_torque`.
        damping: Torque the motor loses per joint speed, in [N·m·s/rad]: the
            reading is the controller's duty, and a DC motor's torque at a
            given duty falls with speed (back-EMF), so a joint turning at v
            delivers ``damping·v`` less than its reading says
            (``gain ·`` :attr:`ServoSpec.back_emf`, from the datasheet).
        noise_std: The white noise of the calibrated reading [N·m], as the
            calibration measured it (``None``: not known); the estimators'
            default noise for this joint.
        bias_std: The calibration's own error [N·m]: what its cross-validated
            torque error at poses it was not fitted on exceeds the error left
            where it was (``None``: not known).
            A bias a recording keeps throughout; the batch fit's σ includes
            what it does to the estimate.
        load_friction: Load-dependent friction [-] (the family of the BAM
            authors' model M3, arXiv 2410.08650): the gear friction grows
            with the torque it transmits, so a joint sliding (or last moved)
            in direction d with load torque τ reads
            ``d·(coulomb + load_friction·|τ|)`` above it; see
            :meth:`load_torque`. In [0, 1).
        hold: The direction term of a joint at rest [N·m], signed: a joint
            that came to rest moving in direction d reads ``d·hold`` above
            its load (``None``, the default: ``coulomb``). Positive where the
            controller stops short and the gears hold the rest (the paper's
            MX-28: lifted into place it reads high); negative where the
            rotor's inertia carries the joint past the controller's
            equilibrium before the gears stick (a heavy-rotored MX-106:
            lifted into place it reads low). A sliding joint's friction is
            ``coulomb``, which opposes the motion: never negative.
        stribeck: The Stribeck friction [N·m] (the BAM authors' M2): a
            sliding joint's friction is ``coulomb + stribeck·exp(−(|v| /
            stribeck_speed)^stribeck_exponent)``, higher as it slows.
        stribeck_speed: Where that extra friction has fallen to 1/e [rad/s].
        stribeck_exponent: How sharply it falls [-] (BAM's α; 2 is
            Gaussian).
        gain_std: The calibration's gain error, relative [-]: on a recording
            it was not fitted on, the calibrated torque is off by a factor
            ``1 + δ`` with δ of this std, held over the recording
            (``None``: not known). The batch fit's σ includes it.
    """

    gain: float = 1.0
    offset: float = 0.0
    friction: float = 0.0
    direction: int = 1
    coulomb: float = 0.0
    damping: float = 0.0
    noise_std: float | None = None
    bias_std: float | None = None
    load_friction: float = 0.0
    gain_std: float | None = None
    hold: float | None = None
    stribeck: float = 0.0
    stribeck_speed: float = 0.2
    stribeck_exponent: float = 2.0

    def __post_init__(self) -> None:
        # Normalised to plain floats/ints so to_dict() is always JSON-ready.
        object.__setattr__(self, "gain", _real("gain", self.gain, positive=True))
        object.__setattr__(self, "offset", _real("offset", self.offset))
        friction = _real("friction", self.friction, non_negative=True)
        object.__setattr__(self, "friction", friction)
        if isinstance(self.direction, bool) or self.direction not in (1, -1):
            raise InvalidInput("direction", self.direction, "must be +1 or -1")
        object.__setattr__(self, "direction", int(self.direction))
        coulomb = _real("coulomb", self.coulomb, non_negative=True)
        object.__setattr__(self, "coulomb", coulomb)
        damping = _real("damping", self.damping, non_negative=True)
        object.__setattr__(self, "damping", damping)
        if self.noise_std is not None:
            noise = _real("noise_std", self.noise_std, positive=True)
            object.__setattr__(self, "noise_std", noise)
        if self.bias_std is not None:
            bias = _real("bias_std", self.bias_std, non_negative=True)
            object.__setattr__(self, "bias_std", bias)
        load = _real("load_friction", self.load_friction, non_negative=True)
        if not load < 1.0:
            raise InvalidInput("load_friction", load, "must be < 1")
        object.__setattr__(self, "load_friction", load)
        if self.gain_std is not None:
            gain_std = _real("gain_std", self.gain_std, non_negative=True)
            object.__setattr__(self, "gain_std", gain_std)
        if self.hold is not None:
            object.__setattr__(self, "hold", _real("hold", self.hold))
        stribeck = _real("stribeck", self.stribeck, non_negative=True)
        object.__setattr__(self, "stribeck", stribeck)
        for name in ("stribeck_speed", "stribeck_exponent"):
            object.__setattr__(
                self, name, _real(name, getattr(self, name), positive=True)
            )

    def direction_term(self, last_motion, velocity, sliding):
        """The friction the reading holds along the motion [N·m]:
        ``last_motion`` times :meth:`sliding_friction` where the joint
        slides, times :attr:`rest_term` at rest (arguments as
        :meth:`load_torque`; arrays broadcast)."""
        friction = np.where(sliding, self.sliding_friction(velocity), self.rest_term)
        return np.asarray(last_motion, dtype=float) * friction

    def sliding_friction(self, velocity):
        """A sliding joint's friction [N·m] at ``velocity`` [rad/s]: Coulomb,
        plus the Stribeck term (0 unless fitted)."""
        speed, scalar = _finite(velocity, "velocity")
        extra = np.exp(
            -((np.abs(speed) / self.stribeck_speed) ** self.stribeck_exponent)
        )
        return _out(self.coulomb + self.stribeck * extra, scalar)

    @property
    def rest_term(self) -> float:
        """The direction term of a joint at rest [N·m]: ``hold``, or
        ``coulomb`` where no hold was fitted."""
        return self.coulomb if self.hold is None else self.hold

    def apply(self, torque_reading):
        """Joint torque in [N·m] = direction·gain·reading + offset.

        torque_reading: Uncalibrated torque in [N·m], servo sense.
        """
        arr, scalar = _finite(torque_reading, "torque_reading")
        return _out(self.direction * self.gain * arr + self.offset, scalar)

    def load_torque(self, torque_reading, last_motion, velocity=0.0, sliding=False):
        """The joint's load torque [N·m].

        :meth:`apply` less the direction term (``last_motion·``
        :meth:`sliding_friction` where the joint slides, ``last_motion·``
        :attr:`rest_term` at rest) and less
        ``damping·velocity``; with ``load_friction`` L that is y, and the
        load torque τ solves ``y = τ + last_motion·L·|τ|``:
        ``τ = y / (1 + last_motion·L·sign(y))`` (L < 1 keeps sign(τ) =
        sign(y)).

        Args:
            torque_reading: Uncalibrated torque in [N·m], servo sense.
            last_motion: The side the Coulomb friction acts on: the sign of
                the motion it opposes (−1, 0, +1), URDF sense; the joint's
                last motion at rest (0: unknown, no correction).
            velocity: Joint velocity in [rad/s], URDF sense (default 0: no
                back-EMF taken off).
            sliding: Where the joint slides (bool, or an array of them);
                default at rest.
        """
        arr, scalar = _finite(torque_reading, "torque_reading")
        motion, _ = _finite(last_motion, "last_motion")
        speed, _ = _finite(velocity, "velocity")
        torque = self.apply(arr) - self.direction_term(motion, speed, sliding)
        torque = torque - self.damping * speed
        if self.load_friction:
            torque = torque / (1.0 + motion * self.load_friction * np.sign(torque))
        return _out(torque, scalar)

    def invert(self, joint_torque):
        """Servo torque reading in [N·m] that :meth:`apply` maps to the input.

        joint_torque: Joint torque in [N·m], URDF joint sense.
        """
        arr, scalar = _finite(joint_torque, "joint_torque")
        return _out((arr - self.offset) / (self.direction * self.gain), scalar)

    def to_dict(self) -> dict[str, float | int]:
        """Return the fields as a JSON-ready dict (``noise_std``,
        ``bias_std``, ``gain_std`` and ``hold`` only if known)."""
        out = asdict(self)
        for key in ("noise_std", "bias_std", "gain_std", "hold"):
            if out[key] is None:
                del out[key]
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, object]) -> ServoCalibration:
        """Build a calibration from :meth:`to_dict` output; missing keys default.

        d: Mapping of field names to values; unknown keys are rejected.
        """
        if not isinstance(d, Mapping):
            raise InvalidInput("calibration", d, "must be a mapping")
        known = [f.name for f in fields(cls)]
        for key in d:
            if key not in known:
                reason = f"unknown key {key!r}; expected some of {', '.join(known)}"
                raise InvalidInput("calibration", key, reason)
        return cls(**d)


def save_calibration(path, calibrations: Mapping[str, ServoCalibration]) -> None:
    """Write per-joint calibrations to a JSON file.

    path: File to write; an existing one is replaced only by the whole new
        file (written beside it, then renamed).
    calibrations: Joint name → calibration.
    """
    joints = {}
    for name, calibration in calibrations.items():
        if not isinstance(name, str) or not isinstance(calibration, ServoCalibration):
            reason = "needs str joint names and ServoCalibration values"
            raise InvalidInput("calibrations", name, reason)
        joints[name] = calibration.to_dict()
    document = {"format": _FILE_FORMAT, "version": _FILE_VERSION, "joints": joints}
    text = json.dumps(document, indent=2, allow_nan=False) + "\n"
    with atomic_write(path) as f:
        f.write(text)


def load_calibration(path) -> dict[str, ServoCalibration]:
    """Read per-joint calibrations written by :func:`save_calibration`.

    path: File to read; FileNotFoundError propagates.
    Returns joint name → calibration.
    """
    data = Path(path).read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        reason = "not a text file, so not a calibration (JSON) file"
        raise InvalidInput(str(path), data[:8], reason) from None
    try:
        document = json.loads(text)
    except json.JSONDecodeError as err:
        raise InvalidInput(str(path), text[:80], f"not valid JSON: {err}") from None
    where = str(path)
    if not isinstance(document, dict):
        raise InvalidInput(where, type(document).__name__, "must hold a JSON object")
    for key in document:
        if key not in ("format", "version", "joints"):
            reason = "unknown top-level key; expected format, version, joints"
            raise InvalidInput(where, key, reason)
    if document.get("format") != _FILE_FORMAT:
        reason = f"not a calibration file; expected {_FILE_FORMAT!r}"
        raise InvalidInput(f"{where}:format", document.get("format"), reason)
    version = document.get("version")
    if isinstance(version, bool) or version not in _READ_VERSIONS:
        reason = f"unsupported version; expected one of {_READ_VERSIONS}"
        raise InvalidInput(f"{where}:version", version, reason)
    joints = document.get("joints")
    if not isinstance(joints, dict):
        raise InvalidInput(f"{where}:joints", joints, "must be a JSON object")
    calibrations = {}
    for name, entry in joints.items():
        try:
            calibrations[name] = ServoCalibration.from_dict(entry)
        except InvalidInput as err:
            # Re-raised so the message says which joint of which file is bad.
            argument = f"{where}:joints.{name}.{err.argument}"
            raise InvalidInput(argument, err.value, err.reason) from None
    return calibrations

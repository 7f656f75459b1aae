"""The UAV's motion at the arm's mount: :class:`BaseMotion`."""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from .exceptions import InvalidInput
from .validation import as_scalar, as_vector, frozen

#: Magnitude of gravity [m/s²]; the world's z axis points up, gravity down.
GRAVITY = 9.81

#: Gravity vector in the world frame [m/s²].
GRAVITY_WORLD = frozen(np.array([0.0, 0.0, -GRAVITY]))

#: How far a quaternion's norm may stray from 1 and still be normalised
#: silently: float32 telemetry and text round-trips stay far inside it, a
#: quaternion that is off by more is a bug upstream (wrong order, a scaled
#: vector), and guessing would hide it.
QUATERNION_NORM_TOLERANCE = 1e-3


#: Where each quantity sits in :meth:`BaseMotion.as_vector`'s 13 numbers:
#: the quaternion (x, y, z, w), ω [rad/s] and α [rad/s²] (mount frame), the
#: linear acceleration [m/s²] (world frame, gravity excluded).
ORIENTATION = slice(0, 4)
ANGULAR_VELOCITY = slice(4, 7)
ANGULAR_ACCELERATION = slice(7, 10)
LINEAR_ACCELERATION = slice(10, 13)
#: How many numbers :meth:`BaseMotion.as_vector` holds.
BASE_SIZE = LINEAR_ACCELERATION.stop


def _norm(quat: np.ndarray) -> float:
    # numpy's norm of a real vector, bit for bit, without its overhead
    return math.sqrt(float(quat @ quat))


def _normalised_quaternion(name: str, value: object) -> np.ndarray:
    quat = as_vector(name, value, 4)
    norm = _norm(quat)
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InvalidInput(
            name,
            value,
            f"quaternion (x, y, z, w) has norm {norm:.6g}; "
            f"expected 1 within {QUATERNION_NORM_TOLERANCE}",
        )
    return quat / norm


def rotation_rows(x, y, z, w) -> list[list]:
    """Rows of the rotation matrix of the unit quaternion (x, y, z, w).

    Plain arithmetic, so numbers and CasADi symbols alike: the numeric path
    and the CasADi twin share this one formula.
    """
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]


def quaternion_xyzw_to_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion given as ``(x, y, z, w)``."""
    # plain floats: the same IEEE arithmetic as numpy scalars, far cheaper
    return np.array(rotation_rows(*np.asarray(quat_xyzw, dtype=float).tolist()))


@dataclass(frozen=True, eq=False)
class BaseMotion:
    """Motion of the UAV at the arm's mount, at one instant.

    The world frame has z up; gravity (9.81 m/s², down) is *not* part of
    ``linear_acceleration``: it is added by the dynamics.

    Args:
        orientation_xyzw: Attitude of the mount frame in the world frame, as a
            unit quaternion ``(x, y, z, w)``. A norm within 1e-3 of one is
            normalised; anything further off raises :class:`InvalidInput`.
        angular_velocity: Angular velocity of the mount, in the mount frame
            [rad/s].
        angular_acceleration: Angular acceleration of the mount, in the mount
            frame [rad/s²].
        linear_acceleration: Acceleration of the mount frame's origin, in the
            world frame [m/s²], gravity excluded (zero in hover).

    Raises:
        InvalidInput: A vector of the wrong length, NaN/inf, or a quaternion
            that is not close to unit norm.
    """

    orientation_xyzw: np.ndarray = (0.0, 0.0, 0.0, 1.0)  # type: ignore[assignment]
    angular_velocity: np.ndarray = (0.0, 0.0, 0.0)  # type: ignore[assignment]
    angular_acceleration: np.ndarray = (0.0, 0.0, 0.0)  # type: ignore[assignment]
    linear_acceleration: np.ndarray = (0.0, 0.0, 0.0)  # type: ignore[assignment]
    #: Rotation matrix mount → world (R_WM), derived.
    rotation: np.ndarray = field(init=False, repr=False, compare=False)
    #: ``linear_acceleration`` in the mount frame [m/s²], derived.
    linear_acceleration_mount: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        quat = _normalised_quaternion("base.orientation_xyzw", self.orientation_xyzw)
        names = ("angular_velocity", "angular_acceleration", "linear_acceleration")
        vectors = [as_vector(f"base.{n}", getattr(self, n), 3) for n in names]
        self._fill(quat, *vectors, quaternion_xyzw_to_matrix(quat))

    def _fill(self, quat, omega, alpha, accel, rotation) -> None:
        """Set every field from checked values (``rotation``: ``quat``'s)."""
        fields = self.__dict__  # frozen dataclass: fill it directly, once
        fields["orientation_xyzw"] = quat
        fields["angular_velocity"] = omega
        fields["angular_acceleration"] = alpha
        fields["linear_acceleration"] = accel
        fields["rotation"] = rotation
        fields["linear_acceleration_mount"] = rotation.T @ accel
        for value in fields.values():  # shared read-only (frozen's flag)
            value.flags.writeable = False

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BaseMotion):
            return NotImplemented
        return bool(np.array_equal(self.as_vector(), other.as_vector()))

    __hash__ = None  # type: ignore[assignment]  # holds arrays

    @classmethod
    def hover(cls) -> BaseMotion:
        """The mount level and at rest (or in uniform motion)."""
        return _HOVER

    @classmethod
    def tilted(cls, roll: float, pitch: float) -> BaseMotion:
        """The mount held still at a roll and pitch.

        Args:
            roll: Rotation about the world x axis [rad], applied first.
            pitch: Rotation about the world y axis [rad], applied second
                (``R = R_y(pitch) · R_x(roll)``: Z-Y-X Euler angles, yaw 0).
        """
        roll = as_scalar("roll", roll)
        pitch = as_scalar("pitch", pitch)
        cr, sr = np.cos(roll / 2), np.sin(roll / 2)
        cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
        # q_y(pitch) ⊗ q_x(roll), in (x, y, z, w) order
        return cls(orientation_xyzw=(sr * cp, cr * sp, -sr * sp, cr * cp))

    @classmethod
    def from_imu(
        cls,
        orientation_xyzw: object,
        angular_velocity: object,
        specific_force: object,
        angular_acceleration: object = (0.0, 0.0, 0.0),
        imu_position: object = (0.0, 0.0, 0.0),
    ) -> BaseMotion:
        """Base motion from an IMU rigidly fixed to the UAV, axes along the mount's.

        An accelerometer measures specific force ``f = R_WMᵀ (a_imu − g)``, not
        acceleration: at rest it reads +9.81 m/s² *up*. So the IMU point's
        acceleration is ``a_imu = R_WM f + g`` and, the IMU sitting at
        ``r = imu_position`` from the mount origin, the mount origin's is
        ``a_mount = a_imu − R_WM (α × r + ω × (ω × r))``.

        Args:
            orientation_xyzw: Attitude estimate of the mount in the world,
                quaternion ``(x, y, z, w)``.
            angular_velocity: Gyroscope reading, mount frame [rad/s].
            specific_force: Accelerometer reading, mount frame [m/s²].
            angular_acceleration: Angular acceleration, mount frame [rad/s²]
                (a differentiated gyro; zero if unknown).
            imu_position: Position of the IMU in the mount frame [m].
        """
        quat = _normalised_quaternion("orientation_xyzw", orientation_xyzw)
        rot = quaternion_xyzw_to_matrix(quat)
        omega = as_vector("angular_velocity", angular_velocity, 3)
        alpha = as_vector("angular_acceleration", angular_acceleration, 3)
        force = as_vector("specific_force", specific_force, 3)
        r = as_vector("imu_position", imu_position, 3)
        a_imu = rot @ force + GRAVITY_WORLD
        if (rot @ force)[2] < -0.5 * GRAVITY:
            warnings.warn(
                f"specific force {force.tolist()} m/s² points down in the world: "
                "an accelerometer at rest reads +9.81 m/s² up; is its sign "
                "flipped (acceleration given instead of specific force)?",
                stacklevel=2,
            )
        lever = np.cross(alpha, r) + np.cross(omega, np.cross(omega, r))
        return cls(quat, omega, alpha, a_imu - rot @ lever)

    def as_vector(self) -> np.ndarray:
        """The 13 numbers ``[x, y, z, w, ω(3), α(3), a(3)]`` used by the CasADi twin."""
        return np.concatenate(
            [
                self.orientation_xyzw,
                self.angular_velocity,
                self.angular_acceleration,
                self.linear_acceleration,
            ]
        )

    @classmethod
    def from_vector(cls, values: object) -> BaseMotion:
        """Inverse of :meth:`as_vector` (checked as the constructor checks)."""
        # the constructor's steps on one checked copy: this runs per sample
        # where motions stream in (a co-simulation's coupling step)
        vec = as_vector("base", values, BASE_SIZE).copy()
        quat = _normalised_quaternion("base.orientation_xyzw", vec[ORIENTATION])
        motion = object.__new__(cls)
        motion._fill(
            quat,
            vec[ANGULAR_VELOCITY],
            vec[ANGULAR_ACCELERATION],
            vec[LINEAR_ACCELERATION],
            quaternion_xyzw_to_matrix(quat),
        )
        return motion

    @classmethod
    def from_rows(cls, rows: object) -> Iterator[BaseMotion]:
        """One motion per row of an (N, 13) array of :meth:`as_vector` rows.

        The same motions as :meth:`from_vector` row by row, bit for bit, but
        the rows are checked and their rotations computed in one pass over
        the array: for a whole recording of IMU rows, where building each
        motion on its own costs twice the arm model's call. The motions are
        made as they are iterated (a recording's worth is not held).

        Raises:
            InvalidInput: Not (N, 13), a NaN/inf entry, or a quaternion that
                is not close to unit norm (naming its row).
        """
        try:
            arr = np.asarray(rows, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInput("base", rows, "is not numeric") from exc
        if arr.ndim != 2 or arr.shape[1] != BASE_SIZE:
            raise InvalidInput("base", arr.shape, f"must be (N, {BASE_SIZE}) rows")
        if not np.isfinite(arr).all():
            raise InvalidInput("base", rows, "holds NaN or inf")
        quats = arr[:, ORIENTATION]
        # each row's norm as _normalised_quaternion takes it (bit for bit)
        norms = np.array([_norm(quat) for quat in quats])
        bad = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_NORM_TOLERANCE)
        if bad.size:
            k = int(bad[0])
            raise InvalidInput(
                f"base[{k}].orientation_xyzw",
                quats[k],
                f"quaternion (x, y, z, w) has norm {norms[k]:.6g}; "
                f"expected 1 within {QUATERNION_NORM_TOLERANCE}",
            )
        quats = quats / norms[:, None]
        # the same formula elementwise: (3, 3, N) → (N, 3, 3)
        rotations = np.ascontiguousarray(
            np.moveaxis(np.array(rotation_rows(*quats.T)), 2, 0)
        )
        for k in range(len(arr)):
            motion = object.__new__(cls)
            motion._fill(
                quats[k],
                arr[k, ANGULAR_VELOCITY].copy(),
                arr[k, ANGULAR_ACCELERATION].copy(),
                arr[k, LINEAR_ACCELERATION].copy(),
                rotations[k],
            )
            yield motion

    @property
    def gravity_in_mount(self) -> np.ndarray:
        """Gravity expressed in the mount frame [m/s²]."""
        return self.rotation.T @ GRAVITY_WORLD


_HOVER = BaseMotion()

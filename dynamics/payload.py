"""Mass properties of rigid bodies: :class:`RigidInertia` and :class:`Payload`."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .exceptions import InvalidInput
from .validation import as_scalar, as_vector, frozen

#: Slack of the inertia checks, relative to the trace (the sum of the three
#: principal moments) [-]: URDF files print inertias with a few significant
#: digits (four round each value by up to 5e-4 of itself), so a triangle
#: inequality that holds exactly, summing three such values, can fail by up
#: to 5e-4 of their total; with an absolute floor [kg·m²] for a body of no
#: inertia at all.
_INERTIA_SLACK = 5e-4
_INERTIA_FLOOR = 1e-12


def _checked_inertia(value: object, mass: float) -> np.ndarray:
    if value is None:
        return np.zeros((3, 3))
    try:
        inertia = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput("inertia", value, "is not numeric") from exc
    if inertia.shape != (3, 3):
        raise InvalidInput("inertia", value, f"must be 3×3, is {inertia.shape}")
    if not np.isfinite(inertia).all():
        raise InvalidInput("inertia", value, "holds NaN or inf")
    slack = max(_INERTIA_SLACK * abs(np.trace(inertia)), _INERTIA_FLOOR)
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=slack):
        raise InvalidInput("inertia", value, "is not symmetric")
    # symmetric within rounding: keep the symmetric part (π reads one half),
    # and check that one (eigvalsh would read only the lower triangle)
    inertia = (inertia + inertia.T) / 2
    principal = np.linalg.eigvalsh(inertia)
    if principal[0] < -slack:
        raise InvalidInput("inertia", value, "is not positive semi-definite")
    if principal[0] + principal[1] < principal[2] - slack:
        raise InvalidInput(
            "inertia", value, "violates the triangle inequality of a rigid body"
        )
    if mass == 0.0 and principal[2] > _INERTIA_FLOOR:
        raise InvalidInput("inertia", value, "is non-zero for a massless body")
    return inertia


@dataclass(frozen=True, eq=False)
class RigidInertia:
    """Mass, centre of mass and rotational inertia of a rigid body.

    The frame is the owner's to state (:class:`Payload`: the tool frame;
    :meth:`ArmModel.composite_inertia`: the mount frame).

    Args:
        mass: Mass [kg], ≥ 0.
        com: Centre of mass [m], in the frame.
        inertia: Rotational inertia about the centre of mass, axes of the
            frame [kg·m²]; ``None`` for a point mass.
    """

    mass: float
    com: np.ndarray = (0.0, 0.0, 0.0)  # type: ignore[assignment]
    inertia: np.ndarray | None = None

    def __post_init__(self) -> None:
        mass = as_scalar("mass", self.mass, minimum=0.0)
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "com", frozen(as_vector("com", self.com, 3)))
        inertia = _checked_inertia(self.inertia, mass)
        object.__setattr__(self, "inertia", frozen(inertia))
        # π is asked for on every torque call: compute it once
        object.__setattr__(self, "_params", frozen(self._compute_parameters()))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RigidInertia):
            return NotImplemented
        return type(self) is type(other) and bool(
            self.mass == other.mass
            and np.array_equal(self.com, other.com)
            and np.array_equal(self.inertia, other.inertia)
        )

    __hash__ = None  # type: ignore[assignment]  # holds arrays

    def dynamic_parameters(self) -> np.ndarray:
        """π = ``[m, m·cx, m·cy, m·cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` (read-only).

        The inertia entries are about the frame's *origin* (Pinocchio's order
        and convention) [kg, kg·m, kg·m²].
        """
        return self._params  # type: ignore[attr-defined]

    def _compute_parameters(self) -> np.ndarray:
        # Pinocchio's own conversion, as the arm's bodies get (parallel axis)
        return pin.Inertia(self.mass, self.com, self.inertia).toDynamicParameters()


#: Above this a payload is implausible for a UAV's gripper [kg]: said, not
#: refused (a typo in grams, a test rig).
PLAUSIBLE_PAYLOAD = 20.0


@dataclass(frozen=True, eq=False)
class Payload(RigidInertia):
    """The object held by the gripper.

    Args:
        mass: Payload mass [kg], ≥ 0 (above :data:`PLAUSIBLE_PAYLOAD` a
            warning names it).
        com: Payload centre of mass in the tool frame [m].
        inertia: Inertia about the centre of mass, tool-frame axes [kg·m²];
            ``None`` for a point mass.
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.mass > PLAUSIBLE_PAYLOAD:
            warnings.warn(
                f"payload mass {self.mass} kg is implausible for a UAV's gripper "
                f"(> {PLAUSIBLE_PAYLOAD} kg): grams given as kilograms?",
                stacklevel=3,
            )

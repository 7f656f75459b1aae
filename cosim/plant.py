"""The arm on a moving UAV in Drake: :class:`ArmPlant`.

Drake parses the same (re-rooted) URDF as :class:`dynamics.ArmModel`, so its
root body is the mount, floating. The UAV's motion is prescribed: at every
step the mount's pose, velocity and acceleration come from the scenario, and
the arm's joint accelerations follow from Drake's mass matrix, bias and
gravity terms::

    M_aa q̈ = τ + g_a − C_a − M_ab v̇_base

with the arm's armature (the servos' reflected rotor inertia) on the
diagonal of ``M_aa``. The UAV holds each stage's attitude (:func:`stage_attitude`)
and may oscillate along a world direction (:func:`base_state`).

A payload body is welded to the tool frame; its mass and centre of mass are
context parameters, set per stage (grasp, release) without rebuilding.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from dynamics import ArmModel, BaseMotion
from dynamics.validation import frozen

from .scenario import BaseOscillation, BaseTilt, Stage

_ZERO = frozen(np.zeros(3))


def stage_attitude(stage: Stage) -> BaseMotion:
    """The attitude the UAV holds during ``stage``, at rest (hover: level)."""
    base = stage.base
    if isinstance(base, (BaseTilt, BaseOscillation)):
        return BaseMotion.tilted(base.roll, base.pitch)
    return BaseMotion.hover()


class BaseState:
    """The mount's motion at one instant, world frame (Drake's conventions).

    The attitude is held through a stage (tilts do not rotate): it is the
    stage's :func:`stage_attitude`, shared by every instant of the stage.
    """

    __slots__ = ("acceleration", "attitude", "position", "velocity")

    #: The mount does not rotate [rad/s], [rad/s²] (world frame).
    angular_velocity = _ZERO
    angular_acceleration = _ZERO

    def __init__(
        self, attitude: BaseMotion, position=_ZERO, velocity=_ZERO, acceleration=_ZERO
    ) -> None:
        self.attitude = attitude  # its rotation is R_WM (3×3)
        self.position = position  # [m], world
        self.velocity = velocity  # [m/s], world
        self.acceleration = acceleration  # [m/s²], world, gravity excluded

    def motion_vector(self) -> np.ndarray:
        """:meth:`dynamics.BaseMotion.as_vector` of what the UAV's IMU reports."""
        # angular velocity and acceleration are zero in any frame
        return np.concatenate(
            [
                self.attitude.orientation_xyzw,
                self.angular_velocity,
                self.angular_acceleration,
                self.acceleration,
            ]
        )


def base_state(
    stage: Stage, t_in_stage: float, attitude: BaseMotion | None = None
) -> BaseState:
    """The mount's motion ``t_in_stage`` seconds into ``stage`` [s].

    ``attitude``: the stage's :func:`stage_attitude`, if already at hand.
    """
    attitude = stage_attitude(stage) if attitude is None else attitude
    base = stage.base
    if not isinstance(base, BaseOscillation):
        return BaseState(attitude)
    w = 2 * np.pi * base.frequency  # [rad/s]
    d = np.asarray(base.direction)
    phase = w * t_in_stage
    return BaseState(
        attitude,
        base.amplitude * np.sin(phase) * d,
        base.amplitude * w * np.cos(phase) * d,
        -base.amplitude * w * w * np.sin(phase) * d,
    )


def _block(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice if its entries run on by one, else itself."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def _is_slice(index) -> bool:
    return isinstance(index, slice)


class ArmPlant:
    """Drake's dynamics of an :class:`ArmModel` with a prescribed base.

    Args:
        arm: The arm (its URDF, as re-rooted at the mount); its
            :attr:`~dynamics.ArmModel.armature` (reflected rotor inertia per
            joint [kg·m²]) is added to the mass matrix's diagonal.
    """

    def __init__(self, arm: ArmModel) -> None:
        plant = MultibodyPlant(time_step=0.0)
        (instance,) = Parser(plant).AddModelsFromString(arm.chain.urdf_xml, "urdf")
        tool = plant.GetBodyByName(arm.chain.tool_frame)
        # a point payload; its mass is a context parameter set per stage
        self.payload = plant.AddRigidBody(
            "skyscale_payload",
            instance,
            SpatialInertia(1.0, np.zeros(3), UnitInertia(0, 0, 0)),
        )
        plant.WeldFrames(tool.body_frame(), self.payload.body_frame())
        plant.Finalize()
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.root = plant.GetBodyByName(arm.chain.mount_frame)
        # the mount's own link belongs to the UAV (ArmModel.mount_wrench
        # leaves it out); its inertia enters only the mount's rows, which
        # the arm's motion never reads, so drop it there for mount_wrench
        self.root.SetSpatialInertiaInBodyFrame(
            self.context, SpatialInertia(0.0, np.zeros(3), UnitInertia(0, 0, 0))
        )
        joints = [plant.GetJointByName(name) for name in arm.joint_names]
        self.q_index = np.array([j.position_start() for j in joints])
        self.v_index = np.array([j.velocity_start() for j in joints])
        start = self.root.floating_velocities_start_in_v()
        self.base_index = np.arange(start, start + 6)
        self.rotor = np.diag(arm.armature)
        # the joints' and the mount's blocks of Drake's matrices: slices
        # where the indices run on (a chain's do), cheaper than fancy indexing
        self._a, self._b = _block(self.v_index), _block(self.base_index)
        a, b = self._a, self._b
        self._aa = (a, a) if _is_slice(a) else np.ix_(self.v_index, self.v_index)
        both = _is_slice(a) and _is_slice(b)
        self._ab = (a, b) if both else np.ix_(self.v_index, self.base_index)
        self._q_root = self.root.floating_positions_start()
        self._x = plant.GetPositionsAndVelocities(self.context).copy()
        self._nq = plant.num_positions()
        # where the joints sit in Drake's state vector, worked out once
        self._q_at = _block(self.q_index)
        self._v_at = _block(self._nq + self.v_index)
        self.set_payload(0.0)

    def set_payload(self, mass: float, com=(0.0, 0.0, 0.0)) -> None:
        """A point payload: mass [kg] at ``com`` [m, tool frame]."""
        # Drake keeps the unit inertia about the body's origin, so a point
        # mass off the origin needs its parallel-axis term there (setting
        # only the centre of mass left it a body with no inertia about the
        # tool origin: the wrong dynamics for an offset payload)
        com = np.asarray(com, dtype=float)
        self.payload.SetSpatialInertiaInBodyFrame(
            self.context, SpatialInertia(float(mass), com, UnitInertia.PointMass(com))
        )

    def _set_state(self, q, v, base: BaseState) -> None:
        # one write of Drake's state vector: free body [qw qx qy qz x y z],
        # [ω v] (world), then the joints
        x, r = self._x, self._q_root
        quat = base.attitude.orientation_xyzw
        x[r] = quat[3]
        x[r + 1 : r + 4] = quat[:3]
        x[r + 4 : r + 7] = base.position
        vr = self._nq + self.base_index[0]
        x[vr : vr + 3] = base.angular_velocity
        x[vr + 3 : vr + 6] = base.velocity
        x[self._q_at] = q
        x[self._v_at] = v
        self.plant.SetPositionsAndVelocities(self.context, x)

    def dynamics(self, q, v, base: BaseState) -> tuple[np.ndarray, np.ndarray]:
        """Arm mass matrix (rotor inertia included) and the torque-free rhs.

        Returns ``(M_aa, f)`` with ``M_aa q̈ = τ + f`` [kg·m², N·m].
        """
        self._set_state(q, v, base)
        plant, ctx = self.plant, self.context
        mass = plant.CalcMassMatrix(ctx)
        rhs = plant.CalcGravityGeneralizedForces(ctx) - plant.CalcBiasTerm(ctx)
        base_accel = np.concatenate([base.angular_acceleration, base.acceleration])
        m_aa = mass[self._aa] + self.rotor
        f = rhs[self._a] - mass[self._ab] @ base_accel
        self._last = (mass, rhs, base.attitude.rotation)
        return m_aa, f

    def mount_wrench(self, vdot, base_acceleration) -> np.ndarray:
        """The wrench arm and payload put on the UAV at the last
        :meth:`dynamics` call's state, as :meth:`dynamics.ArmModel.mount_wrench`
        gives it: (6,) force [N] then torque [N·m] about the mount origin, in
        the mount frame.

        From the rows of that call's mass matrix and bias that belong to the
        floating mount: the generalised force the mount must supply is
        ``M_bb a_b + M_ba q̈ − f_b`` (Drake's: torque about the mount origin
        then force, world frame), and the UAV feels its opposite.

        Args:
            vdot: Joint accelerations (nq,) [rad/s²].
            base_acceleration: The mount's angular then linear acceleration
                (6,), world frame [rad/s², m/s²], gravity excluded.
        """
        mass, rhs, rotation = self._last
        accel = np.zeros(len(rhs))
        accel[self._b] = base_acceleration
        accel[self._a] = vdot
        b = self._b
        supplied = mass[b] @ accel - rhs[b]
        # the opposite, force first, each turned into the mount frame
        return (supplied[[3, 4, 5, 0, 1, 2]].reshape(2, 3) @ -rotation).ravel()

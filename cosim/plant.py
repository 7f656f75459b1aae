"""The arm on a moving UAV in Drake: :class:`ArmPlant`.

Drake parses the same (re-rooted) URDF as :class:`dynamics.ArmModel`, so its
root body is the mount, floating. The UAV's motion is prescribed: at every
step the mount's pose, velocity and acceleration come from the scenario, and
the arm's joint accelerations follow from Drake's mass matrix, bias and
gravity terms::

    M_aa q̈ = τ + g_a − C_a − M_ab v̇_base

A payload body is welded to the tool frame; its mass and centre of mass are
context parameters, set per stage (grasp, release) without rebuilding.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from dynamics import ArmModel, BaseMotion

from .scenario import BaseOscillation, BaseTilt, Stage


class BaseState:
    """The mount's motion at one instant, world frame (Drake's conventions)."""

    __slots__ = (
        "acceleration",
        "angular_acceleration",
        "angular_velocity",
        "position",
        "quaternion_wxyz",
        "rotation",
        "velocity",
    )

    def __init__(self, rotation, position, velocity, acceleration) -> None:
        self.rotation = rotation  # R_WM (3×3)
        self.position = position  # [m], world
        self.velocity = velocity  # [m/s], world
        self.acceleration = acceleration  # [m/s²], world, gravity excluded
        self.angular_velocity = np.zeros(3)  # [rad/s] (tilts are held)
        self.angular_acceleration = np.zeros(3)  # [rad/s²]
        self.quaternion_wxyz = None  # filled in once, when first needed

    def motion(self) -> BaseMotion:
        """As :class:`dynamics.BaseMotion` (what the UAV's IMU reports)."""
        quat = RotationMatrix(self.rotation).ToQuaternion()  # Drake: w, x, y, z
        return BaseMotion(
            (quat.x(), quat.y(), quat.z(), quat.w()),
            self.rotation.T @ self.angular_velocity,
            self.rotation.T @ self.angular_acceleration,
            self.acceleration,
        )


def base_state(stage: Stage, t_in_stage: float) -> BaseState:
    """The mount's motion ``t_in_stage`` seconds into ``stage`` [s]."""
    base = stage.base
    if isinstance(base, (BaseTilt, BaseOscillation)):
        rotation = (
            RotationMatrix.MakeYRotation(base.pitch)
            @ RotationMatrix.MakeXRotation(base.roll)
        ).matrix()
    else:
        rotation = np.eye(3)
    zero = np.zeros(3)
    if not isinstance(base, BaseOscillation):
        return BaseState(rotation, zero, zero, zero)
    w = 2 * np.pi * base.frequency  # [rad/s]
    d = np.asarray(base.direction)
    phase = w * t_in_stage
    return BaseState(
        rotation,
        base.amplitude * np.sin(phase) * d,
        base.amplitude * w * np.cos(phase) * d,
        -base.amplitude * w * w * np.sin(phase) * d,
    )


class ArmPlant:
    """Drake's dynamics of an :class:`ArmModel` with a prescribed base.

    Args:
        arm: The arm (its URDF, as re-rooted at the mount).
        rotor_inertia: Reflected rotor inertia per joint, added to the mass
            matrix's diagonal [kg·m²].
    """

    def __init__(self, arm: ArmModel, rotor_inertia) -> None:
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
        joints = [plant.GetJointByName(name) for name in arm.joint_names]
        self.q_index = np.array([j.position_start() for j in joints])
        self.v_index = np.array([j.velocity_start() for j in joints])
        start = self.root.floating_velocities_start_in_v()
        self.base_index = np.arange(start, start + 6)
        self.rotor = np.diag(np.asarray(rotor_inertia, dtype=float))
        self._aa = np.ix_(self.v_index, self.v_index)
        self._ab = np.ix_(self.v_index, self.base_index)
        self._q_root = self.root.floating_positions_start()
        self._x = plant.GetPositionsAndVelocities(self.context).copy()
        self._nq = plant.num_positions()
        self.set_payload(0.0)

    def set_payload(self, mass: float, com=(0.0, 0.0, 0.0)) -> None:
        """Payload mass [kg] and centre of mass in the tool frame [m]."""
        self.payload.SetMass(self.context, float(mass))
        self.payload.SetCenterOfMassInBodyFrame(
            self.context, np.asarray(com, dtype=float)
        )

    def _set_state(self, q, v, base: BaseState) -> None:
        # one write of Drake's state vector: free body [qw qx qy qz x y z],
        # [ω v] (world), then the joints
        x, r = self._x, self._q_root
        if base.quaternion_wxyz is None:
            quat = RotationMatrix(base.rotation).ToQuaternion()
            base.quaternion_wxyz = np.array([quat.w(), quat.x(), quat.y(), quat.z()])
        x[r : r + 4] = base.quaternion_wxyz
        x[r + 4 : r + 7] = base.position
        vr = self._nq + self.base_index[0]
        x[vr : vr + 3] = base.angular_velocity
        x[vr + 3 : vr + 6] = base.velocity
        x[self.q_index] = q
        x[self._nq + self.v_index] = v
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
        a = self.v_index
        m_aa = mass[self._aa] + self.rotor
        f = rhs[a] - mass[self._ab] @ base_accel
        return m_aa, f

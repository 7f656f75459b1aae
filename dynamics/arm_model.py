"""Exact rigid-body dynamics of an arm on a moving UAV: :class:`ArmModel`.

The arm is a Pinocchio model built from the URDF re-rooted at the mount
(:mod:`dynamics.urdf_chain`), with a free-flyer joint at the mount. The UAV's
motion enters as that joint's prescribed position, velocity and acceleration,
so one call of the recursive Newton–Euler algorithm (RNEA) gives the joint
torques *and* the wrench at the mount, gravity, tilt, base acceleration,
Coriolis and centrifugal terms included. The mount body's own inertia (the
UAV, or a servo case bolted to it) is taken out of the model and kept as
:attr:`ArmModel.mount_inertia`: it loads no joint and is not the arm's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from .base_motion import GRAVITY, BaseMotion
from .casadi_twin import CasadiTwin
from .exceptions import InvalidInput, URDFError
from .payload import Payload, RigidInertia
from .resources import urdf_path
from .urdf_chain import ArmChain, load_chain
from .validation import as_vector, frozen

_HOVER = BaseMotion.hover()


def _rigid_inertia(inertia: pin.Inertia) -> RigidInertia:
    return RigidInertia(
        float(inertia.mass), inertia.lever.copy(), inertia.inertia.copy()
    )


class ArmModel:
    """An arm under a UAV, from its mount to its tool, modelled exactly.

    Build one with :meth:`from_urdf`. Joint coordinates ``q`` [rad or m],
    velocities ``v`` and accelerations ``a`` are in the order of
    :attr:`joint_names` (from the mount outwards).

    Attributes:
        chain: What was read from the URDF.
        mount_inertia: Mass properties of everything rigidly attached to the
            mount (in the mount frame): the UAV body if the URDF has one.
        armature: Reflected rotor inertia per joint [kg·m²] (URDF has no
            tag for it): a servo's motor spins gear-ratio times faster than
            its joint, so its rotor adds ``N² J_rotor`` to the joint's
            inertia, and ``armature · a`` to the torque the servo applies.
    """

    def __init__(self, chain: ArmChain, armature=None) -> None:
        self.chain = chain
        try:
            model = pin.buildModelFromXML(chain.urdf_xml, pin.JointModelFreeFlyer())
        except (RuntimeError, ValueError) as exc:
            raise URDFError(chain.source, f"Pinocchio cannot load it: {exc}") from exc
        n = self._nq = len(chain.joint_names)
        if model.nq != 7 + n or model.nv != 6 + n:
            raise URDFError(chain.source, "Pinocchio's joints differ from the chain's")
        if tuple(model.names[2:]) != chain.joint_names:
            raise URDFError(chain.source, f"joint order {list(model.names[2:])}")
        rotor = as_vector("armature", np.zeros(n) if armature is None else armature, n)
        if (rotor < 0).any():
            raise InvalidInput("armature", armature, "must be ≥ 0 [kg·m²]")
        model.armature[6:] = rotor
        self.armature = frozen(rotor.copy())
        self.mount_inertia = _rigid_inertia(model.inertias[1])
        model.inertias[1] = pin.Inertia.Zero()
        model.gravity = pin.Motion(np.array([0.0, 0.0, -GRAVITY, 0.0, 0.0, 0.0]))
        self.model = model
        self.data = model.createData()
        # a link's frame: a joint of the same name has a frame too
        self.tool_frame_id = model.getFrameId(chain.tool_frame, pin.FrameType.BODY)
        tool = model.frames[self.tool_frame_id]
        self._tool_joint = tool.parentJoint
        self._tool_placement = tool.placement
        self._q = pin.neutral(model)
        self._v = np.zeros(model.nv)
        self._a = np.zeros(model.nv)
        self._zero = frozen(np.zeros(n))
        self._twin = None
        self._identity: dict | None = None

    # ------------------------------------------------------------------ build
    @classmethod
    def from_urdf(
        cls,
        path: str | Path | None = None,
        mount_frame: str = "mount",
        tool_frame: str = "gripper",
        armature=None,
    ) -> ArmModel:
        """Load an arm from a URDF file.

        Args:
            path: The URDF; ``None`` for the paper's arm (``urdf/paper_arm.urdf``).
            mount_frame: Link rigidly attached to the UAV where the arm hangs.
            tool_frame: Link where the gripper holds the payload.
            armature: Reflected rotor inertia per joint [kg·m²]; default 0.

        Raises:
            URDFError, FrameNotFound, NotSerialChain: see
                :func:`dynamics.urdf_chain.load_chain`.
        """
        path = urdf_path() if path is None else path
        chain = load_chain(path, mount_frame=mount_frame, tool_frame=tool_frame)
        return cls(chain, armature)

    @classmethod
    def from_urdf_string(
        cls,
        text: str,
        mount_frame: str = "mount",
        tool_frame: str = "gripper",
        armature=None,
    ) -> ArmModel:
        """Like :meth:`from_urdf`, from URDF XML text."""
        chain = load_chain(text=text, mount_frame=mount_frame, tool_frame=tool_frame)
        return cls(chain, armature)

    # ------------------------------------------------------------- properties
    @property
    def nq(self) -> int:
        """Number of joints of the arm."""
        return self._nq

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The arm's joints, from the mount outwards."""
        return self.chain.joint_names

    @property
    def lower_limits(self) -> np.ndarray:
        """Lower joint limits from the URDF [rad or m]."""
        return self.chain.lower

    @property
    def upper_limits(self) -> np.ndarray:
        """Upper joint limits from the URDF [rad or m]."""
        return self.chain.upper

    @property
    def identity(self) -> dict[str, object]:
        """What a recording keeps of the arm it was made on: the URDF's robot
        ``name``, the ``joints`` in order and a ``fingerprint`` (12 hex digits)
        of the arm's geometry and inertia: each joint's type, axis and
        placement, each body's inertia, the tool frame (rounded to 1e-9; not
        the armature, which is the servos')."""
        if self._identity is None:
            import hashlib

            model, digest = self.model, hashlib.sha256()
            digest.update("|".join(self.joint_names).encode())
            numbers = []
            for i in range(1, model.njoints):
                joint = model.joints[i]
                digest.update(joint.shortname().encode())
                axis = getattr(joint.extract(), "axis", None)
                if axis is not None:  # unaligned revolute and prismatic joints
                    numbers.append(np.asarray(axis, dtype=float))
                numbers.append(model.jointPlacements[i].homogeneous.ravel())
                numbers.append(model.inertias[i].toDynamicParameters())
            numbers.append(
                model.frames[self.tool_frame_id].placement.homogeneous.ravel()
            )
            values = np.round(np.concatenate([np.ravel(x) for x in numbers]), 9) + 0.0
            digest.update(values.tobytes())
            self._identity = {
                "name": self.chain.robot_name,
                "joints": tuple(self.joint_names),
                "fingerprint": digest.hexdigest()[:12],
            }
        return dict(self._identity)

    def __repr__(self) -> str:
        return (
            f"ArmModel({self.chain.robot_name!r}, {self.chain.mount_frame!r} → "
            f"{self.chain.tool_frame!r}, joints={list(self.joint_names)})"
        )

    # ---------------------------------------------------------------- helpers
    def _load_state(self, q, v, a, base: BaseMotion | None) -> None:
        """Fill the free-flyer model's q, v, a from the arm's state and the base."""
        n = self._nq
        self._q[7:] = as_vector("q", q, n)
        self._v[6:] = self._zero if v is None else as_vector("v", v, n)
        self._a[6:] = self._zero if a is None else as_vector("a", a, n)
        base = _HOVER if base is None else base
        if type(base) is not BaseMotion and not isinstance(base, BaseMotion):
            raise TypeError(f"base must be a BaseMotion, got {type(base).__name__}")
        self._q[3:7] = base.orientation_xyzw  # Pinocchio's free flyer: xyzw
        # The mount origin's velocity is taken as zero at this instant: it
        # drops out of the dynamics (Galilean invariance), and with it the
        # body-frame derivative of the twist is R_WMᵀ a plus α.
        self._v[3:6] = base.angular_velocity
        self._a[0:3] = base.linear_acceleration_mount
        self._a[3:6] = base.angular_acceleration

    def _payload_params(self, payload: Payload | None) -> np.ndarray | None:
        if payload is None:
            return None
        if not isinstance(payload, RigidInertia):
            raise TypeError(f"payload must be a Payload, got {type(payload).__name__}")
        return payload.dynamic_parameters()

    def _generalized_forces(self, q, v, a, base, payload) -> np.ndarray:
        """RNEA on the free-flyer model: mount wrench (6) then joint torques (nq)."""
        pi = self._payload_params(payload)
        self._load_state(q, v, a, base)
        model = self.model
        if pi is None or pi[0] == 0.0:
            return pin.rnea(model, self.data, self._q, self._v, self._a).copy()
        # One RNEA pass with the payload welded to the tool's body: cheaper
        # than regressor and Jacobian, and the same rigid-body physics.
        joint = self._tool_joint
        own = model.inertias[joint].copy()  # the vector hands out references
        model.inertias[joint] = own + self._tool_placement.act(
            pin.Inertia.FromDynamicParameters(pi)
        )
        try:
            return pin.rnea(model, self.data, self._q, self._v, self._a).copy()
        finally:
            model.inertias[joint] = own

    # -------------------------------------------------------------------- API
    def mass_matrix(self, q) -> np.ndarray:
        """The joints' mass matrix M(q) (nq, nq) [kg·m²]: ∂τ/∂a, the torque
        each joint needs per unit of each joint's acceleration (the
        servos' armature included, the base's motion held)."""
        self._load_state(q, None, None, None)
        # the free flyer's mass matrix, upper triangle filled by Pinocchio;
        # the arm's block is its last nq rows and columns
        full = pin.crba(self.model, self.data, self._q)[6:, 6:]
        return np.triu(full) + np.triu(full, 1).T

    def joint_torques(self, q, v=None, a=None, base=None, payload=None) -> np.ndarray:
        """Torques the joint actuators must apply [N·m] (force [N] for prismatic).

        Exact rigid-body inverse dynamics (Pinocchio RNEA): gravity, the base's
        attitude, linear and angular acceleration and angular velocity, and
        the arm's own motion (Coriolis, centrifugal, inertial terms).

        Args:
            q: Joint positions (nq,) [rad].
            v: Joint velocities (nq,) [rad/s]; ``None`` for zero.
            a: Joint accelerations (nq,) [rad/s²]; ``None`` for zero.
            base: The UAV's motion at the mount; ``None`` for hover.
            payload: The held object (tool frame); ``None`` for none.

        Returns:
            (nq,) actuator torques, positive along each joint's URDF axis.

        Raises:
            InvalidInput: q, v or a of the wrong length or with NaN/inf.
        """
        return self._generalized_forces(q, v, a, base, payload)[6:]

    def payload_regressor(self, q, v=None, a=None, base=None) -> np.ndarray:
        """Regressor Y (nq, 10) with ``τ_payload = Y @ payload.dynamic_parameters()``.

        Columns are Pinocchio's ``[m, mcx, mcy, mcz, Ixx, Ixy, Iyy, Ixz, Iyz,
        Izz]`` of the payload about the tool frame's origin, in tool-frame
        axes [kg, kg·m, kg·m²]. Arguments as :meth:`joint_torques`.
        """
        return self._rnea_and_regressor(q, v, a, base)[1][6:]

    def _rnea_and_regressor(self, q, v, a, base) -> tuple[np.ndarray, np.ndarray]:
        """One RNEA pass: generalized forces (6 + nq,) and regressor (6 + nq, 10).

        The forces are Pinocchio's buffer: copy them to keep them.
        """
        self._load_state(q, v, a, base)
        model, data = self.model, self.data
        forces = pin.rnea(model, data, self._q, self._v, self._a)
        # the tool body's regressor, carried to every generalized force
        body = pin.frameBodyRegressor(model, data, self.tool_frame_id)
        jac = pin.computeFrameJacobian(
            model, data, self._q, self.tool_frame_id, pin.ReferenceFrame.LOCAL
        )
        return forces, jac.T @ body

    def torques_and_regressor(
        self, q, v=None, a=None, base=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`joint_torques` without payload and :meth:`payload_regressor`.

        One RNEA pass for both, as a fit needs them at every sample: (nq,)
        [N·m] and (nq, 10). Arguments as :meth:`joint_torques`.
        """
        forces, regressor = self._rnea_and_regressor(q, v, a, base)
        return forces[6:].copy(), regressor[6:]

    def mount_wrench(self, q, v=None, a=None, base=None, payload=None) -> np.ndarray:
        """Wrench that arm and payload exert on the UAV, at the mount.

        Arguments as :meth:`joint_torques`.

        Returns:
            (6,) force [N] then torque [N·m], about the mount origin, in the
            mount frame. In hover with the arm at rest the force is the
            weight of arm and payload, ``(0, 0, −m g)``.
        """
        return -self._generalized_forces(q, v, a, base, payload)[:6]

    def mount_wrench_regressor(self, q, v=None, a=None, base=None) -> np.ndarray:
        """(6, 10) regressor of the payload's part of :meth:`mount_wrench`."""
        return -self._rnea_and_regressor(q, v, a, base)[1][:6]

    def tool_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (3×3) and position [m] of the tool frame in the mount frame."""
        self._load_state(q, None, None, None)
        pin.framesForwardKinematics(self.model, self.data, self._q)
        placement = self.data.oMf[self.tool_frame_id]
        return placement.rotation.copy(), placement.translation.copy()

    def composite_inertia(
        self, q, payload: Payload | None = None, vehicle: RigidInertia | None = None
    ) -> RigidInertia:
        """Mass properties of arm (+ payload, + vehicle) as one rigid body.

        Args:
            q: Joint positions (nq,) [rad].
            payload: The held object (tool frame), or ``None``.
            vehicle: The UAV's own mass properties in the mount frame, to get
                the whole vehicle's; :attr:`mount_inertia` is the one the
                URDF holds (the UAV body of ``paper_arm_on_quadrotor.urdf``).

        Returns:
            Mass [kg], centre of mass [m] and inertia about it [kg·m²], in the
            mount frame.
        """
        self._load_state(q, None, None, None)
        model, data = self.model, self.data
        pin.framesForwardKinematics(model, data, self._q)
        total = pin.Inertia.Zero()
        for i in range(2, model.njoints):
            total += data.oMi[i].act(model.inertias[i])
        pi = self._payload_params(payload)
        if pi is not None and payload.mass > 0.0:  # welded at the tool
            tool = data.oMf[self.tool_frame_id]
            total += tool.act(pin.Inertia.FromDynamicParameters(pi))
        if vehicle is not None:  # given in the mount frame already
            total += pin.Inertia(vehicle.mass, vehicle.com, vehicle.inertia)
        return _rigid_inertia(total)

    def casadi_twin(self):
        """The CasADi twin of this model, built once (:mod:`dynamics.casadi_twin`)."""
        if self._twin is None:
            self._twin = CasadiTwin(self)
        return self._twin

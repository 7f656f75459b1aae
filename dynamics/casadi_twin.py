"""The CasADi twin of an :class:`~dynamics.ArmModel`: symbolic RNEA and regressor.

The PyPI build of Pinocchio has no ``pinocchio.casadi``, and adam-robotics'
RNEA takes no joint or base accelerations, so the twin is a recursive
Newton–Euler pass written here in CasADi ``SX`` over the *same* Pinocchio
model (joint placements, axes and inertias read from it). Spatial vectors are
in body coordinates, linear part first, as in Pinocchio. Gravity enters as a
fictitious upward acceleration of the mount.

The payload is one more body welded to the tool frame, with symbolic dynamic
parameters π; its torques are linear in π, so ``Y = ∂τ/∂π`` is the exact
regressor. Both functions can be generated as C (:meth:`CasadiTwin.generate_c`).

Function inputs (all column vectors):
    q, v, a: joint positions [rad], velocities [rad/s], accelerations [rad/s²];
    base: 13 numbers ``[x, y, z, w, ω(3), α(3), a(3)]`` as
        :meth:`BaseMotion.as_vector` (quaternion normalised inside);
    pi: 10 payload parameters as :meth:`Payload.dynamic_parameters`.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from .base_motion import (
    ANGULAR_ACCELERATION,
    ANGULAR_VELOCITY,
    BASE_SIZE,
    GRAVITY_WORLD,
    LINEAR_ACCELERATION,
    ORIENTATION,
    BaseMotion,
    rotation_rows,
)
from .payload import Payload

TORQUES_NAME = "skyscale_torques"
REGRESSOR_NAME = "skyscale_regressor"
MASS_PROPERTIES_NAME = "skyscale_mass_properties"


def _rotation_xyzw(quat) -> ca.SX:
    rows = rotation_rows(*(quat[i] / ca.norm_2(quat) for i in range(4)))
    return ca.vertcat(*(ca.horzcat(*row) for row in rows))


def _axis_rotation(axis: np.ndarray, angle) -> ca.SX:
    """Rodrigues' formula for a unit axis and a symbolic angle."""
    k = ca.SX(pin.skew(np.asarray(axis, dtype=float)))
    return ca.SX.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


class _Motion:
    """A spatial motion vector (linear, angular) in some body's coordinates."""

    def __init__(self, lin, ang):
        self.lin, self.ang = lin, ang

    def to_child(self, rot, pos) -> _Motion:
        """Express in a child frame at ``pos`` rotated by ``rot`` from this one."""
        return _Motion(rot.T @ (self.lin + ca.cross(self.ang, pos)), rot.T @ self.ang)

    def __add__(self, other: _Motion) -> _Motion:
        return _Motion(self.lin + other.lin, self.ang + other.ang)

    def cross(self, other: _Motion) -> _Motion:
        return _Motion(
            ca.cross(self.ang, other.lin) + ca.cross(self.lin, other.ang),
            ca.cross(self.ang, other.ang),
        )


def _body_force(params, vel: _Motion, acc: _Motion):
    """Newton–Euler wrench (force, torque) of a body with parameters π."""

    def momentum(m: _Motion):
        mass, first = params[0], params[1:4]
        i = params[4:10]
        inertia = ca.vertcat(
            ca.horzcat(i[0], i[1], i[3]),
            ca.horzcat(i[1], i[2], i[4]),
            ca.horzcat(i[3], i[4], i[5]),
        )
        return (
            mass * m.lin - ca.cross(first, m.ang),
            inertia @ m.ang + ca.cross(first, m.lin),
        )

    f_acc, n_acc = momentum(acc)
    h_lin, h_ang = momentum(vel)
    force = f_acc + ca.cross(vel.ang, h_lin)
    torque = n_acc + ca.cross(vel.ang, h_ang) + ca.cross(vel.lin, h_lin)
    return force, torque


class CasadiTwin:
    """CasADi functions equal to an :class:`ArmModel`'s torques and regressor.

    Attributes:
        torques: ``Function(q, v, a, base, pi) → (tau (nq,), wrench (6,))``:
            joint torques [N·m] and the wrench on the UAV at the mount (force
            [N], torque [N·m], mount frame), payload included.
        regressor: ``Function(q, v, a, base) → (Y (nq, 10), Y_mount (6, 10))``.
        mass_properties: ``Function(q, pi) → (mass, com (3,))``: mass [kg]
            and centre of mass [m, mount frame] of the arm's moving links
            plus the payload, as :meth:`ArmModel.composite_inertia`.
    """

    def __init__(self, arm) -> None:
        model = arm.model
        n = arm.nq
        q, v, a = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("a", n)
        base, pi = ca.SX.sym("base", BASE_SIZE), ca.SX.sym("pi", 10)
        rot_wm = _rotation_xyzw(base[ORIENTATION])
        vel = {1: _Motion(ca.SX.zeros(3), base[ANGULAR_VELOCITY])}
        specific = base[LINEAR_ACCELERATION] - GRAVITY_WORLD
        acc = {1: _Motion(rot_wm.T @ specific, base[ANGULAR_ACCELERATION])}
        data = model.createData()
        pin.computeJointJacobians(model, data, pin.neutral(model))
        frames, subspace = {}, {}
        for i in range(2, model.njoints):
            k = i - 2
            s = pin.getJointJacobian(model, data, i, pin.LOCAL)[
                :, model.joints[i].idx_v
            ]
            placement = model.jointPlacements[i]
            rot_p, pos_p = ca.SX(placement.rotation), ca.SX(placement.translation)
            if np.linalg.norm(s[3:]) > 0.5:  # revolute about s[3:]
                rot, pos = rot_p @ _axis_rotation(s[3:], q[k]), pos_p
            else:  # prismatic along s[:3]
                rot, pos = rot_p, pos_p + rot_p @ ca.SX(s[:3]) * q[k]
            frames[i], subspace[i] = (rot, pos), _Motion(ca.SX(s[:3]), ca.SX(s[3:]))
            parent = model.parents[i]
            joint_vel = _Motion(subspace[i].lin * v[k], subspace[i].ang * v[k])
            vel[i] = vel[parent].to_child(rot, pos) + joint_vel
            acc[i] = (
                acc[parent].to_child(rot, pos)
                + _Motion(subspace[i].lin * a[k], subspace[i].ang * a[k])
                + vel[i].cross(joint_vel)
            )
        force = {
            i: _body_force(
                ca.SX(model.inertias[i].toDynamicParameters()), vel[i], acc[i]
            )
            for i in range(1, model.njoints)
        }
        tool = model.frames[arm.tool_frame_id]
        t_rot, t_pos = ca.SX(tool.placement.rotation), ca.SX(tool.placement.translation)
        t_vel = vel[tool.parentJoint].to_child(t_rot, t_pos)
        t_acc = acc[tool.parentJoint].to_child(t_rot, t_pos)
        f_t, n_t = _body_force(pi, t_vel, t_acc)
        f_j, n_j = force[tool.parentJoint]
        force[tool.parentJoint] = (
            f_j + t_rot @ f_t,
            n_j + t_rot @ n_t + ca.cross(t_pos, t_rot @ f_t),
        )
        tau = [None] * n
        for i in range(model.njoints - 1, 1, -1):
            f_i, n_i = force[i]
            tau[i - 2] = (
                ca.dot(subspace[i].lin, f_i)
                + ca.dot(subspace[i].ang, n_i)
                + float(model.armature[model.joints[i].idx_v]) * a[i - 2]
            )
            rot, pos = frames[i]
            f_p, n_p = force[model.parents[i]]
            force[model.parents[i]] = (
                f_p + rot @ f_i,
                n_p + rot @ n_i + ca.cross(pos, rot @ f_i),
            )
        tau = ca.vertcat(*tau)
        wrench = -ca.vertcat(*force[1])
        mass, com = self._mass_properties(model, frames, tool, pi)
        self.nq = n
        self.torques = ca.Function(
            TORQUES_NAME,
            [q, v, a, base, pi],
            [tau, wrench],
            ["q", "v", "a", "base", "pi"],
            ["tau", "wrench"],
        )
        self.regressor = ca.Function(
            REGRESSOR_NAME,
            [q, v, a, base],
            [ca.jacobian(tau, pi), ca.jacobian(wrench, pi)],
            ["q", "v", "a", "base"],
            ["Y", "Y_mount"],
        )
        self.mass_properties = ca.Function(
            MASS_PROPERTIES_NAME, [q, pi], [mass, com], ["q", "pi"], ["mass", "com"]
        )

    @staticmethod
    def _mass_properties(model, frames, tool, pi):
        """Mass [kg] and centre of mass [m, mount frame] of the moving links
        (bodies 2 onwards: the mount's own body loads no joint) and payload."""
        rot, pos = {1: ca.SX.eye(3)}, {1: ca.SX.zeros(3)}
        mass, first = pi[0], ca.SX.zeros(3)
        for i in range(2, model.njoints):
            r, p = frames[i]
            parent = model.parents[i]
            rot[i] = rot[parent] @ r
            pos[i] = pos[parent] + rot[parent] @ p
            body = model.inertias[i]
            mass = mass + body.mass
            first = first + body.mass * (pos[i] + rot[i] @ ca.SX(body.lever))
        j = tool.parentJoint
        t_rot = rot[j] @ ca.SX(tool.placement.rotation)
        t_pos = pos[j] + rot[j] @ ca.SX(tool.placement.translation)
        first = first + pi[0] * t_pos + t_rot @ pi[1:4]
        return mass, first / mass

    def _args(self, q, v, a, base):
        zero = np.zeros(self.nq)
        base = BaseMotion.hover() if base is None else base
        return (
            q,
            zero if v is None else v,
            zero if a is None else a,
            base.as_vector(),
        )

    def joint_torques(self, q, v=None, a=None, base=None, payload=None) -> np.ndarray:
        """As :meth:`ArmModel.joint_torques`, evaluated through CasADi."""
        pi = np.zeros(10) if payload is None else Payload.dynamic_parameters(payload)
        tau, _ = self.torques(*self._args(q, v, a, base), pi)
        return np.asarray(tau).ravel()

    def payload_regressor(self, q, v=None, a=None, base=None) -> np.ndarray:
        """As :meth:`ArmModel.payload_regressor`, evaluated through CasADi."""
        y, _ = self.regressor(*self._args(q, v, a, base))
        return np.asarray(y)

    def generate_c(self, directory: str | Path, name: str = "skyscale_twin") -> Path:
        """Write both functions as one C file (plus header); return the C path.

        The functions follow CasADi's C API (``skyscale_torques``,
        ``skyscale_regressor``, with ``*_work`` for the work-array sizes).
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": True})
        gen.add(self.torques)
        gen.add(self.regressor)
        gen.generate(str(directory) + "/")
        return directory / f"{name}.c"

"""An independent numpy twin of the UAV FMU's C model (``model_uav.c``).

The same closed loop (rigid body, "+" or "×" mixer with thrust limits and
motor lag, cascaded position and attitude controller), written again from
the model's definition in ``cosim.fmu.uav_fmu`` rather than from the C: the
mixer and the inertia are solved with ``numpy.linalg.solve`` instead of the
C's closed forms, the attitude error comes from the rotation matrix
``Rᵀ·R_d`` instead of a quaternion product, and the mount point's motion is
taken in the world frame instead of the body frame. Integration is the
same: RK4 with ceil(h/substep) equal substeps, inputs held over a step, the
quaternion renormalised and the integral clipped after each substep.

Frames as in the model: world z up, body at the centre of mass, mount =
body translated by ``mount_position``; quaternions (x, y, z, w), body →
world. Inputs are finite here (the C's NaN handling is tested on its own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.fmu.uav_fmu import GRAVITY, UavParameters

G = GRAVITY
#: The C model's smallest lift, as a fraction of the weight it carries.
MIN_LIFT_FRACTION = 0.1


@dataclass(frozen=True)
class UavInputs:
    """The FMU's inputs, held over a step.

    Attributes:
        wrench: The arm's force [N] then torque about the mount [N·m] on
            the UAV, mount frame, shape (6,).
        payload_mass: Fed-forward mass at the mount [kg].
        payload_com: Its centre of mass, mount frame [m], shape (3,).
        setpoint: Desired mount position, world frame [m], shape (3,).
    """

    wrench: tuple[float, ...] = (0.0,) * 6
    payload_mass: float = 0.0
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    setpoint: tuple[float, float, float] = (0.0, 0.0, 1.0)


def _rotation(q: np.ndarray) -> np.ndarray:
    """Body → world rotation of a unit quaternion (x, y, z, w)."""
    u, w = q[:3], q[3]
    skew = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return (w * w - u @ u) * np.eye(3) + 2 * np.outer(u, u) + 2 * w * skew


def _yaw(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class UavReference:
    """The UAV model stepped in numpy; outputs as the FMU names them.

    Args:
        params: The model's parameters.
    """

    def __init__(self, params: UavParameters) -> None:
        self.p = params
        self.inertia = np.array(params.inertia_matrix())  # [kg·m²]
        self.mount = np.array(params.mount_position)  # body frame [m]
        arm = params.arm_length  # [m]
        if params.x_configuration:
            c = arm / math.sqrt(2)
            rotors = [(c, c), (-c, c), (-c, -c), (c, -c)]
        else:
            rotors = [(arm, 0.0), (0.0, arm), (-arm, 0.0), (0.0, -arm)]
        spin = np.array([1.0, -1.0, 1.0, -1.0])  # reaction torque along +z
        x, y = np.array(rotors).T
        # (collective, torque x, y, z) = allocation @ rotor thrusts
        self.allocation = np.vstack(
            [np.ones(4), y, -x, params.torque_thrust_ratio * spin]
        )
        self.gain_p = np.array([params.kp_xy, params.kp_xy, params.kp_z])
        self.gain_v = np.array([params.kv_xy, params.kv_xy, params.kv_z])
        self.gain_i = np.array([params.ki_xy, params.ki_xy, params.ki_z])
        self.gain_a = np.array([params.ka_roll_pitch] * 2 + [params.ka_yaw])
        self.gain_r = np.array([params.kr_roll_pitch] * 2 + [params.kr_yaw])
        yaw = _yaw(params.initial_yaw)
        self.heading = yaw[:, 0]
        self.mount_level = yaw @ self.mount
        self.x = np.zeros(23)
        self.saturated = False

    # state layout: p 0:3, v 3:6, q 6:10, w 10:13, z 13:16, wf 16:19, T 19:23

    def _closed_loop(self, x: np.ndarray, u: UavInputs) -> tuple[np.ndarray, dict]:
        p = self.p
        pos, vel, q = x[0:3], x[3:6], x[6:10]
        w, z, wf, thrust_state = x[10:13], x[13:16], x[16:19], x[19:23]
        rot = _rotation(q / np.linalg.norm(q))
        m_payload = max(u.payload_mass, 0.0)
        dx = np.zeros_like(x)

        v_des = self.gain_p * (np.asarray(u.setpoint) - self.mount_level - pos)
        horizontal = math.hypot(v_des[0], v_des[1])
        if horizontal > p.speed_max_xy:
            v_des[:2] *= p.speed_max_xy / horizontal
        v_des[2] = min(max(v_des[2], -p.speed_max_z), p.speed_max_z)
        e_v = v_des - vel
        dz = self.gain_i * e_v
        held = ((z >= p.integral_limit) & (dz > 0)) | (
            (z <= -p.integral_limit) & (dz < 0)
        )
        dx[13:16] = np.where(held, 0.0, dz)
        lift_mass = p.mass + m_payload
        force = lift_mass * (self.gain_v * e_v + z + np.array([0, 0, G]))
        force[2] = max(force[2], MIN_LIFT_FRACTION * lift_mass * G)
        side = math.hypot(force[0], force[1])
        side_max = force[2] * math.tan(p.max_tilt)
        if side > side_max:
            force[:2] *= side_max / side

        b3 = force / np.linalg.norm(force)
        b2 = np.cross(b3, self.heading)
        b2 /= np.linalg.norm(b2)
        rot_des = np.column_stack([np.cross(b2, b3), b2, b3])
        collective = max(0.0, force @ rot[:, 2])
        err = rot.T @ rot_des
        err_w = 0.5 * math.sqrt(1 + np.trace(err))
        err_vec = np.array(
            [err[2, 1] - err[1, 2], err[0, 2] - err[2, 0], err[1, 0] - err[0, 1]]
        ) / (4 * err_w)
        w_des = 2 * self.gain_a * err_vec
        dwf = (w - wf) / p.rate_filter_time
        dx[16:19] = dwf
        alpha = self.gain_r * (w_des - w) - p.kd_rate * dwf
        gyro = np.cross(w, self.inertia @ w)
        weight = rot.T @ np.array([0.0, 0.0, -m_payload * G])
        payload_moment = np.cross(self.mount + np.asarray(u.payload_com), weight)
        torque = self.inertia @ alpha + gyro - payload_moment
        command = np.linalg.solve(self.allocation, np.r_[collective, torque])
        saturated = bool(np.any((command < 0) | (command > p.thrust_max)))
        command = np.clip(command, 0.0, p.thrust_max)
        if p.motor_time_constant > 0:
            thrust = thrust_state.copy()
            dx[19:23] = (command - thrust) / p.motor_time_constant
        else:
            thrust = command

        f_arm, t_arm = np.asarray(u.wrench[:3]), np.asarray(u.wrench[3:])
        acc = rot @ (f_arm + np.array([0, 0, thrust.sum()])) / p.mass
        acc[2] -= G
        rotor_torque = self.allocation[1:] @ thrust
        net = rotor_torque + t_arm + np.cross(self.mount, f_arm) - gyro
        dw = np.linalg.solve(self.inertia, net)
        wx, wy, wz = w
        omega = 0.5 * np.array(
            [
                [0, wz, -wy, wx],
                [-wz, 0, wx, wy],
                [wy, -wx, 0, wz],
                [-wx, -wy, -wz, 0],
            ]
        )
        dx[0:3] = vel
        dx[3:6] = acc
        dx[6:10] = omega @ q
        dx[10:13] = dw
        info = {
            "command": command,
            "thrust": thrust,
            "acc": acc,
            "domega": dw,
            "saturated": saturated,
        }
        return dx, info

    def _outputs(self, info: dict) -> dict[str, np.ndarray | float]:
        x = self.x
        rot = _rotation(x[6:10])
        w_world = rot @ x[10:13]
        dw_world = rot @ info["domega"]
        r = rot @ self.mount  # world [m]
        return {
            "position": x[0:3] + r,
            "velocity": x[3:6] + np.cross(w_world, r),
            "quat": x[6:10].copy(),
            "omega": x[10:13].copy(),
            "acc": info["acc"]
            + np.cross(dw_world, r)
            + np.cross(w_world, np.cross(w_world, r)),
            "domega": info["domega"].copy(),
            "thrust": info["thrust"].copy(),
            "saturated": float(self.saturated),
        }

    def init(self, u: UavInputs) -> dict[str, np.ndarray | float]:
        """Start level at the initial position and yaw, rotors trimmed."""
        p = self.p
        self.x = np.zeros(23)
        self.x[0:3] = np.array(p.initial_position) - self.mount_level
        self.x[6:10] = [0, 0, math.sin(p.initial_yaw / 2), math.cos(p.initial_yaw / 2)]
        _, info = self._closed_loop(self.x, u)
        self.x[19:23] = info["command"]
        _, info = self._closed_loop(self.x, u)
        self.saturated = info["saturated"]
        return self._outputs(info)

    def step(self, h: float, u: UavInputs) -> dict[str, np.ndarray | float]:
        """One communication step of h [s] with the inputs held."""
        p = self.p
        n = max(1, math.ceil(h / p.substep * (1 - 1e-12)))
        dt = h / n
        self.saturated = False
        for _ in range(n if h > 0 else 0):
            x = self.x
            k1, i1 = self._closed_loop(x, u)
            k2, i2 = self._closed_loop(x + dt / 2 * k1, u)
            k3, i3 = self._closed_loop(x + dt / 2 * k2, u)
            k4, i4 = self._closed_loop(x + dt * k3, u)
            self.saturated |= any(i["saturated"] for i in (i1, i2, i3, i4))
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x[6:10] /= np.linalg.norm(x[6:10])
            x[13:16] = np.clip(x[13:16], -p.integral_limit, p.integral_limit)
            self.x = x
        _, info = self._closed_loop(self.x, u)
        self.saturated |= info["saturated"]
        if p.motor_time_constant == 0:
            self.x[19:23] = info["thrust"]
        return self._outputs(info)

"""The paper's static equations (3)–(6), written out for the planar arm.

Independent of Pinocchio: masses, centres of mass and lengths are read from
the URDF with yourdfpy, and the lever arms are plain trigonometry. Angles
follow the URDF: zero straight down, positive towards the mount's +x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import yourdfpy

from dynamics import GRAVITY


def _horizontal(point, angle) -> float:
    """Mount-frame x of ``point`` given in a frame turned by ``angle`` about −y."""
    return point[0] * np.cos(angle) - point[2] * np.sin(angle)


@dataclass(frozen=True)
class PlanarArm:
    """The paper's arm as point masses: link masses, CoMs and lengths."""

    m1: float
    c1: np.ndarray  # link-1 centre of mass, link-1 frame [m]
    m2: float
    c2: np.ndarray  # link-2 centre of mass, link-2 frame [m]
    l1: float
    l2: float

    @classmethod
    def from_urdf(cls, path) -> PlanarArm:
        urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False)
        links = urdf.link_map
        joints = urdf.joint_map
        return cls(
            m1=links["link1"].inertial.mass,
            c1=links["link1"].inertial.origin[:3, 3],
            m2=links["link2"].inertial.mass,
            c2=links["link2"].inertial.origin[:3, 3],
            l1=-joints["joint2"].origin[2, 3],
            l2=-joints["gripper_joint"].origin[2, 3],
        )

    def levers(self, alpha, beta, payload_com=(0.0, 0.0, 0.0)):
        """Horizontal positions [m] of arm1's CoG, joint 2, arm2's CoG, payload."""
        x_j2 = self.l1 * np.sin(alpha)
        x_c1 = _horizontal(self.c1, alpha)
        x_c2 = x_j2 + _horizontal(self.c2, alpha + beta)
        tool = np.asarray(payload_com, dtype=float) + [0.0, 0.0, -self.l2]
        x_p = x_j2 + _horizontal(tool, alpha + beta)
        return x_c1, x_j2, x_c2, x_p

    def torques(self, alpha, beta, mass=0.0, payload_com=(0.0, 0.0, 0.0)):
        """Equations (3) and (4): T_motor1, T_motor2 [N·m] (torque = lever × force)."""
        x_c1, x_j2, x_c2, x_p = self.levers(alpha, beta, payload_com)
        f_arm1, f_arm2, f_pay = self.m1 * GRAVITY, self.m2 * GRAVITY, mass * GRAVITY
        t1 = f_pay * x_p + f_arm1 * x_c1 + f_arm2 * x_c2
        t2 = f_pay * (x_p - x_j2) + f_arm2 * (x_c2 - x_j2)
        return np.array([t1, t2])

    def payload_force(self, alpha, beta, torques):
        """Equations (5) and (6): F_payload from joint 1 and from joint 2 [N]."""
        x_c1, x_j2, x_c2, x_p = self.levers(alpha, beta)
        f_arm1, f_arm2 = self.m1 * GRAVITY, self.m2 * GRAVITY
        from_1 = (torques[0] - f_arm1 * x_c1 - f_arm2 * x_c2) / x_p
        from_2 = (torques[1] - f_arm2 * (x_c2 - x_j2)) / (x_p - x_j2)
        return from_1, from_2

    def payload_mass_and_offset(self, alpha, beta, torques):
        """Section III-C, arm weights removed: F = (T1 − T2)/L1, L_payload = T2/F − L2.

        Returns mass [kg] and L_payload [m] (along the link, beyond the gripper).
        """
        arm = self.torques(alpha, beta)
        t1, t2 = np.asarray(torques) - arm
        force = (t1 - t2) / (self.l1 * np.sin(alpha))
        lever = t2 / (force * np.sin(alpha + beta))
        return force / GRAVITY, lever - self.l2

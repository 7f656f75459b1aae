"""Drake as an independent reference for the arm's inverse dynamics.

Drake parses the *original* URDF (not skyscale's re-rooted copy), floats its
root body, and is given the base motion at the mount through the rigid
transform between root and mount, computed here on its own.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    BodyIndex,
    MultibodyForces,
    RotationalInertia,
    SpatialInertia,
)

from dynamics import BaseMotion, Payload


class DrakeArm:
    """A Drake plant of a URDF with a floating root and an optional payload."""

    def __init__(
        self, urdf_text: str, mount: str, tool: str, joints, payload: Payload | None
    ):
        plant = MultibodyPlant(time_step=0.0)
        (instance,) = Parser(plant).AddModelsFromString(urdf_text, "urdf")
        self.tool = plant.GetBodyByName(tool)
        if payload is not None and payload.mass > 0:
            inertia = SpatialInertia.MakeFromCentralInertia(
                payload.mass, payload.com, _rotational(payload.inertia)
            )
            body = plant.AddRigidBody("skyscale_payload", instance, inertia)
            plant.WeldFrames(self.tool.body_frame(), body.body_frame())
        plant.Finalize()
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.mount = plant.GetBodyByName(mount)
        (root,) = [plant.get_body(b) for b in plant.GetFloatingBaseBodies()]
        self.root = root
        # the UAV side (root and all welded to it) is not the arm's: massless,
        # the floating joint's force is then exactly what the arm needs
        for body in plant.GetBodiesWeldedTo(self.root):
            body.SetSpatialInertiaInBodyFrame(self.context, SpatialInertia.Zero())
        self.joints = [plant.GetJointByName(name) for name in joints]
        self.X_MB = plant.CalcRelativeTransform(
            self.context, self.mount.body_frame(), self.root.body_frame()
        )

    def inverse_dynamics(self, q, v, a, base: BaseMotion):
        """(joint torques, wrench on the UAV at the mount in the mount frame)."""
        plant, ctx = self.plant, self.context
        R_WM = base.rotation
        X_WM = RigidTransform(RotationMatrix(R_WM), np.zeros(3))
        X_WB = X_WM @ self.X_MB
        plant.SetFreeBodyPose(ctx, self.root, X_WB)
        r = X_WB.translation()  # mount origin → root origin, world [m]
        w = R_WM @ base.angular_velocity
        alpha = R_WM @ base.angular_acceleration
        plant.SetFreeBodySpatialVelocity(
            ctx, self.root, SpatialVelocity(w, np.cross(w, r))
        )
        a_root = (
            base.linear_acceleration + np.cross(alpha, r) + np.cross(w, np.cross(w, r))
        )
        vdot = np.zeros(plant.num_velocities())
        for joint, qi, vi, ai in zip(self.joints, q, v, a, strict=True):
            plant.SetPositions(
                ctx, _set(plant.GetPositions(ctx), joint.position_start(), qi)
            )
            plant.SetVelocities(
                ctx, _set(plant.GetVelocities(ctx), joint.velocity_start(), vi)
            )
            vdot[joint.velocity_start()] = ai
        start = self.root.floating_velocities_start_in_v()
        vdot[start : start + 3] = alpha
        vdot[start + 3 : start + 6] = a_root
        forces = MultibodyForces(plant)
        tau = plant.CalcInverseDynamics(ctx, vdot, forces)
        tau = tau - plant.CalcGravityGeneralizedForces(ctx)
        torque_B, force = tau[start : start + 3], tau[start + 3 : start + 6]
        torque_M = torque_B + np.cross(r, force)  # about the mount origin
        wrench_world = -np.concatenate([force, torque_M])
        wrench_mount = np.concatenate(
            [R_WM.T @ wrench_world[:3], R_WM.T @ wrench_world[3:]]
        )
        joint_tau = np.array([tau[j.velocity_start()] for j in self.joints])
        return joint_tau, wrench_mount


def _set(vec, index, value):
    vec = vec.copy()
    vec[index] = value
    return vec


def _rotational(inertia):
    return RotationalInertia(
        inertia[0, 0],
        inertia[1, 1],
        inertia[2, 2],
        inertia[0, 1],
        inertia[0, 2],
        inertia[1, 2],
    )


def drake_composite(drake: DrakeArm, q, whole_vehicle: bool = False):
    """Mass, CoM and central inertia of the arm (+payload) in the mount frame.

    With ``whole_vehicle`` the bodies welded to the root (UAV side) count too,
    with the masses of the URDF.
    """
    plant = drake.plant
    ctx = plant.CreateDefaultContext() if whole_vehicle else drake.context
    plant.SetFreeBodyPose(ctx, drake.root, drake.X_MB)  # mount frame = world
    for joint, qi in zip(drake.joints, q, strict=True):
        plant.SetPositions(
            ctx, _set(plant.GetPositions(ctx), joint.position_start(), qi)
        )
    welded = (
        set()
        if whole_vehicle
        else {b.index() for b in plant.GetBodiesWeldedTo(drake.root)}
    )
    welded.add(plant.world_body().index())
    everything = [
        plant.get_body(BodyIndex(i)).index() for i in range(plant.num_bodies())
    ]
    bodies = [index for index in everything if index not in welded]
    spatial = plant.CalcSpatialInertia(ctx, plant.world_frame(), bodies)
    mass = spatial.get_mass()
    com = spatial.get_com()
    central = spatial.Shift(com).CalcRotationalInertia().CopyToFullMatrix3()
    return mass, com, central

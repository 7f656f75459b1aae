"""The Drake plant of the simulator (cosim.plant) against the Pinocchio model.

Two independent implementations of the same rigid-body dynamics: the
plant's joint equations and the wrench it hands the UAV must equal
ArmModel.joint_torques and ArmModel.mount_wrench to rounding, on a
rotating, accelerating, tilted mount with a payload off the tool origin
(a point mass there has inertia about the origin, m(|c|² I − c cᵀ): the
plant once left it out).
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.fmu.master import MovingBaseState
from cosim.fmu.uav_coupling import MountSample
from cosim.plant import ArmPlant
from dynamics import ArmModel, BaseMotion, Payload

# rounding of sums of a few terms of order 1 N·m
TOL = 1e-12


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        quat = rng.normal(size=4)
        motion = BaseMotion(
            quat / np.linalg.norm(quat),
            rng.normal(size=3),
            rng.normal(size=3),
            rng.normal(size=3),
        )
        sample = MountSample(rng.normal(size=3), rng.normal(size=3), motion.as_vector())
        q = rng.uniform(-1.0, 1.0, 2)
        yield motion, MovingBaseState(sample), q, rng.normal(size=2), rng.normal(size=2)


@pytest.fixture(scope="module")
def models():
    arm = ArmModel.from_urdf()
    return arm, ArmPlant(arm)


@pytest.mark.parametrize("com", [(0.0, 0.0, 0.0), (0.03, -0.02, 0.05)])
def test_the_plant_moves_the_joints_as_pinocchio_does(models, com):
    arm, plant = models
    payload = Payload(0.3, com)
    plant.set_payload(payload.mass, payload.com)
    for motion, state, q, v, a in _states(5):
        mass, rhs = plant.dynamics(q, v, state)
        expected = arm.joint_torques(q, v, a, motion, payload)
        np.testing.assert_allclose(mass @ a - rhs, expected, rtol=0, atol=TOL)


@pytest.mark.parametrize("com", [(0.0, 0.0, 0.0), (0.03, -0.02, 0.05)])
def test_the_plant_hands_the_uav_pinocchios_mount_wrench(models, com):
    arm, plant = models
    payload = Payload(0.3, com)
    plant.set_payload(payload.mass, payload.com)
    for motion, state, q, v, a in _states(5, seed=1):
        plant.dynamics(q, v, state)
        world = np.concatenate([state.angular_acceleration, state.acceleration])
        wrench = plant.mount_wrench(a, world)
        expected = arm.mount_wrench(q, v, a, motion, payload)
        np.testing.assert_allclose(wrench, expected, rtol=0, atol=TOL)
    # and the mount's own link is the UAV's: hover, at rest, the weight alone
    plant.dynamics(
        q,
        np.zeros(2),
        MovingBaseState(
            MountSample(np.zeros(3), np.zeros(3), BaseMotion.hover().as_vector())
        ),
    )
    weight = arm.composite_inertia(q, payload).mass * 9.81
    assert plant.mount_wrench(np.zeros(2), np.zeros(6))[2] == pytest.approx(-weight)

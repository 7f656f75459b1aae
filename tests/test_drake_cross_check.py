"""Pinocchio's dynamics (``ArmModel``) against Drake's, on every URDF."""

from __future__ import annotations

import numpy as np
import pytest
from drake_reference import DrakeArm, drake_composite
from model_cases import random_payload, random_state, stripped_urdf

# Both are exact recursive algorithms in float64: they agree to round-off,
# which for torques of order 1–10 N·m is far below 1e-9.
TOL = 1e-9


@pytest.fixture
def drake_setup(case):
    """make(seed, with_payload) → (rng, arm, payload, Drake's plant of it).

    The seeded generator has drawn the payload already (if any); the tests
    draw their states from it next.
    """

    def make(seed: int, with_payload: bool = True):
        rng = np.random.default_rng(seed)
        arm = case.arm()
        payload = random_payload(rng) if with_payload else None
        drake = DrakeArm(
            stripped_urdf(case.path), case.mount, case.tool, arm.joint_names, payload
        )
        return rng, arm, payload, drake

    return make


@pytest.mark.parametrize("with_payload", [False, True], ids=["empty", "payload"])
def test_inverse_dynamics_and_mount_wrench_equal_drake(drake_setup, with_payload):
    rng, arm, payload, drake = drake_setup(7, with_payload)
    for _ in range(20):
        q, v, a, base = random_state(rng, arm)
        tau_ref, wrench_ref = drake.inverse_dynamics(q, v, a, base)
        tau = arm.joint_torques(q, v, a, base, payload)
        wrench = arm.mount_wrench(q, v, a, base, payload)
        np.testing.assert_allclose(tau, tau_ref, rtol=0, atol=TOL)
        np.testing.assert_allclose(wrench, wrench_ref, rtol=0, atol=TOL)


@pytest.mark.parametrize("whole_vehicle", [False, True], ids=["arm", "vehicle"])
def test_composite_inertia_equals_drake(drake_setup, whole_vehicle):
    rng, arm, payload, drake = drake_setup(8)
    vehicle = arm.mount_inertia if whole_vehicle else None
    for _ in range(5):
        q = rng.normal(size=arm.nq)
        mass, com, inertia = drake_composite(drake, q, whole_vehicle)
        ours = arm.composite_inertia(q, payload, vehicle=vehicle)
        # sums and products of O(1) masses and O(0.1 m) positions: round-off
        assert ours.mass == pytest.approx(mass, rel=1e-12)
        np.testing.assert_allclose(ours.com, com, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.inertia, inertia, rtol=0, atol=1e-12)


def test_mount_wrench_in_hover_is_the_weight(case):
    # independent of Drake: at rest, the arm pulls on the mount with its weight
    # acting at its centre of mass
    rng = np.random.default_rng(10)
    arm = case.arm()
    payload = random_payload(rng)
    q = rng.normal(size=arm.nq)
    body = arm.composite_inertia(q, payload)
    weight = np.array([0.0, 0.0, -9.81 * body.mass])
    wrench = arm.mount_wrench(q, payload=payload)
    np.testing.assert_allclose(wrench[:3], weight, rtol=0, atol=TOL)
    np.testing.assert_allclose(wrench[3:], np.cross(body.com, weight), rtol=0, atol=TOL)

"""The paper's static equations (3)–(6) fall out of the general model exactly."""

from __future__ import annotations

import numpy as np
import pytest
from paper_closed_form import PlanarArm

from dynamics import GRAVITY, Payload, urdf_path

PAPER_POSES = [(0, 90), (45, 45), (90, 0)]
PAPER_MASSES = [0.0, 0.138, 0.273, 0.360]
REL = 1e-12  # float64 round-off over a handful of products


@pytest.fixture(scope="module")
def planar() -> PlanarArm:
    return PlanarArm.from_urdf(urdf_path("paper_arm.urdf"))


def _close(actual, expected):
    scale = max(np.abs(expected).max(), 1e-3)
    np.testing.assert_allclose(actual, expected, rtol=0, atol=REL * scale)


@pytest.mark.parametrize("pose", PAPER_POSES)
@pytest.mark.parametrize("mass", PAPER_MASSES)
def test_paper_poses_match_equations_3_and_4(paper_arm, planar, pose, mass):
    alpha, beta = np.radians(pose)
    tau = paper_arm.joint_torques([alpha, beta], payload=Payload(mass))
    _close(tau, planar.torques(alpha, beta, mass))


def test_random_poses_and_payloads_match_equations_3_and_4(paper_arm, planar):
    rng = np.random.default_rng(1)
    for _ in range(100):
        alpha = rng.uniform(paper_arm.lower_limits[0], paper_arm.upper_limits[0])
        beta = rng.uniform(paper_arm.lower_limits[1], paper_arm.upper_limits[1])
        mass = rng.uniform(0.0, 0.45)
        com = rng.uniform(-0.05, 0.05, size=3)
        tau = paper_arm.joint_torques([alpha, beta], payload=Payload(mass, com))
        _close(tau, planar.torques(alpha, beta, mass, com))


def test_straight_down_loads_no_joint(paper_arm):
    # the paper's POS(0, 0): no torque at all, whatever the payload
    tau = paper_arm.joint_torques([0.0, 0.0], payload=Payload(0.36))
    np.testing.assert_allclose(tau, 0.0, atol=1e-15)


@pytest.mark.parametrize("pose", [*PAPER_POSES, (30, 20), (-60, 100)])
@pytest.mark.parametrize("mass", [0.0363, 0.138, 0.273, 0.360])
def test_equations_5_and_6_recover_the_mass(paper_arm, planar, pose, mass):
    # every pose here has sin(α + β) ≠ 0: the payload has a lever about joint 2
    alpha, beta = np.radians(pose)
    tau = paper_arm.joint_torques([alpha, beta], payload=Payload(mass))
    from_1, from_2 = planar.payload_force(alpha, beta, tau)
    assert from_1 / GRAVITY == pytest.approx(mass, rel=1e-10)
    assert from_2 / GRAVITY == pytest.approx(mass, rel=1e-10)


@pytest.mark.parametrize("pose", [(45, 45), (30, 20), (-60, 100), (80, -30)])
@pytest.mark.parametrize("offset", [0.0, 0.02, -0.015])
def test_centre_of_gravity_formula_recovers_l_payload(paper_arm, planar, pose, offset):
    alpha, beta = np.radians(pose)
    # the object's CoG further out along link 2, L_payload beyond the gripper
    payload = Payload(0.273, (0.0, 0.0, -offset))
    tau = paper_arm.joint_torques([alpha, beta], payload=payload)
    mass, l_payload = planar.payload_mass_and_offset(alpha, beta, tau)
    assert mass == pytest.approx(0.273, rel=1e-10)
    assert l_payload == pytest.approx(offset, abs=1e-12)

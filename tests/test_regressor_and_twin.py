"""The payload regressor, and the CasADi twin against Pinocchio (Python and C)."""

from __future__ import annotations

import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest
from model_cases import CASES, random_payload, random_state

from dynamics import ArmModel, BaseMotion, Payload

TOL = 1e-10  # exact algorithms in float64: round-off only


def test_payload_torque_is_regressor_times_parameters(case):
    rng = np.random.default_rng(11)
    arm = case.arm()
    for _ in range(20):
        q, v, a, base = random_state(rng, arm)
        payload = random_payload(rng)
        pi = payload.dynamic_parameters()
        diff = arm.joint_torques(q, v, a, base, payload) - arm.joint_torques(
            q, v, a, base
        )
        np.testing.assert_allclose(
            diff, arm.payload_regressor(q, v, a, base) @ pi, rtol=0, atol=TOL
        )
        wdiff = arm.mount_wrench(q, v, a, base, payload) - arm.mount_wrench(
            q, v, a, base
        )
        np.testing.assert_allclose(
            wdiff, arm.mount_wrench_regressor(q, v, a, base) @ pi, rtol=0, atol=TOL
        )


def test_torques_and_regressor_in_one_pass_are_the_two_calls(case):
    # the same RNEA pass: equal to the last bit
    rng = np.random.default_rng(12)
    arm = case.arm()
    for _ in range(10):
        q, v, a, base = random_state(rng, arm)
        tau, regressor = arm.torques_and_regressor(q, v, a, base)
        np.testing.assert_array_equal(tau, arm.joint_torques(q, v, a, base))
        np.testing.assert_array_equal(regressor, arm.payload_regressor(q, v, a, base))


def test_regressor_shape_and_static_mass_column(case):
    arm = case.arm()
    q = np.full(arm.nq, 0.3)
    y = arm.payload_regressor(q)
    assert y.shape == (arm.nq, 10)
    # in hover at rest a point mass m at the tool origin loads the joints by
    # m·(column 0): the same as a Payload(m) there
    np.testing.assert_allclose(
        y[:, 0] * 0.2,
        arm.joint_torques(q, payload=Payload(0.2)) - arm.joint_torques(q),
        rtol=0,
        atol=TOL,
    )


def test_casadi_twin_equals_pinocchio(case):
    rng = np.random.default_rng(12)
    arm = case.arm()
    twin = arm.casadi_twin()
    for _ in range(20):
        q, v, a, base = random_state(rng, arm)
        payload = random_payload(rng)
        tau, wrench = twin.torques(
            q, v, a, base.as_vector(), payload.dynamic_parameters()
        )
        np.testing.assert_allclose(
            np.asarray(tau).ravel(),
            arm.joint_torques(q, v, a, base, payload),
            rtol=0,
            atol=TOL,
        )
        np.testing.assert_allclose(
            np.asarray(wrench).ravel(),
            arm.mount_wrench(q, v, a, base, payload),
            rtol=0,
            atol=TOL,
        )
        y, y_mount = twin.regressor(q, v, a, base.as_vector())
        np.testing.assert_allclose(
            np.asarray(y), arm.payload_regressor(q, v, a, base), rtol=0, atol=TOL
        )
        np.testing.assert_allclose(
            np.asarray(y_mount),
            arm.mount_wrench_regressor(q, v, a, base),
            rtol=0,
            atol=TOL,
        )


def test_twin_convenience_methods_default_to_hover(paper_arm):
    twin = paper_arm.casadi_twin()
    q = np.radians([45, 45])
    np.testing.assert_allclose(
        twin.joint_torques(q, payload=Payload(0.273)),
        paper_arm.joint_torques(q, payload=Payload(0.273)),
        atol=TOL,
    )
    np.testing.assert_allclose(
        twin.payload_regressor(q), paper_arm.payload_regressor(q), atol=TOL
    )


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("case_id", ["paper_arm", "hextilt_flying_arm_5"])
def test_generated_c_compiles_and_matches(tmp_path, case_id):
    case = next(c for c in CASES if c.id == case_id)
    arm = case.arm()
    source = arm.casadi_twin().generate_c(tmp_path)
    library = tmp_path / "libskyscale_twin.so"
    subprocess.run(
        [
            "gcc",
            "-O2",
            "-fPIC",
            "-shared",
            "-Wall",
            "-Werror",
            str(source),
            "-o",
            str(library),
            "-lm",
        ],
        check=True,
    )
    torques = ca.external("skyscale_torques", str(library))
    regressor = ca.external("skyscale_regressor", str(library))
    rng = np.random.default_rng(13)
    for _ in range(10):
        q, v, a, base = random_state(rng, arm)
        payload = random_payload(rng)
        tau, wrench = torques(q, v, a, base.as_vector(), payload.dynamic_parameters())
        np.testing.assert_allclose(
            np.asarray(tau).ravel(), arm.joint_torques(q, v, a, base, payload), atol=TOL
        )
        np.testing.assert_allclose(
            np.asarray(wrench).ravel(),
            arm.mount_wrench(q, v, a, base, payload),
            atol=TOL,
        )
        y, _ = regressor(q, v, a, base.as_vector())
        np.testing.assert_allclose(
            np.asarray(y), arm.payload_regressor(q, v, a, base), atol=TOL
        )


def test_twin_normalises_its_quaternion(paper_arm):
    twin = paper_arm.casadi_twin()
    base = BaseMotion.tilted(0.2, -0.1)
    q = np.radians([30, 40])
    scaled = base.as_vector()
    scaled[:4] *= 3.0
    tau, _ = twin.torques(q, np.zeros(2), np.zeros(2), scaled, np.zeros(10))
    np.testing.assert_allclose(
        np.asarray(tau).ravel(), paper_arm.joint_torques(q, base=base), atol=TOL
    )


def test_armature_adds_rotor_torque_and_the_twin_follows(paper_arm):
    rotor = np.array([0.0037, 0.0032])  # [kg·m²], N² J of the paper's servos
    plain, geared = paper_arm, ArmModel.from_urdf(armature=rotor)
    rng = np.random.default_rng(14)
    q, v, a, base = random_state(rng, plain)
    np.testing.assert_allclose(
        geared.joint_torques(q, v, a, base) - plain.joint_torques(q, v, a, base),
        rotor * a,
        rtol=0,
        atol=TOL,
    )
    twin = geared.casadi_twin()
    np.testing.assert_allclose(
        twin.joint_torques(q, v, a, base), geared.joint_torques(q, v, a, base), atol=TOL
    )
    with pytest.raises(ValueError, match="armature"):
        ArmModel.from_urdf(armature=[-1.0, 0.0])

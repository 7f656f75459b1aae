"""BaseMotion: constructors, IMU mapping, and the physics of a moving base."""

from __future__ import annotations

import numpy as np
import pytest

from dynamics import GRAVITY, BaseMotion, InvalidInput, Payload


def test_hover_is_identity_and_at_rest():
    base = BaseMotion.hover()
    np.testing.assert_array_equal(base.rotation, np.eye(3))
    np.testing.assert_array_equal(base.gravity_in_mount, [0, 0, -GRAVITY])
    assert BaseMotion.from_vector(base.as_vector()) == base


def test_tilted_rotation_is_pitch_after_roll():
    roll, pitch = 0.3, -0.2
    rx = np.array(
        [[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]]
    )
    ry = np.array(
        [
            [np.cos(pitch), 0, np.sin(pitch)],
            [0, 1, 0],
            [-np.sin(pitch), 0, np.cos(pitch)],
        ]
    )
    np.testing.assert_allclose(
        BaseMotion.tilted(roll, pitch).rotation, ry @ rx, atol=1e-15
    )


@pytest.mark.parametrize("pitch_deg", [-20, 10, 35])
def test_pitching_the_mount_is_turning_joint_1(paper_arm, pitch_deg):
    # the axes are the mount's −y: pitching the UAV by θ about +y is the arm
    # turned by −θ at joint 1 (the paper's droneAngle, with its sign)
    theta = np.radians(pitch_deg)
    q = np.radians([45, 45])
    payload = Payload(0.273)
    np.testing.assert_allclose(
        paper_arm.joint_torques(q, base=BaseMotion.tilted(0, theta), payload=payload),
        paper_arm.joint_torques(q - [theta, 0], payload=payload),
        atol=1e-14,
    )


@pytest.mark.parametrize("acc", [-3.0, 2.0, 9.0])
def test_vertical_acceleration_scales_static_torques(paper_arm, acc):
    # the paper's weightDynamixel = m (droneVertAcc + g)
    q = np.radians([0, 90])
    base = BaseMotion(linear_acceleration=(0, 0, acc))
    np.testing.assert_allclose(
        paper_arm.joint_torques(q, base=base),
        paper_arm.joint_torques(q) * (GRAVITY + acc) / GRAVITY,
        rtol=1e-12,
    )


def test_imu_at_rest_means_no_acceleration():
    base = BaseMotion.tilted(0.1, 0.2)
    specific_force = -base.gravity_in_mount  # reads +g up, in the mount frame
    imu = BaseMotion.from_imu(base.orientation_xyzw, (0, 0, 0), specific_force)
    np.testing.assert_allclose(imu.linear_acceleration, 0.0, atol=1e-14)
    np.testing.assert_allclose(imu.rotation, base.rotation, atol=1e-15)


def test_imu_off_the_mount_is_corrected_for_rotation():
    rng = np.random.default_rng(3)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    omega, alpha, a_mount = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    r = np.array([0.05, -0.02, 0.1])  # IMU in the mount frame [m]
    truth = BaseMotion(quat, omega, alpha, a_mount)
    rot = truth.rotation
    # rigid-body kinematics of the IMU point, in the world frame
    a_imu = a_mount + rot @ (np.cross(alpha, r) + np.cross(omega, np.cross(omega, r)))
    specific_force = rot.T @ (a_imu - np.array([0, 0, -GRAVITY]))
    imu = BaseMotion.from_imu(quat, omega, specific_force, alpha, imu_position=r)
    np.testing.assert_allclose(imu.linear_acceleration, a_mount, atol=1e-13)


def test_nearly_unit_quaternion_is_normalised():
    base = BaseMotion(orientation_xyzw=(0, 0, 0, 1.0005))
    assert np.linalg.norm(base.orientation_xyzw) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("quat", [(0, 0, 0, 1.1), (0, 0, 0, 0), (1, 1, 1, 1)])
def test_far_from_unit_quaternion_is_an_error(quat):
    with pytest.raises(InvalidInput, match=r"base\.orientation_xyzw") as err:
        BaseMotion(orientation_xyzw=quat)
    assert err.value.argument == "base.orientation_xyzw"


@pytest.mark.parametrize(
    "field", ["angular_velocity", "angular_acceleration", "linear_acceleration"]
)
@pytest.mark.parametrize("value", [(0, 0), (0, np.nan, 0), (np.inf, 0, 0)])
def test_bad_vectors_name_the_field(field, value):
    with pytest.raises(InvalidInput, match=f"base.{field}"):
        BaseMotion(**{field: value})


def test_values_are_read_only():
    base = BaseMotion.tilted(0.1, 0.0)
    with pytest.raises(ValueError):
        base.orientation_xyzw[0] = 1.0


FIELDS = (
    "orientation_xyzw",
    "angular_velocity",
    "angular_acceleration",
    "linear_acceleration",
    "rotation",
    "linear_acceleration_mount",
)


def test_rows_make_the_motions_from_vector_makes_bit_for_bit():
    rng = np.random.default_rng(4)
    quats = rng.normal(size=(200, 4))
    # unit to within the tolerance that is normalised away
    quats *= (1 + rng.uniform(-5e-4, 5e-4, size=(200, 1))) / np.linalg.norm(
        quats, axis=1, keepdims=True
    )
    rows = np.column_stack([quats, rng.normal(size=(200, 9))])
    motions = list(BaseMotion.from_rows(rows))
    assert len(motions) == len(rows)
    for motion, row in zip(motions, rows, strict=True):
        alone = BaseMotion.from_vector(row)
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(motion, name), getattr(alone, name))
            assert not getattr(motion, name).flags.writeable


def test_bad_rows_name_what_is_wrong():
    rows = np.tile(BaseMotion.hover().as_vector(), (5, 1))
    with pytest.raises(InvalidInput, match=r"\(N, 13\)"):
        list(BaseMotion.from_rows(rows[:, :12]))
    nan = rows.copy()
    nan[2, 5] = np.nan
    with pytest.raises(InvalidInput, match="NaN"):
        list(BaseMotion.from_rows(nan))
    scaled = rows.copy()
    scaled[3, :4] *= 1.1
    with pytest.raises(InvalidInput, match=r"base\[3\].*norm 1\.1"):
        list(BaseMotion.from_rows(scaled))

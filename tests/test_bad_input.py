"""Bad input: each gets a clear error naming the offending file, frame or value."""

from __future__ import annotations

import numpy as np
import pytest

from dynamics import (
    ArmModel,
    BaseMotion,
    FrameNotFound,
    InvalidInput,
    NotSerialChain,
    Payload,
    URDFError,
    example_robot_data_urdf,
    urdf_path,
)

BRANCHED = """<robot name="branched">
  <link name="mount"/><link name="a"/><link name="b"/><link name="gripper"/>
  <joint name="to_a" type="revolute"><parent link="mount"/><child link="a"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="to_b" type="revolute"><parent link="mount"/><child link="b"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="to_gripper" type="fixed">
    <parent link="a"/><child link="gripper"/></joint>
</robot>"""


def test_missing_file_names_it(tmp_path):
    with pytest.raises(URDFError, match=r"nowhere\.urdf"):
        ArmModel.from_urdf(tmp_path / "nowhere.urdf")


@pytest.mark.parametrize(
    "text", ["<robot name='x'><link name='a'></robot>", "not xml at all", ""]
)
def test_malformed_urdf_names_the_file(tmp_path, text):
    path = tmp_path / "broken.urdf"
    path.write_text(text)
    with pytest.raises(URDFError) as err:
        ArmModel.from_urdf(path)
    assert err.value.path == str(path)
    assert "broken.urdf" in str(err.value)


def test_joint_to_a_missing_link_is_reported():
    text = BRANCHED.replace('<child link="b"/>', '<child link="c"/>')
    with pytest.raises(URDFError, match="'c'"):
        ArmModel.from_urdf_string(text)


@pytest.mark.parametrize(
    "role,kwargs",
    [("mount", {"mount_frame": "base"}), ("tool", {"tool_frame": "hand"})],
)
def test_missing_frame_names_file_and_frame(role, kwargs):
    with pytest.raises(FrameNotFound) as err:
        ArmModel.from_urdf(urdf_path(), **kwargs)
    assert err.value.role == role
    assert err.value.frame in str(err.value)
    assert "paper_arm.urdf" in str(err.value)
    assert "gripper" in err.value.available


def test_branch_off_the_chain_is_not_serial():
    with pytest.raises(NotSerialChain) as err:
        ArmModel.from_urdf_string(BRANCHED)
    assert err.value.joints == ("to_b",)


def test_a_jaw_joint_below_the_tool_is_held_fixed_and_said():
    # so100's jaw hangs below the wrist's gripper link: what the tool carries,
    # held at its zero position (issue 14: a gripper's joints below the tool
    # do not block the arm's chain), and said by name
    path = example_robot_data_urdf("so_arm_description/urdf/so100.urdf")
    with pytest.warns(UserWarning, match="below the tool frame 'gripper'"):
        arm = ArmModel.from_urdf(path, mount_frame="base", tool_frame="gripper")
    assert "Jaw" not in arm.joint_names and arm.nq == 5


def test_mount_moved_by_a_joint_is_refused():
    with pytest.raises(NotSerialChain, match="joint1"):
        ArmModel.from_urdf(urdf_path(), mount_frame="link1")


def test_tool_above_the_mount_leaves_the_arm_off_the_chain():
    with pytest.raises(NotSerialChain) as err:
        ArmModel.from_urdf(
            urdf_path("paper_arm_on_quadrotor.urdf"), tool_frame="base_link"
        )
    assert err.value.joints == ("joint1", "joint2")


def test_chain_without_movable_joint_is_refused():
    rigid = BRANCHED.replace('type="revolute"', 'type="fixed"')
    with pytest.raises(NotSerialChain, match="no movable joint"):
        ArmModel.from_urdf_string(rigid)


@pytest.mark.parametrize("name", ["q", "v", "a"])
@pytest.mark.parametrize(
    "value", [[0.1], [0.1, 0.2, 0.3], [0.1, np.nan], [np.inf, 0.0], ["x", "y"]]
)
def test_bad_state_vector_names_the_argument(paper_arm, name, value):
    args = {"q": [0.1, 0.2], "v": None, "a": None}
    args[name] = value
    with pytest.raises(InvalidInput) as err:
        paper_arm.joint_torques(args["q"], args["v"], args["a"])
    assert err.value.argument == name
    assert str(err.value).startswith(f"{name}:")


@pytest.mark.parametrize(
    "method",
    ["joint_torques", "payload_regressor", "mount_wrench", "composite_inertia"],
)
def test_every_entry_point_checks_q(paper_arm, method):
    with pytest.raises(InvalidInput, match="q"):
        getattr(paper_arm, method)([np.nan, 0.0])


def test_base_of_the_wrong_type(paper_arm):
    with pytest.raises(TypeError, match="BaseMotion"):
        paper_arm.joint_torques([0.1, 0.2], base=(0, 0, 0, 1))


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"mass": -0.1}, "mass"),
        ({"mass": np.nan}, "mass"),
        ({"mass": 0.1, "com": (0, 0)}, "com"),
        ({"mass": 0.1, "inertia": -np.eye(3)}, "inertia"),
        ({"mass": 0.1, "inertia": np.diag([1.0, 1.0, 3.0])}, "inertia"),  # triangle
        ({"mass": 0.1, "inertia": np.diag([1.0, 1.0, 2.01])}, "inertia"),  # by 0.5 %
    ],
)
def test_bad_payload_names_the_field(kwargs, field):
    with pytest.raises(InvalidInput) as err:
        Payload(**kwargs)
    assert err.value.argument == field


@pytest.mark.parametrize(
    "moments",
    [
        # Izz = Ixx + Iyy exactly, 2.468e-4, printed 0.0002469: the triangle
        # inequality fails by the rounding, 4e-4 of the value
        (0.0001234, 0.0001234, 0.0002469),
        # a thin plate of unequal sides: three values, each rounded, fail by
        # 8e-8 kg·m², 6.5e-4 of the largest moment but 3.2e-4 of the trace
        (1.211e-4, 2.523e-6, 1.237e-4),
    ],
)
def test_a_thin_plate_printed_to_four_digits_is_a_rigid_body(moments):
    plate = Payload(0.1, inertia=np.diag(moments))
    np.testing.assert_array_equal(np.diag(plate.inertia), moments)


def test_an_inertia_asymmetric_by_rounding_is_kept_symmetric():
    inertia = np.diag([2e-4, 3e-4, 4e-4])
    inertia[0, 1], inertia[1, 0] = 1.0e-5, 1.0001e-5  # [kg·m²]
    plate = Payload(0.1, inertia=inertia)
    assert plate.inertia[0, 1] == plate.inertia[1, 0] == pytest.approx(1.00005e-5)


def test_unnormalised_quaternion_reaches_the_user(paper_arm):
    with pytest.raises(InvalidInput, match="norm 2"):
        paper_arm.joint_torques(
            [0.1, 0.2], base=BaseMotion(orientation_xyzw=(0, 0, 0, 2))
        )


def test_urdf_text_with_an_encoding_declaration_loads():
    # what the shipped files (and most tools) write as their first line
    text = urdf_path().read_text()
    assert text.startswith("<?xml version='1.0' encoding='utf-8'?>")
    assert ArmModel.from_urdf_string(text).joint_names == ("joint1", "joint2")

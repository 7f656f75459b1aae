"""The shipped URDF files: valid for every consumer, and the generator's output."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from paper_closed_form import PlanarArm
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from dynamics import ArmModel, ArmSpec, InvalidInput, Payload, arm_urdf
from dynamics.arm_generator import shipped_files
from dynamics.resources import urdf_dir

SHIPPED = sorted(shipped_files())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_file_is_the_generators_output(name):
    assert (urdf_dir() / name).read_text() == shipped_files()[name], (
        f"urdf/{name} is stale: run python -m dynamics.arm_generator urdf"
    )


@pytest.mark.parametrize("name", SHIPPED)
def test_check_urdf_accepts(name):
    tool = shutil.which("check_urdf")
    assert tool, "check_urdf missing: apt-get install liburdfdom-tools"
    result = subprocess.run(
        [tool, str(urdf_dir() / name)], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Successfully Parsed XML" in result.stdout


@pytest.mark.parametrize("name", SHIPPED)
def test_yourdfpy_validates(name):
    urdf = yourdfpy.URDF.load(
        str(urdf_dir() / name), build_scene_graph=False, load_meshes=False
    )
    assert urdf.validate(), urdf.errors


@pytest.mark.parametrize("name", SHIPPED)
def test_pinocchio_and_drake_load(name):
    model = pin.buildModelFromUrdf(str(urdf_dir() / name))
    assert model.nq == 2
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(urdf_dir() / name))
    plant.Finalize()
    # a free root body (7 positions) and the two arm joints
    assert plant.num_positions() == 7 + 2
    assert {plant.GetJointByName(n).num_positions() for n in ("joint1", "joint2")} == {
        1
    }


def test_paper_arm_geometry(paper_arm):
    urdf = yourdfpy.URDF.load(
        str(urdf_dir() / "paper_arm.urdf"), build_scene_graph=False, load_meshes=False
    )
    joints = urdf.joint_map
    assert -joints["joint2"].origin[2, 3] == pytest.approx(0.0733)  # L1
    assert -joints["gripper_joint"].origin[2, 3] == pytest.approx(0.1055)  # L2
    np.testing.assert_array_equal(joints["joint1"].axis, joints["joint2"].axis)
    # zero is straight down; POS(90, 0) puts the gripper horizontal at +x
    _, p = paper_arm.tool_pose(np.radians([0, 0]))
    np.testing.assert_allclose(p, [0, 0, -(0.0733 + 0.1055)], atol=1e-15)
    _, p = paper_arm.tool_pose(np.radians([90, 0]))
    np.testing.assert_allclose(p, [0.0733 + 0.1055, 0, 0], atol=1e-15)


def test_paper_arm_masses_come_from_the_datasheets(paper_arm):
    # the MX-28 case (72 g) is the mount's; links carry an AX-18A (55.9 g) each
    assert paper_arm.mount_inertia.mass == pytest.approx(0.072)
    masses = [paper_arm.model.inertias[i].mass for i in (2, 3)]
    assert all(0.0559 < m < 0.0559 + 0.03 for m in masses)


def test_generator_variant_matches_closed_form(tmp_path):
    spec = ArmSpec(
        name="long_arm", l1=0.12, l2=0.2, joint1_servo="AX-18A", joint2_servo="MX-28"
    )
    path = tmp_path / "long_arm.urdf"
    path.write_text(arm_urdf(spec))
    arm = ArmModel.from_urdf(path)
    planar = PlanarArm.from_urdf(path)
    assert (planar.l1, planar.l2) == (0.12, 0.2)
    q = np.radians([40, 30])
    np.testing.assert_allclose(
        arm.joint_torques(q, payload=Payload(0.1)), planar.torques(*q, 0.1), rtol=1e-12
    )


def test_generator_rejects_unknown_servo():
    with pytest.raises(InvalidInput, match="XL-320"):
        ArmSpec(joint1_servo="XL-320")
    with pytest.raises(InvalidInput, match="l2"):
        ArmSpec(l2=0.0)


def test_joint_limits_as_the_urdf_gives_them():
    # a continuous joint has none (±inf), though Pinocchio models it with ±1e6
    arm = ArmModel.from_urdf(
        Path(__file__).parent / "data" / "mixed_joints.urdf",
        mount_frame="mount",
        tool_frame="hand",
    )
    np.testing.assert_array_equal(arm.lower_limits, [-np.inf, -0.05, -2.0])
    np.testing.assert_array_equal(arm.upper_limits, [np.inf, 0.1, 2.0])


def test_a_joint_named_as_the_tool_link_is_no_ambiguity():
    # so100's gripper is both a joint and a link: the tool is the link
    path = Path(__file__).parent / "data" / "mixed_joints.urdf"
    text = path.read_text().replace('name="hand_joint"', 'name="hand"')
    arm = ArmModel.from_urdf_string(text, mount_frame="mount", tool_frame="hand")
    reference = ArmModel.from_urdf(path, mount_frame="mount", tool_frame="hand")
    q = np.array([0.3, 0.02, -0.5])
    np.testing.assert_array_equal(
        arm.payload_regressor(q), reference.payload_regressor(q)
    )

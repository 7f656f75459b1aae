"""URDF loading's errors (issue 14): a clean line for broken XML (no lxml
noise first), a negative mass named with its link and file, and a gripper's
mimic fingers below the tool that do not block the arm's chain."""

from __future__ import annotations

import pytest

from dynamics import ArmModel, URDFError, example_robot_data_urdf, urdf_path


def test_broken_xml_is_one_clean_error(tmp_path, capfd):
    path = tmp_path / "broken.urdf"
    path.write_text('<robot name="x"><link name="a"/><joint name="j" type="fixed"')
    with pytest.raises(URDFError, match="not well-formed XML") as err:
        ArmModel.from_urdf(path)
    assert str(path) in str(err.value)
    out, errors = capfd.readouterr()
    assert "parsing approach" not in out + errors  # yourdfpy's recovery, not run


def test_a_negative_mass_names_its_link_and_file(tmp_path):
    text = urdf_path("paper_arm.urdf").read_text()
    path = tmp_path / "negative.urdf"
    path.write_text(text.replace('<mass value="0.0657955"/>', '<mass value="-0.1"/>'))
    with pytest.raises(URDFError, match=r"link 'link1' has mass -0\.1 kg") as err:
        ArmModel.from_urdf(path)
    assert str(path) in str(err.value)


def test_mimic_fingers_below_the_tool_do_not_block_the_chain():
    panda = example_robot_data_urdf("panda_description/urdf/panda.urdf")
    with pytest.warns(UserWarning, match="panda_finger_joint1"):
        arm = ArmModel.from_urdf(panda, "panda_link0", "panda_link8")
    assert arm.nq == 7
    assert arm.joint_names[-1] == "panda_joint7"

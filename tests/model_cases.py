"""The URDF files every model test runs on, and random states and payloads.

Plain helpers, imported by the tests (``from model_cases import ...``);
``conftest.py`` holds the fixtures built on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yourdfpy

from dynamics import ArmModel, BaseMotion, Payload, example_robot_data_urdf, urdf_path

DATA = Path(__file__).parent / "data"


@dataclass(frozen=True)
class UrdfCase:
    """A URDF file with the mount and tool links skyscale should use."""

    id: str
    path: Path
    mount: str
    tool: str

    def arm(self) -> ArmModel:
        return ArmModel.from_urdf(self.path, self.mount, self.tool)


def urdf_cases() -> list[UrdfCase]:
    erd = example_robot_data_urdf
    return [
        UrdfCase("paper_arm", urdf_path("paper_arm.urdf"), "mount", "gripper"),
        UrdfCase(
            "paper_arm_on_quadrotor",
            urdf_path("paper_arm_on_quadrotor.urdf"),
            "mount",
            "gripper",
        ),
        UrdfCase(
            "borinot_flying_arm_2",
            erd("borinot_description/urdf/borinot_flying_arm_2.urdf"),
            "borinot__base_link",
            "flying_arm_2__ee",
        ),
        UrdfCase(
            "hextilt_flying_arm_5",
            erd("hextilt_description/urdf/hextilt_flying_arm_5.urdf"),
            # the arm's own base link, below the hexacopter: exercises re-rooting
            "flying_arm_5__base_link",
            "flying_arm_5__gripper",
        ),
        UrdfCase("so100", erd("so_arm_description/urdf/so100.urdf"), "base", "jaw"),
        UrdfCase("mixed_joints", DATA / "mixed_joints.urdf", "mount", "hand"),
    ]


CASES = urdf_cases()


def stripped_urdf(path: Path) -> str:
    """The URDF without geometry or joint dynamics, for Drake.

    Meshes would need ROS package paths, and Drake warns about joint friction
    it does not model; neither matters for rigid-body dynamics.
    """
    urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False)
    for link in urdf.robot.links:
        link.visuals, link.collisions = [], []
    for joint in urdf.robot.joints:
        joint.dynamics = None
    return urdf.write_xml_string().decode()


def random_base(rng: np.random.Generator) -> BaseMotion:
    """A random attitude, angular velocity/acceleration and linear acceleration."""
    quat = rng.normal(size=4)
    return BaseMotion(
        quat / np.linalg.norm(quat),
        rng.normal(size=3),
        rng.normal(size=3) * 3.0,
        rng.normal(size=3) * 3.0,
    )


def random_state(
    rng: np.random.Generator, arm: ArmModel
) -> tuple[np.ndarray, np.ndarray, np.ndarray, BaseMotion]:
    """Random q, v, a (standard normal, one per joint) and a :func:`random_base`."""
    q, v, a = (rng.normal(size=arm.nq) for _ in range(3))
    return q, v, a, random_base(rng)


def random_payload(rng: np.random.Generator) -> Payload:
    """A random rigid payload, centre of mass within 5 cm of the tool frame."""
    # a random rigid body: moments from a mass distribution's second moments
    mass = rng.uniform(0.05, 0.5)
    second = mass * rng.uniform(1e-4, 1e-3, size=3)  # Σ m x², Σ m y², Σ m z²
    principal = second.sum() - second
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Payload(mass, rng.uniform(-0.05, 0.05, 3), rot @ np.diag(principal) @ rot.T)

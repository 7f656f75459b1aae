"""Generator of the paper's arm and its variants as URDF (with yourdfpy).

Each link's mass properties are built from parts (servo cases, brackets,
fingers) modelled as solid boxes, and every part's number is written into the
URDF as a comment with its source. The files in ``urdf/`` are this module's
output: regenerate them with ``python -m dynamics.arm_generator urdf``.

Geometry (the paper's Fig. 4): joint 1 at the mount, link 1 of length ``l1``
to joint 2, link 2 of length ``l2`` to the ``gripper`` frame where a grasped
object sits. Both axes are the mount's −y, so a positive angle swings the arm
towards the mount's +x, and zero is straight down: the paper's POS(α°, β°) is
``q = radians([α, β])``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yourdfpy
from lxml import etree

from .atomic_file import atomic_write
from .exceptions import InvalidInput
from .resources import PAPER_ARM, PAPER_ARM_ON_QUADROTOR, example_robot_data_urdf
from .servo import servo_spec

_ALUMINIUM = 2700.0  # [kg/m³]
_BRACKET_SECTION = (0.025, 0.002)  # [m] width × thickness, estimated


@dataclass(frozen=True)
class Part:
    """A solid box of a link: mass [kg], size [m] and centre [m] in the link frame."""

    name: str
    mass: float
    size: tuple[float, float, float]
    centre: tuple[float, float, float]
    source: str

    def inertia_about(self, point: np.ndarray) -> np.ndarray:
        """Inertia of the box about ``point`` [m], link axes [kg·m²]."""
        sx, sy, sz = self.size
        own = self.mass / 12.0 * np.diag([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2])
        d = np.asarray(self.centre) - point
        return own + self.mass * (d @ d * np.eye(3) - np.outer(d, d))


def _servo_case(servo: str, centre, purpose: str) -> Part:
    spec = servo_spec(servo)
    # the case's longest side lies along the link (z)
    size = tuple(sorted(spec.size_m))
    return Part(
        f"{servo} case ({purpose})",
        spec.mass_kg,
        size,
        tuple(centre),
        f"ROBOTIS e-manual: {spec.mass_kg * 1000:.1f} g, "
        f"{' × '.join(f'{s * 1000:g}' for s in spec.size_m)} mm",
    )


def _bracket(length: float, purpose: str) -> Part:
    width, thickness = _BRACKET_SECTION
    mass = _ALUMINIUM * length * width * thickness
    return Part(
        f"bracket ({purpose})",
        mass,
        (width, thickness, length),
        (0.0, 0.0, -length / 2),
        f"estimated: aluminium {length * 1000:.1f} × {width * 1000:g} × "
        f"{thickness * 1000:g} mm at 2.7 g/cm³",
    )


@dataclass(frozen=True)
class ArmSpec:
    """What varies between arm variants.

    Args:
        name: The URDF's robot name.
        l1: Joint 1 → joint 2 [m] (paper: 0.0733).
        l2: Joint 2 → gripper frame [m] (paper: 0.1055).
        joint1_servo: Servo at the mount (``"MX-28"`` or ``"AX-18A"``).
        joint2_servo: Servo at joint 2.
        gripper_servo: Servo closing the gripper.
        mount_offset: Joint 1's axis point in the mount frame [m].
        servo_case_offset: Distance from a servo's horn axis to its case
            centre [m]; the case sits behind the axis, towards the mount.
        finger_mass: Fingers and horn of the gripper [kg].
        joint1_limits: [rad]; the paper's workspace keeps the arm below
            the rotors, so link 1 never rises above the mount's plane.
        joint2_limits: [rad]; ±135° keeps the folded gripper clear of link 1
            (the AX-18A itself turns ±150°).
    """

    name: str = "skyscale_paper_arm"
    l1: float = 0.0733
    l2: float = 0.1055
    joint1_servo: str = "MX-28"
    joint2_servo: str = "AX-18A"
    gripper_servo: str = "AX-18A"
    mount_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    servo_case_offset: float = 0.010
    finger_mass: float = 0.012
    joint1_limits: tuple[float, float] = (-np.pi / 2, np.pi / 2)
    joint2_limits: tuple[float, float] = (-3 * np.pi / 4, 3 * np.pi / 4)
    parts: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for role in ("joint1_servo", "joint2_servo", "gripper_servo"):
            # any case and spelling (servo_spec), kept as the catalogue names it
            object.__setattr__(self, role, servo_spec(getattr(self, role)).name)
        for name in ("l1", "l2"):
            if not getattr(self, name) > 0.0:
                raise InvalidInput(name, getattr(self, name), "must be > 0 [m]")
        off = self.servo_case_offset
        fingers = Part(
            "fingers and horn",
            self.finger_mass,
            (0.040, 0.030, 0.020),
            (0.0, 0.0, -self.l2),
            "estimated: two printed fingers with screws, centred on the grasp point",
        )
        # assumed: the gripper servo's case sits 2.5 case offsets (25 mm)
        # above the grasp point, behind the fingers it drives
        gripper_case = (0.0, 0.0, -self.l2 + 2.5 * off)
        parts = {
            # Joint 1's servo case is bolted to the UAV: it loads no joint.
            "mount": [_servo_case(self.joint1_servo, (0.0, 0.0, off), "joint 1")],
            "link1": [
                _bracket(self.l1, "joint 1 → joint 2"),
                _servo_case(self.joint2_servo, (0.0, 0.0, -self.l1 + off), "joint 2"),
            ],
            "link2": [
                _bracket(self.l2, "joint 2 → gripper"),
                _servo_case(self.gripper_servo, gripper_case, "gripper"),
                fingers,
            ],
        }
        object.__setattr__(self, "parts", parts)


def _inertial(parts: list[Part]) -> yourdfpy.Inertial:
    mass = sum(p.mass for p in parts)
    com = sum(p.mass * np.asarray(p.centre) for p in parts) / mass
    inertia = sum(p.inertia_about(com) for p in parts)
    origin = np.eye(4)
    origin[:3, 3] = com
    return yourdfpy.Inertial(origin=origin, mass=mass, inertia=inertia)


def _transform(xyz) -> np.ndarray:
    origin = np.eye(4)
    origin[:3, 3] = xyz
    return origin


def _arm_robot(spec: ArmSpec) -> yourdfpy.Robot:
    axis = np.array([0.0, -1.0, 0.0])
    joints = []
    for i, (parent, child, xyz, servo, limits) in enumerate(
        [
            (
                "mount",
                "link1",
                spec.mount_offset,
                spec.joint1_servo,
                spec.joint1_limits,
            ),
            ("link1", "link2", (0, 0, -spec.l1), spec.joint2_servo, spec.joint2_limits),
        ],
        start=1,
    ):
        limit = yourdfpy.Limit(
            effort=float(
                servo_spec(servo).stall_torque(servo_spec(servo).rated_voltage)
            ),
            velocity=float(servo_spec(servo).no_load_speed),
            lower=float(limits[0]),
            upper=float(limits[1]),
        )
        joints.append(
            yourdfpy.Joint(
                f"joint{i}",
                "revolute",
                parent,
                child,
                _transform(xyz),
                axis,
                limit=limit,
            )
        )
    joints.append(
        yourdfpy.Joint(
            "gripper_joint", "fixed", "link2", "gripper", _transform((0, 0, -spec.l2))
        )
    )
    links = [
        yourdfpy.Link(name, _inertial(spec.parts[name]))
        for name in ("mount", "link1", "link2")
    ]
    links.append(yourdfpy.Link("gripper"))
    return yourdfpy.Robot(spec.name, links=links, joints=joints)


def _annotated(robot: yourdfpy.Robot, notes: dict[str, list[str]], header: str) -> str:
    urdf = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    root = etree.fromstring(urdf.write_xml_string())
    root.insert(0, etree.Comment(header))
    for link in root.findall("link"):
        for note in reversed(notes.get(link.get("name"), [])):
            link.insert(0, etree.Comment(f" {note} "))
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="utf-8").decode() + "\n"


def _mm(size) -> str:
    return " × ".join(f"{s * 1000:.1f}" for s in size)


def _part_notes(spec: ArmSpec) -> dict[str, list[str]]:
    notes = {
        name: [
            f"{p.name}: {p.mass * 1000:.2f} g box {_mm(p.size)} mm "
            f"centred at z = {p.centre[2] * 1000:.1f} mm ({p.source})"
            for p in parts
        ]
        for name, parts in spec.parts.items()
    }
    notes["mount"].append(
        "the mount is rigidly attached to the UAV: its mass loads no joint"
    )
    notes["gripper"] = [
        "grasp point: a held object's centre of mass is given in this frame"
    ]
    return notes


_HEADER = (
    " Generated by dynamics.arm_generator (skyscale); do not edit by hand.\n"
    "     Inertials combine solid-box parts (listed per link, with sources);\n"
    "     servo case centres sit {off:g} mm from their horn axis (assumed).\n"
    "     Joint effort = stall torque at 12 V, velocity = no-load speed at 12 V. "
)


def arm_urdf(spec: ArmSpec | None = None) -> str:
    """The arm of ``spec`` (default: the paper's) as URDF XML text."""
    spec = ArmSpec() if spec is None else spec
    header = _HEADER.format(off=spec.servo_case_offset * 1000)
    return _annotated(_arm_robot(spec), _part_notes(spec), header)


#: Where the mount sits under hector's body frame [m] (assumed: its landing
#: gear clearance).
HECTOR_MOUNT = (0.0, 0.0, -0.06)


def arm_on_quadrotor_urdf(spec: ArmSpec | None = None, mount_xyz=HECTOR_MOUNT) -> str:
    """The arm hung under hector's quadrotor (example-robot-data) as URDF text.

    The quadrotor keeps its own inertial; its meshes are dropped (dynamics
    needs none, and the files would not resolve outside ROS).
    """
    spec = ArmSpec(name="skyscale_paper_arm_on_hector") if spec is None else spec
    hector = yourdfpy.URDF.load(
        str(example_robot_data_urdf("hector_description/robots/quadrotor_base.urdf")),
        load_meshes=False,
        build_scene_graph=False,
    ).robot
    base = next(link for link in hector.links if link.name == "base_link")
    robot = _arm_robot(spec)
    robot.links.insert(0, yourdfpy.Link("base_link", base.inertial))
    robot.joints.insert(
        0,
        yourdfpy.Joint(
            "mount_joint", "fixed", "base_link", "mount", _transform(mount_xyz)
        ),
    )
    notes = _part_notes(spec)
    notes["base_link"] = [
        "hector quadrotor body: inertial from example-robot-data "
        "hector_description/robots/quadrotor_base.urdf"
    ]
    header = _HEADER.format(off=spec.servo_case_offset * 1000)
    return _annotated(robot, notes, header)


def shipped_files() -> dict[str, str]:
    """File name → text of every URDF skyscale ships."""
    return {PAPER_ARM: arm_urdf(), PAPER_ARM_ON_QUADROTOR: arm_on_quadrotor_urdf()}


def main(argv: list[str] | None = None) -> int:
    """Write the shipped URDF files into a folder.

    ``python -m dynamics.arm_generator DIR``
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", type=Path)
    args = parser.parse_args(argv)
    args.directory.mkdir(parents=True, exist_ok=True)
    for name, text in shipped_files().items():
        with atomic_write(args.directory / name) as f:
            f.write(text)
        print(f"wrote {args.directory / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

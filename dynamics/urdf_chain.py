"""Reading a URDF into the arm skyscale models: the chain from mount to tool.

The file is parsed and validated with yourdfpy, then re-rooted at the mount
link: fixed joints above the mount are reversed so that the mount becomes the
root, and whatever was welded to it (the UAV body, a servo case) hangs from it
rigidly. Pinocchio then gets a tree whose root is the mount, with a free-flyer
joint there that carries the UAV's motion. Every movable joint below the mount
must lie on the path to the tool: a branch (a second arm, a rotor joint) would
be a degree of freedom the servo readings say nothing about.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yourdfpy
from lxml import etree

from .exceptions import FrameNotFound, NotSerialChain, URDFError

#: Joint types skyscale accepts on the arm's chain.
MOVABLE_TYPES = ("revolute", "continuous", "prismatic")
#: A continuous joint is modelled as a revolute one with these limits [rad],
#: so that every joint has one coordinate (nq == nv).
_CONTINUOUS_LIMIT = 1e6


@dataclass(frozen=True)
class ArmChain:
    """The part of a URDF that :class:`~dynamics.ArmModel` models.

    Attributes:
        source: Where the URDF came from (path or ``"<string>"``).
        robot_name: The ``<robot name>``.
        urdf_xml: The re-rooted URDF (mount link as root), as XML text.
        mount_frame: Name of the mount link.
        tool_frame: Name of the tool link.
        joint_names: Movable joints from mount to tool, in chain order.
        lower: Lower joint limits [rad or m].
        upper: Upper joint limits [rad or m].
    """

    source: str
    robot_name: str
    urdf_xml: str
    mount_frame: str
    tool_frame: str
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray


def _parse(source: str, text: str | None, path: Path | None) -> yourdfpy.URDF:
    kwargs = {"load_meshes": False, "build_scene_graph": False}
    # strict XML first: yourdfpy logs lxml's complaint and then "recovers" a
    # half-read tree, whose errors would point away from the real one
    try:
        data = text.encode() if text is not None else path.read_bytes()
        etree.fromstring(data, etree.XMLParser(remove_blank_text=True))
    except etree.XMLSyntaxError as exc:
        raise URDFError(source, f"is not well-formed XML: {exc}") from exc
    try:
        if text is not None:
            # bytes: lxml refuses text that declares its own encoding
            urdf = yourdfpy.URDF.load(io.BytesIO(text.encode()), **kwargs)
        else:
            urdf = yourdfpy.URDF.load(str(path), **kwargs)
    except etree.XMLSyntaxError as exc:
        raise URDFError(source, f"is not well-formed XML: {exc}") from exc
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise URDFError(source, f"is not a valid URDF: {exc}") from exc
    links = [link.name for link in urdf.robot.links]
    known = set(links)
    for link in urdf.robot.links:
        mass = None if link.inertial is None else link.inertial.mass
        if mass is not None and not mass >= 0:  # NaN fails too
            raise URDFError(source, f"link {link.name!r} has mass {mass} kg (< 0)")
    for joint in urdf.robot.joints:
        for end in (joint.parent, joint.child):
            if end not in known:
                raise URDFError(
                    source, f"joint {joint.name!r} names a missing link {end!r}"
                )
    if len(links) != len(known):
        raise URDFError(source, "has two links of the same name")
    children = [joint.child for joint in urdf.robot.joints]
    if len(children) != len(set(children)):
        raise URDFError(source, "a link has two parent joints (the links form no tree)")
    roots = known - set(children)
    if len(roots) != 1:
        raise URDFError(source, f"must have exactly one root link, has {sorted(roots)}")
    return urdf


def _path_to_root(joints_by_child: dict, link: str) -> list:
    path = []
    while link in joints_by_child:
        joint = joints_by_child[link]
        path.append(joint)
        link = joint.parent
    return path


def _reroot(source: str, robot: yourdfpy.Robot, mount: str) -> None:
    """Reverse the fixed joints between the root and ``mount`` (in place)."""
    joints_by_child = {joint.child: joint for joint in robot.joints}
    for joint in _path_to_root(joints_by_child, mount):
        if joint.type != "fixed":
            raise NotSerialChain(
                source,
                f"the mount {mount!r} is moved by joint {joint.name!r} "
                f"({joint.type}); the mount must be rigidly attached to the UAV",
                [joint.name],
            )
        origin = np.eye(4) if joint.origin is None else joint.origin
        joint.origin = np.linalg.inv(origin)
        joint.parent, joint.child = joint.child, joint.parent


def _freeze_below_tool(source: str, robot, tool: str) -> None:
    """Movable joints below the tool frame (a gripper's fingers, mimic ones
    too) become fixed at their zero position: what the tool carries, not the
    arm's chain. Said with their names."""
    below, frozen = {tool}, []
    changed = True
    while changed:
        changed = False
        for joint in robot.joints:
            if joint.parent in below and joint.child not in below:
                below.add(joint.child)
                changed = True
                if joint.type != "fixed":
                    frozen.append(joint.name)
                    joint.type, joint.mimic, joint.limit = "fixed", None, None
                    joint.axis = None
    if frozen:
        warnings.warn(
            f"{source}: joints {frozen} below the tool frame {tool!r} are held "
            "fixed at their zero position (the tool carries them)",
            stacklevel=4,  # the caller of ArmModel.from_urdf
        )


def load_chain(
    path: str | Path | None = None,
    *,
    text: str | None = None,
    mount_frame: str = "mount",
    tool_frame: str = "gripper",
) -> ArmChain:
    """Parse a URDF and extract the serial chain from ``mount_frame`` to ``tool_frame``.

    Args:
        path: The URDF file (ignored if ``text`` is given).
        text: The URDF as XML text instead of a file.
        mount_frame: Link where the arm attaches to the UAV.
        tool_frame: Link where the payload is held.

    Raises:
        URDFError: The file is missing, malformed or not a tree.
        FrameNotFound: ``mount_frame`` or ``tool_frame`` is not a link.
        NotSerialChain: The mount moves, the tool is not below a movable
            joint, or a movable joint lies off the mount-to-tool path.
    """
    if text is None:
        if path is None:
            raise URDFError("<none>", "no URDF path or text given")
        file = Path(path)
        source = str(file)
        if not file.is_file():
            raise URDFError(source, "no such file")
    else:
        file, source = None, "<string>"
    robot = _parse(source, text, file).robot  # freshly parsed: ours to edit
    links = [link.name for link in robot.links]
    for frame, role in ((mount_frame, "mount"), (tool_frame, "tool")):
        if frame not in links:
            raise FrameNotFound(source, frame, role, links)
    _reroot(source, robot, mount_frame)

    joints_by_child = {joint.child: joint for joint in robot.joints}
    chain = list(reversed(_path_to_root(joints_by_child, tool_frame)))
    on_path = {joint.name for joint in chain}
    _freeze_below_tool(source, robot, tool_frame)
    for joint in robot.joints:
        if joint.type in ("floating", "planar"):
            raise NotSerialChain(
                source,
                f"joint {joint.name!r} is {joint.type}; arms need 1-DoF joints",
                [joint.name],
            )
        if joint.mimic is not None and joint.name in on_path:
            raise NotSerialChain(
                source,
                f"joint {joint.name!r} mimics another; not supported",
                [joint.name],
            )
    off_path = [
        j.name
        for j in robot.joints
        if j.type in MOVABLE_TYPES and j.name not in on_path
    ]
    if off_path:
        raise NotSerialChain(
            source,
            f"movable joints {off_path} are not on the path from {mount_frame!r} "
            f"to {tool_frame!r}: the arm must be one serial chain "
            "(make them fixed in the URDF if they do not move)",
            off_path,
        )
    movable = [joint for joint in chain if joint.type in MOVABLE_TYPES]
    if not movable:
        raise NotSerialChain(
            source, f"no movable joint between {mount_frame!r} and {tool_frame!r}"
        )
    lower, upper = [], []
    for joint in movable:
        limit = None if joint.type == "continuous" else joint.limit
        lower.append(-np.inf if limit is None or limit.lower is None else limit.lower)
        upper.append(np.inf if limit is None or limit.upper is None else limit.upper)
        if joint.type == "continuous":  # limits recorded above: ±inf
            joint.type = "revolute"
            joint.limit = yourdfpy.Limit(
                effort=getattr(joint.limit, "effort", None) or 0.0,
                velocity=getattr(joint.limit, "velocity", None) or 0.0,
                lower=-_CONTINUOUS_LIMIT,
                upper=_CONTINUOUS_LIMIT,
            )
    for link in robot.links:
        # Geometry is not needed for dynamics and may point at meshes that
        # are not installed; dropping it keeps every consumer file-free.
        link.visuals = []
        link.collisions = []
    xml = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    return ArmChain(
        source=source,
        robot_name=robot.name,
        urdf_xml=xml.write_xml_string().decode(),
        mount_frame=mount_frame,
        tool_frame=tool_frame,
        joint_names=tuple(joint.name for joint in movable),
        lower=np.array(lower, dtype=float),
        upper=np.array(upper, dtype=float),
    )

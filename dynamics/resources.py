"""Where the URDF files are: skyscale's own and example-robot-data's."""

from __future__ import annotations

import sys
from pathlib import Path

from .exceptions import URDFError

#: The paper's arm: MX-28 at the mount, AX-18A at the elbow, AX-18A gripper.
PAPER_ARM = "paper_arm.urdf"
#: The paper's arm hung under hector's quadrotor (example-robot-data).
PAPER_ARM_ON_QUADROTOR = "paper_arm_on_quadrotor.urdf"


def urdf_dir() -> Path:
    """The folder holding skyscale's URDF files.

    An installed wheel carries them inside the package (``dynamics/urdf``);
    a source checkout (or an editable install) has them at the top of the
    repository (``urdf/``).
    """
    here = Path(__file__).resolve().parent
    for candidate in (here / "urdf", here.parent / "urdf"):
        if (candidate / PAPER_ARM).is_file():
            return candidate
    raise URDFError(str(here / "urdf"), "skyscale's URDF files are not installed")


def urdf_path(name: str = PAPER_ARM) -> Path:
    """Path of one of skyscale's URDF files, by file name."""
    path = urdf_dir() / name
    if not path.is_file():
        shipped = sorted(p.name for p in urdf_dir().glob("*.urdf"))
        raise URDFError(str(path), f"no such skyscale URDF (shipped: {shipped})")
    return path


def example_robot_data_dir() -> Path:
    """The ``robots/`` folder of the installed example-robot-data package.

    Its wheel installs data only (no Python loader), under a ``cmeel.prefix``
    folder in site-packages; a system or conda install puts it under the
    interpreter's prefix.
    """
    tail = Path("share", "example-robot-data", "robots")
    roots = [Path(p) / "cmeel.prefix" for p in sys.path if p] + [Path(sys.prefix)]
    for root in roots:
        if (root / tail).is_dir():
            return root / tail
    raise URDFError(str(tail), "example-robot-data is not installed")


def example_robot_data_urdf(relative: str) -> Path:
    """A URDF of example-robot-data, e.g. ``"so_arm_description/urdf/so100.urdf"``."""
    path = example_robot_data_dir() / relative
    if not path.is_file():
        raise URDFError(str(path), "no such file in example-robot-data")
    return path

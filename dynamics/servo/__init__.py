"""Dynamixel servos: datasheet models (:mod:`.catalogue`) and torque calibration.

Sign convention: a servo's Present Load sign (bit 10 set = CW) is in the
servo's own sense, and so is every fraction and torque a :class:`ServoSpec`
returns; :attr:`ServoCalibration.direction` maps it onto the URDF joint axis.
"""

from .ax import AX18A
from .bam import BamModel, bam_model
from .calibration import ServoCalibration, load_calibration, save_calibration
from .catalogue import SERVOS, servo_spec, servo_specs
from .mx import MX28, MX64, MX64_2, MX106, MX106_2
from .spec import LOAD_LIMIT, ServoSpec
from .x_series import XL330, XM430

__all__ = [
    "AX18A",
    "LOAD_LIMIT",
    "MX28",
    "MX64",
    "MX64_2",
    "MX106",
    "MX106_2",
    "SERVOS",
    "XL330",
    "XM430",
    "BamModel",
    "ServoCalibration",
    "ServoSpec",
    "bam_model",
    "load_calibration",
    "save_calibration",
    "servo_spec",
    "servo_specs",
]

"""Dynamixel servos: datasheet models (MX-28, AX-18A) and torque calibration.

Sign convention: a servo's Present Load sign (bit 10 set = CW) is in the
servo's own sense, and so is every fraction and torque a :class:`ServoSpec`
returns; :attr:`ServoCalibration.direction` maps it onto the URDF joint axis.
"""

from .calibration import ServoCalibration, load_calibration, save_calibration
from .spec import AX18A, LOAD_LIMIT, MX28, SERVOS, ServoSpec

__all__ = [
    "AX18A",
    "LOAD_LIMIT",
    "MX28",
    "SERVOS",
    "ServoCalibration",
    "ServoSpec",
    "load_calibration",
    "save_calibration",
]

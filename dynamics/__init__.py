"""skyscale's model of an arm under a UAV, exact, from its URDF.

>>> from dynamics import ArmModel, BaseMotion, Payload
>>> arm = ArmModel.from_urdf()                      # the paper's arm
>>> tau = arm.joint_torques([0.785, 0.785], payload=Payload(0.273))
"""

from .arm_generator import ArmSpec, arm_on_quadrotor_urdf, arm_urdf
from .arm_model import ArmModel
from .base_motion import GRAVITY, BaseMotion
from .casadi_twin import CasadiTwin
from .exceptions import (
    DynamicsError,
    FrameNotFound,
    InvalidInput,
    NotSerialChain,
    ServoRangeError,
    URDFError,
)
from .payload import Payload, RigidInertia
from .resources import (
    PAPER_ARM,
    PAPER_ARM_ON_QUADROTOR,
    example_robot_data_urdf,
    urdf_path,
)
from .servo import AX18A, MX28, ServoCalibration, ServoSpec

__all__ = [
    "AX18A",
    "GRAVITY",
    "MX28",
    "PAPER_ARM",
    "PAPER_ARM_ON_QUADROTOR",
    "ArmModel",
    "ArmSpec",
    "BaseMotion",
    "CasadiTwin",
    "DynamicsError",
    "FrameNotFound",
    "InvalidInput",
    "NotSerialChain",
    "Payload",
    "RigidInertia",
    "ServoCalibration",
    "ServoRangeError",
    "ServoSpec",
    "URDFError",
    "arm_on_quadrotor_urdf",
    "arm_urdf",
    "example_robot_data_urdf",
    "urdf_path",
]

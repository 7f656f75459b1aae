"""skyscale's estimators of payload mass and centre of mass.

>>> from estimator import BatchEstimator, Recording
>>> estimate = BatchEstimator(arm).fit(recording)      # doctest: +SKIP
"""

from .bag_reader import read_bag
from .batch import BatchEstimator
from .calibration import CalibrationResult, calibrate
from .cramer_rao import cramer_rao_bound
from .exceptions import (
    BadSample,
    BadShape,
    EstimatorError,
    LogError,
    NotEnoughData,
    RecordingFileError,
    Undetermined,
)
from .log_reader import read_log
from .moving_calibration import FRICTION_FAMILIES
from .online import OnlineEstimator, OnlineTuning
from .paper_estimator import PaperEstimator, PaperOutput, PaperRun
from .payload_estimate import PARAMETERS, PayloadEstimate
from .recording import Recording
from .weighing import WeighingPlan, plan_weighing

__all__ = [
    "FRICTION_FAMILIES",
    "PARAMETERS",
    "BadSample",
    "BadShape",
    "BatchEstimator",
    "CalibrationResult",
    "EstimatorError",
    "LogError",
    "NotEnoughData",
    "OnlineEstimator",
    "OnlineTuning",
    "PaperEstimator",
    "PaperOutput",
    "PaperRun",
    "PayloadEstimate",
    "Recording",
    "RecordingFileError",
    "Undetermined",
    "WeighingPlan",
    "calibrate",
    "cramer_rao_bound",
    "plan_weighing",
    "read_bag",
    "read_log",
]

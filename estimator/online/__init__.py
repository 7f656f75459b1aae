"""The online estimator: one CasADi step function (:mod:`.step`), its flat
vectors' layouts (:mod:`.layout`), outputs (:mod:`.output`) and tuning
(:mod:`.tuning`), and the Python wrapper :class:`OnlineEstimator`
(:mod:`.estimator`). The derivation: ``docs/online_filter.md``."""

from .estimator import OnlineEstimator
from .tuning import OnlineTuning

__all__ = ["OnlineEstimator", "OnlineTuning"]

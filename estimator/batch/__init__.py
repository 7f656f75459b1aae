"""The batch fit: :class:`BatchEstimator` (:mod:`.estimator`), its noise
model (:mod:`.noise`: white noise, friction held per segment) and its
IPOPT solve of the point-mass parameters (:mod:`.solver`)."""

from .estimator import BatchEstimator

__all__ = ["BatchEstimator"]

"""The batch fit's noise model: white noise per joint, friction held per segment.

:class:`~estimator.batch.estimator.BatchEstimator` weighs its residuals by
white noise of variance ``white_j`` per joint (given, or learned from the
residuals' scatter within segments: :func:`white_variance`) plus a friction
bias held over each friction segment (:func:`held_variance`), the model of
:func:`~estimator.segments.gls_normal_equations`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..segments import segment_rows, within_variance


def held_variance(calibrations, unknown, labels, sliding=None) -> np.ndarray:
    """Variance of the friction bias held per segment (G, nq) [N²·m²].

    Uniform in each joint's band: ``friction²/3``, where the joint is at
    rest: the band is what a stuck gear may hold. A sliding joint's friction
    is the calibration's Coulomb and viscous terms, and what they leave is
    the calibration's noise, so a segment in which the joint mostly slides
    holds no band. Where the friction's side
    is unknown (a joint that does not slide under a shaking UAV, each such
    sample a segment of its own, :func:`~estimator.segments.friction_side`)
    the direction term is off: its rest term (``hold``, or ``coulomb``) is
    on either side then, its square more.

    Args:
        calibrations: One :class:`~dynamics.servo.ServoCalibration` per joint.
        unknown: (N, nq) where the side is unknown
            (:attr:`~estimator.payload_model.RegressionData.side_unknown`).
        labels: (N,) friction segments (:func:`~estimator.segments.friction_segments`).
        sliding: (N, nq) where the joint slides (``None``: nowhere).
    """
    friction = np.array([cal.friction for cal in calibrations])
    rest = np.array([cal.rest_term for cal in calibrations])
    unknown = segment_rows(np.asarray(unknown, dtype=float), labels) > 0.5
    band = np.broadcast_to(friction**2 / 3, unknown.shape)
    if sliding is not None:
        slides = segment_rows(np.asarray(sliding, dtype=float), labels) > 0.5
        band = np.where(slides, 0.0, band)
    return band + unknown * rest**2


def variance_floor(target) -> np.ndarray:
    """A least white variance per joint [N²·m²]: noise-free data keep finite weights."""
    return np.full(target.shape[1], 1e-12 * (1.0 + np.mean(target**2)))


def white_variance(residual, target, labels, held) -> np.ndarray:
    """Per-joint white-noise variance [N²·m²] from residuals within segments.

    Friction moves a whole segment's residuals together; what scatters them
    around their segment's mean is the noise. With a single sample per
    segment (a moving arm, a shaking UAV) there is no "within": the
    residuals' mean square less the held bias's variance counts as noise.

    Args:
        residual, target: (N, nq) [N·m]. labels: (N,) friction segments.
        held: (G, nq) held variance per segment (:func:`held_variance`).
    """
    counts = np.bincount(labels)
    if counts.max() > 1:
        variance = within_variance(residual, labels)
    else:  # the held bias is then in every residual: take it out
        variance = np.mean(residual**2 - held[labels], axis=0)
    return np.maximum(variance, variance_floor(target))


@dataclass(frozen=True)
class Noise:
    """The noise model a fit ended with (see
    :func:`~estimator.segments.gls_normal_equations`)."""

    variance: np.ndarray  # white noise per joint [N²·m²]
    held: np.ndarray  # (G, nq) friction bias held per segment [N²·m²]
    weights: np.ndarray  # (N, nq) robust-loss weights
    labels: np.ndarray  # (N,) friction segments

    def gls_terms(self):
        """The noise arguments of :func:`~estimator.segments.gls_normal_equations`."""
        return self.weights, self.variance, self.held, self.labels

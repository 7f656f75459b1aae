"""The batch fit's noise model: white noise per joint, friction held per segment.

:class:`~estimator.batch_estimator.BatchEstimator` weighs its residuals by
white noise of variance ``white_j`` per joint (given, or learned from the
residuals' scatter within segments: :func:`white_variance`) plus a friction
bias held over each friction segment (:func:`held_variance`), the model of
:func:`~estimator.segments.gls_normal_equations`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .segments import segment_means, segment_rows, shaking_samples


def held_variance(calibrations, recording, labels) -> np.ndarray:
    """Variance of the friction bias held per segment (G, nq) [N²·m²].

    Uniform in each joint's band: ``friction²/3``. Where the UAV shakes
    (each sample a segment of its own) the direction term is off (see
    :func:`~estimator.payload_model.regression_data`): the Coulomb friction
    is on either side then, ``coulomb²`` more.

    Args:
        calibrations: One :class:`~dynamics.servo.ServoCalibration` per joint.
        recording: The samples the labels label.
        labels: (N,) friction segments (:func:`~estimator.segments.friction_segments`).
    """
    friction = np.array([cal.friction for cal in calibrations])
    coulomb = np.array([cal.coulomb for cal in calibrations])
    shaking = segment_rows(shaking_samples(recording).astype(float), labels)
    return friction**2 / 3 + (shaking[:, None] > 0.5) * coulomb**2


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
        within = residual - segment_means(residual, labels)
        dof = max(len(residual) - len(counts), 1)
        variance = np.sum(within**2, axis=0) / dof
    else:  # the held bias is then in every residual: take it out
        variance = np.mean(residual**2 - held[labels], axis=0)
    return np.maximum(variance, variance_floor(target))


def correlation_factor(series) -> float:
    """How much an autocorrelated series' mean varies more than a white one's.

    The integrated autocorrelation time of ``series`` (N,), ``1 + 2 Σ ρ(k)``,
    by Geyer's initial positive sequence (sums of adjacent pairs of
    autocorrelations, stopped at the first that is not positive), at least
    1. 1 for white noise; a series that holds its sign over runs of r samples
    is about r.
    """
    x = np.asarray(series, dtype=float)
    n = len(x)
    x = x - x.mean()
    power = float(x @ x)
    if n < 4 or power <= 0.0:
        return 1.0
    spectrum = np.fft.rfft(x, 2 * n)
    rho = np.fft.irfft(spectrum * spectrum.conj(), 2 * n)[:n] / power
    tau = -1.0
    for m in range(n // 2):
        pair = rho[2 * m] + rho[2 * m + 1]
        if pair <= 0.0:
            break
        tau += 2.0 * pair
    return max(tau, 1.0)


@dataclass(frozen=True)
class Noise:
    """The noise model a fit ended with (see
    :func:`~estimator.segments.gls_normal_equations`)."""

    variance: np.ndarray  # white noise per joint [N²·m²]
    held: np.ndarray  # (G, nq) friction bias held per segment [N²·m²]
    weights: np.ndarray  # (N, nq) robust-loss weights
    labels: np.ndarray  # (N,) friction segments
    #: (N,) where the UAV shakes, and the correlation factor of those
    #: samples' residuals (see :meth:`information_terms`)
    shaking: np.ndarray | None = None
    correlation: float = 1.0

    def gls_terms(self):
        """The noise arguments of :func:`~estimator.segments.gls_normal_equations`."""
        return self.weights, self.variance, self.held, self.labels

    def information_terms(self):
        """:meth:`gls_terms` for the covariance: shaking samples count less.

        Each shaking sample is a friction draw of its own, but the friction
        flips with the shaking, so their residuals hold their sign over part
        of a period: their information is that of ``correlation`` times fewer
        independent samples.
        """
        if self.shaking is None or self.correlation == 1.0:
            return self.gls_terms()
        weights = self.weights.copy()
        weights[self.shaking] /= self.correlation
        return weights, self.variance, self.held, self.labels

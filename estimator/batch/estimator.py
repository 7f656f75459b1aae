"""Fit payload mass and centre of mass to a whole recording: :class:`BatchEstimator`."""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from dynamics import ArmModel, InvalidInput
from dynamics.servo import ServoCalibration

from ..exceptions import BadShape, NotEnoughData
from ..payload_estimate import PayloadEstimate
from ..payload_model import (
    calibration_list,
    hold_static_poses,
    identifiable_mask,
    marginal_covariance,
    mask_covariance,
    point_mass_parameters,
    regression_data,
    timing_variance,
)
from ..recording import Recording, check_arm
from ..segments import (
    friction_segments,
    gls_chi2,
    gls_normal_equations,
    rest_windows,
    segment_means,
    within_variance,
)
from .noise import Noise, held_variance, variance_floor, white_variance
from .solver import point_mass_solver, solve_point_mass

#: How many of its own standard deviations (√(2/dof)) χ²/dof may exceed 1
#: for ``valid``.
CHI2_SIGMAS = 4.0


class BatchEstimator:
    """Generalised least-squares (or Huber) fit of θ = (m, c) with CasADi and IPOPT.

    The residual of sample k, joint j is ``r = cal(τ_reading) − τ_arm − Y π(θ)``
    (m ≥ 0, c inside a box). Its noise model is white noise plus a friction
    bias that a servo holds while its joint holds still (``friction²/3``, a
    uniform bounded bias, shared by the segment's samples, see
    :func:`~estimator.segments.friction_segments`): the fit minimises
    ``rᵀ Σ⁻¹ r`` for that covariance. Where the UAV shakes
    (:func:`~estimator.segments.shaking_samples`, at the fixed thresholds
    :data:`~estimator.segments.SHAKING`, the online estimator's defaults)
    each sample is a segment of its own. The direction term's sign is the
    friction's side (:func:`~estimator.segments.friction_side`): a sliding
    joint's velocity's (|v| above :data:`~estimator.segments.REST_SPEED`),
    else its last motion's, but unknown under a shaking UAV, where the term
    is off and the held variance is ``friction²/3 + coulomb²``. Because r
    is linear in π, this is aggregated into a 10×10 quadratic form first:
    the NLP has 4 variables
    (plus 2 per joint with ``fit_calibration``) whatever the number of
    samples. The Huber loss is handled by iteratively reweighting it.

    ``valid`` needs an identifiable mass with std ≤ ``valid_mass_std``, a
    converged solver, no estimated value pinned at its box, and residuals
    that agree with the noise and friction model: χ²/dof within
    :data:`CHI2_SIGMAS` of its expectation 1 (χ²/dof has a standard
    deviation of √(2/dof)), so that a model 4σ off (a calibration from
    another servo, a load change inside the recording) is not flown with;
    ``settled`` means the solver converged. The covariance is widened by
    χ²/dof where that exceeds 1 either way.

    Args:
        arm: The arm model.
        calibration: Joint name → ServoCalibration (or a CalibrationResult);
            missing joints are uncalibrated.
        noise_std: Torque noise per joint [N·m] (scalar or (nq,)); ``None``:
            the calibration's (each joint's ``noise_std``, what ``calibrate``
            measured) where every joint has one, else estimated from the
            residuals' scatter within friction segments. A calibration's
            friction band enters as the bias held per segment.
        com: A known centre of mass (x, y, z) in the tool frame [m] (the
            paper's object centred on the grasp point: (0, 0, 0)); ``None``
            estimates it within ``com_bounds``. Known, it is reported as
            given, with zero std, and the mass alone is fitted (what a
            one-joint arm or a single pose can tell).
        com_bounds: ((lo, hi) × 3) box for c in the tool frame [m]; the
            default is a 15 cm reach around the grasp point. ``lo == hi``
            fixes that component (known in that axis only).
        max_mass: Upper bound on m [kg].
        loss: ``"l2"`` or ``"huber"``.
        huber_delta: Huber threshold in noise standard deviations.
        fit_calibration: Also fit each joint's gain and offset (the direction
            of the given calibration is kept, and its back-EMF per reading
            unit, ``damping / gain``, so that the damping follows the gain).
            The readings are then regressors themselves: they are held at
            their rest windows' means with the arm model (regressed sample
            by sample, a hunting servo's jitter would shrink the gain), and
            their jitter within those windows is the least white noise (a
            shaking UAV's samples are windows of one: there the readings
            are regressed sample by sample, as before). With
            one unknown load the arm's own torque varies with the pose
            almost as the payload's does, so gain and mass trade off: expect
            a wide σ and no valid estimate unless several loads or poses far
            apart pin them.
        valid_mass_std: ``valid`` needs the mass's std below this [kg]: an
            identifiable but ill-conditioned mass is not one to fly with.
        timing: Weigh a moving sample by what its timing leaves uncertain
            (derived accelerations, a reading taken at its own moment:
            :func:`~estimator.payload_model.timing_variance`) on top of
            the white noise. Default
            True, for servo logs; False for accelerations and readings known
            at the sample's instant (analytic or simulated truth). Not with
            ``fit_calibration``, whose readings are held at their rest
            windows' means.
    """

    def __init__(
        self,
        arm: ArmModel,
        calibration: Mapping[str, ServoCalibration] | None = None,
        *,
        noise_std: float | Sequence[float] | None = None,
        com: Sequence[float] | None = None,
        com_bounds: Sequence[Sequence[float]] | None = None,
        max_mass: float = 5.0,
        loss: str = "l2",
        huber_delta: float = 1.345,
        fit_calibration: bool = False,
        valid_mass_std: float = 0.05,
        timing: bool = True,
    ) -> None:
        if loss not in ("l2", "huber"):
            raise ValueError(f"loss must be 'l2' or 'huber', got {loss!r}")
        if com is not None:
            if com_bounds is not None:
                raise ValueError("give com (known) or com_bounds (a box), not both")
            known = np.asarray(com, dtype=float)
            if known.shape != (3,) or not np.isfinite(known).all():
                raise ValueError(f"com must be 3 finite numbers [m], got {com!r}")
            com_bounds = np.column_stack([known, known])
        elif com_bounds is None:
            com_bounds = ((-0.15, 0.15),) * 3
        bounds = np.asarray(com_bounds, dtype=float)
        if bounds.shape != (3, 2) or not (bounds[:, 0] <= bounds[:, 1]).all():
            raise ValueError(
                f"com_bounds must be 3 (lo ≤ hi) pairs, got {com_bounds!r}"
            )
        if not valid_mass_std > 0:
            raise ValueError(f"valid_mass_std must be > 0, got {valid_mass_std!r}")
        if not max_mass > 0:
            raise ValueError(f"max_mass must be > 0, got {max_mass!r}")
        self.arm = arm
        self.calibrations = calibration_list(arm, calibration)
        measured = [cal.noise_std for cal in self.calibrations]
        if noise_std is None and None not in measured:
            noise_std = measured  # what the calibration measured
        self.noise_std = (
            None
            if noise_std is None
            else np.broadcast_to(np.asarray(noise_std, dtype=float), (arm.nq,)).copy()
        )
        if self.noise_std is not None and not (self.noise_std > 0).all():
            raise ValueError(f"noise_std must be > 0, got {noise_std!r}")
        self.com_bounds = bounds
        self.max_mass = float(max_mass)
        self.loss = loss
        self.huber_delta = float(huber_delta)
        self.fit_calibration = bool(fit_calibration)
        loaded = [c.load_friction for c in self.calibrations if c.load_friction]
        if self.fit_calibration and loaded:
            # the load-dependent term makes the reading a non-linear function
            # of the payload's torque: no linear gain to fit alongside
            reason = "fit_calibration takes no load-dependent friction"
            raise InvalidInput("calibration.load_friction", loaded[0], reason)
        self.valid_mass_std = float(valid_mass_std)
        self.timing = bool(timing)
        self._fixed = np.r_[False, bounds[:, 0] == bounds[:, 1]]
        self._solver = None

    def _within_limits(self, recording) -> np.ndarray:
        """Samples whose angles are within the URDF's joint limits; the others
        are left out (as saturated ones are) and a warning names how many,
        the first, and whether the angles look like degrees."""
        lo, hi = self.arm.lower_limits - 1e-6, self.arm.upper_limits + 1e-6
        inside = ((recording.q >= lo) & (recording.q <= hi)).all(axis=1)
        if not inside.all():
            k = int(np.flatnonzero(~inside)[0])
            hint = (
                " (they look like degrees: a recording holds radians)"
                if np.abs(recording.q).max() > 2 * np.pi
                else ""
            )
            warnings.warn(
                f"{int((~inside).sum())} samples have joint angles outside the "
                f"URDF's limits, left out: the first, sample {k}, "
                f"q = {recording.q[k].tolist()} rad{hint}",
                stacklevel=3,
            )
        return inside

    def _bounds(self):
        lo = [0.0, *self.com_bounds[:, 0]]
        hi = [self.max_mass, *self.com_bounds[:, 1]]
        if self.fit_calibration:
            lo += [0.05] * self.arm.nq + [-5.0] * self.arm.nq
            hi += [20.0] * self.arm.nq + [5.0] * self.arm.nq
        return np.array(lo), np.array(hi)

    # ------------------------------------------------------------------ fit
    def fit(self, recording: Recording) -> PayloadEstimate:
        """Estimate the payload from every usable sample of ``recording``.

        Saturated samples (a load at ±100 %: the torque is only bounded) and
        samples with angles outside the URDF's joint limits (warned of) are
        left out and counted in ``n_rejected``.

        Raises:
            ArmMismatch: The recording was made on an arm of other joints.
            BadShape: The recording has another number of joints.
            NotEnoughData: Fewer usable samples than parameters to fit.
        """
        check_arm(recording, self.arm)
        if recording.nq != self.arm.nq:
            raise BadShape(
                "q", recording.q.shape, f"(N, {self.arm.nq}) for {self.arm!r}"
            )
        usable = ~recording.saturated.any(axis=1) & self._within_limits(recording)
        n_params = 4 + (2 * self.arm.nq if self.fit_calibration else 0)
        needed = max(2, -(-n_params // self.arm.nq))
        if usable.sum() < needed:
            raise NotEnoughData(
                needed, int(usable.sum()), f"{int((~usable).sum())} saturated samples"
            )
        used = recording.select(usable)
        # friction holds each segment (the joints still) at one draw in its
        # band: a bias shared by its samples (least squares over segments)
        labels = friction_segments(used)
        data = regression_data(self.arm, used)
        cals = self.calibrations
        # the model held at rest (see hold_static_poses); the reading too
        # when it is a regressor (fit_calibration), whose jitter is then the
        # white noise: each window's mean stands for its samples (σ²/n)
        windows = rest_windows(used.q, used.v, labels)
        jitter = 0.0  # the readings' scatter within windows [reading units²]
        if self.fit_calibration:
            jitter = within_variance(self._signed_readings(data), windows)
        data = hold_static_poses(data, windows, readings=self.fit_calibration)
        held = held_variance(self.calibrations, data.side_unknown, labels, data.sliding)
        reading_cal = data.calibrated(cals)
        rows = None
        if self.fit_calibration:
            # residual = g∘(dir·reading − be·v) + o − d·term − τ_arm − Y π
            # with z = (π, g, o): the back-EMF in reading units (be = damping
            # / gain), so that it scales with the gain fitted
            rows = self._calibration_rows(data)
            design = np.concatenate([data.regressor, rows], axis=2)
            target = -data.direction_terms(cals) - data.arm_torque
        else:
            design, target = data.regressor, reading_cal - data.arm_torque

        # unknown noise: start from equal weights, then learn it from the
        # residuals; held readings (fit_calibration) have no scatter within a
        # rest window, where their noise is their jitter at the gain fitted
        def floor(x):  # a least white variance per joint [N²·m²]
            return x[4 : 4 + self.arm.nq] ** 2 * jitter if self.fit_calibration else 0.0

        learn = self.noise_std is None
        variance = np.ones(self.arm.nq) if learn else self.noise_std**2
        weights = np.ones_like(target)
        # (a fitted gain's readings are held at their rest windows' means,
        # which average their timing: none then)
        timed = self.timing and not self.fit_calibration
        dynamic = timing_variance(self.arm, used, data, reading_cal) if timed else 0.0

        def sure(weights, variance):
            return weights * variance / (variance + dynamic)

        starts = self._initial_guesses(data, reading_cal)
        for _ in range(3 if learn else 1):
            system = self._normal_equations(
                design, target, sure(weights, variance), variance, held, labels
            )
            fits = [self._solve(system, design, target, start) for start in starts]
            x, residual, _, status = min(fits, key=lambda fit: fit[2])
            starts = [x]
            if learn:
                variance = np.maximum(
                    white_variance(residual, target, labels, held), floor(x)
                )
        if self.loss == "huber":
            for _ in range(10):
                if learn:
                    # the outliers inflate the residuals' RMS: take a robust
                    # scale (the median absolute deviation) instead
                    within = residual - segment_means(residual, labels)
                    mad = 1.4826 * np.median(np.abs(within), axis=0)
                    variance = np.maximum(
                        mad**2, np.maximum(variance_floor(target), floor(x))
                    )
                scaled = np.abs(residual) / np.sqrt(variance + dynamic + held[labels])
                previous = weights
                weights = np.minimum(1.0, self.huber_delta / np.maximum(scaled, 1e-300))
                if np.abs(weights - previous).max() < 1e-6:  # reweighting converged
                    break
                system = self._normal_equations(
                    design, target, sure(weights, variance), variance, held, labels
                )
                x, residual, _, status = self._solve(system, design, target, x)
        noise = Noise(variance, held, sure(weights, variance), labels)
        # held readings repeat their window's mean: one residual per window
        rows_seen = (windows.max() + 1) * self.arm.nq if self.fit_calibration else None
        return self._estimate(x, status, data, residual, noise, usable, rows, rows_seen)

    def _calibration_bias(self, info, sens, noise, torque) -> np.ndarray:
        """What the calibration's own error does to the estimate: each
        joint's ``bias_std`` (:class:`ServoCalibration`, the calibration's
        cross-validated torque error) as a torque bias held over the whole
        recording, and its ``gain_std`` as the calibrated torque ``torque``
        (N, nq) [N·m] off by a factor held as well, pushed through the fit:
        Σ σ² d dᵀ with d the estimate's response to each such error on joint
        j. Noise averages out over samples; these do not, so they are what
        bound the σ of a long recording (a gain error's the more, the
        heavier the load)."""
        errors = []  # (joint, std, per-sample shape of the error)
        for j, cal in enumerate(self.calibrations):
            if cal.bias_std:
                errors.append((j, cal.bias_std, np.ones(len(torque))))
            if cal.gain_std and torque is not None:
                errors.append((j, cal.gain_std, torque[:, j]))
        extra = np.zeros((sens.shape[2], sens.shape[2]))
        if not errors:
            return extra
        inverse = np.linalg.pinv(info)
        for j, std, shape in errors:
            unit = np.zeros(sens.shape[:2])
            unit[:, j] = shape
            _, response = gls_normal_equations(sens, unit, *noise.gls_terms())
            d = inverse @ response
            extra += std**2 * np.outer(d, d)
        return extra

    def fit_segments(
        self, recording: Recording, *, transient: float = 1.0, **online
    ) -> list[tuple[float, float, PayloadEstimate]]:
        """Fit each stretch of one load separately: a recording in which the
        payload changes (a grasp, a release) is never one estimate.

        The changes are where the online estimator's change detector fires
        (:class:`~estimator.OnlineEstimator` with this fit's calibration and
        ``online`` options); each stretch between them, less ``transient``
        seconds on both sides of each change (the servos settling after it,
        and the samples the detector took to see it before), is fitted on
        its own.

        Returns:
            ``(t_start, t_stop, estimate)`` per stretch [s], in order (a
            stretch too short to fit is left out).
        """
        from ..online import OnlineEstimator

        check_arm(recording, self.arm)
        options = dict(online)
        options.setdefault("com", self._known_com())
        tracker = OnlineEstimator(
            self.arm,
            dict(zip(self.arm.joint_names, self.calibrations, strict=True)),
            noise_std=self.noise_std,
            **options,
        )
        changes = [
            float(recording.t[k])
            for k, e in enumerate(tracker.run(recording))
            if "change" in e.events
        ]
        edges = [float(recording.t[0]), *changes, float(recording.t[-1]) + 1e-9]
        out = []
        last = len(edges) - 2
        for k, (start, stop) in enumerate(itertools.pairwise(edges)):
            begin = start + (transient if k > 0 else 0.0)
            end = stop - (transient if k < last else 0.0)
            if end <= begin:
                continue
            part = recording.between(begin, end)
            try:
                out.append((begin, end, self.fit(part)))
            except NotEnoughData:
                continue
        return out

    def _known_com(self):
        fixed = self.com_bounds[:, 0] == self.com_bounds[:, 1]
        return tuple(self.com_bounds[:, 0]) if fixed.all() else None

    def _signed_readings(self, data) -> np.ndarray:
        """``dir·reading − be·v`` (N, nq) [reading units]: what the gain scales."""
        direction = np.array([cal.direction for cal in self.calibrations])
        back_emf = np.array([cal.damping / cal.gain for cal in self.calibrations])
        return data.reading * direction - back_emf * data.velocity

    def _calibration_rows(self, data) -> np.ndarray:
        """∂(residual)/∂(gain, offset) per sample: (N, nq, 2 nq)."""
        nq = self.arm.nq
        eye = np.broadcast_to(np.eye(nq), (len(data.reading), nq, nq))
        signed = self._signed_readings(data)
        return np.concatenate([-signed[:, :, None] * eye, -eye], axis=2)

    @staticmethod
    def _normal_equations(design, target, weights, variance, held, labels):
        """The GLS quadratic ``½ zᵀHz − gᵀz``, scaled to order one, as (H, g)."""
        hess, grad = gls_normal_equations(
            design, target, weights, variance, held, labels
        )
        # IPOPT's tolerances are absolute: bring the objective to order one.
        # With this scale it is ½ (RSS − RSS at π = 0) / (RSS at π = 0): from
        # 0 (explains nothing) down to −½ (explains everything).
        scale = np.sum(weights / (variance + held[labels]) * target**2)
        scale = 1.0 / (scale + 1e-300)
        return hess * scale, grad * scale

    def _initial_guesses(self, data, reading_cal) -> list[np.ndarray]:
        """Starts for the fit: the linear least-squares π, and c at the box centre.

        m = 0 is a stationary point of the fit (there c has no effect), which
        a start from a wild linear solution can slide into; the second start
        (mass alone, c in the middle of its box) does not.
        """
        y = (reading_cal - data.arm_torque).reshape(-1)
        first = data.regressor[:, :, :4].reshape(-1, 4)
        lo, hi = self.com_bounds[:, 0], self.com_bounds[:, 1]
        pi4, *_ = np.linalg.lstsq(first, y, rcond=None)
        mass = float(np.clip(pi4[0], 1e-3, self.max_mass))
        centre = self.com_bounds.mean(axis=1)
        column = first @ np.r_[1.0, centre]
        mass_alone = float(
            np.clip(column @ y / max(column @ column, 1e-300), 1e-3, self.max_mass)
        )
        starts = [[mass, *np.clip(pi4[1:] / mass, lo, hi)], [mass_alone, *centre]]
        if self.fit_calibration:
            extra = [cal.gain for cal in self.calibrations]
            extra += [cal.offset for cal in self.calibrations]
            starts = [s + extra for s in starts]
        return [np.array(s) for s in starts]

    def _solve(self, system, design, target, start):
        """One IPOPT solve from ``start``: (x, residual, cost, solver status)."""
        hess, grad = system
        if self._solver is None:
            self._solver = point_mass_solver(
                2 * self.arm.nq if self.fit_calibration else 0
            )
        x, status = solve_point_mass(self._solver, hess, grad, start, *self._bounds())
        z = np.concatenate([point_mass_parameters(x[:4]), x[4:]])
        residual = target - design @ z
        return x, residual, float(0.5 * z @ hess @ z - grad @ z), status

    def _estimate(
        self, x, status, data, residual, noise, usable, rows, independent=None
    ) -> PayloadEstimate:
        """The estimate at ``x``; ``independent``: how many of the residuals
        are independent (default all), for χ²'s degrees of freedom."""
        nq = self.arm.nq
        theta = x[:4]
        sens = data.sensitivity(theta)  # (N, nq, 4)
        if rows is not None:  # the calibration's columns, as fitted
            sens = np.concatenate([sens, rows], axis=2)
        fixed = np.zeros(sens.shape[2], dtype=bool)
        fixed[:4] = self._fixed
        sens[:, :, fixed] = 0.0  # known components carry no uncertainty
        sigma = np.sqrt(noise.variance + noise.held[noise.labels])
        whitened = (sens / sigma[:, :, None]).reshape(-1, sens.shape[2])
        mask_all, rank = identifiable_mask(whitened)
        if theta[0] <= 0.0:
            mask_all[1:4] = False  # no mass, no centre of mass
        mask = mask_all[:4] | fixed[:4]
        # the information of the generalised least squares, friction held per
        # segment included; marginal, not conditional: the pseudo-inverse over
        # every column the data touch, read off where they determine a value
        info, _ = gls_normal_equations(
            sens, np.zeros(sens.shape[:2]), *noise.gls_terms()
        )
        cov, cond = marginal_covariance(info)
        # a fit worse than its noise model says (χ²/dof > 1: a calibration
        # off, a friction band too narrow) widens its covariance accordingly
        independent = residual.size if independent is None else independent
        dof = max(independent - int(mask_all.sum()), 1)
        chi2 = gls_chi2(residual, *noise.gls_terms())
        # a gain fitted here (rows) carries its own error: no gain_std then
        torque = None if rows is not None else data.calibrated(self.calibrations)
        cov = cov * max(1.0, chi2 / dof)
        cov = cov + self._calibration_bias(info, sens, noise, torque)
        cov = mask_covariance(cov, mask_all, fixed)
        # an estimated value pinned at its box is no Gaussian estimate: its
        # covariance says nothing (m = 0, "no load", is an answer, though)
        lo, hi = self._bounds()
        pinned = ((x <= lo + 1e-9) | (x >= hi - 1e-9)) & ~fixed & mask_all
        pinned[0] &= x[0] > lo[0] + 1e-9
        converged = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        extras = {
            "solver_status": status,
            "chi2_per_dof": chi2 / dof,
            "rank": rank,
            "noise_std": np.sqrt(noise.variance),
            "at_bounds": np.flatnonzero(pinned),
        }
        if self.fit_calibration:
            extras["gain"] = x[4 : 4 + nq]
            extras["offset"] = x[4 + nq :]
            extras["calibration_covariance"] = cov[4:, 4:]
        usable_mass = mask[0] and cov[0, 0] <= self.valid_mass_std**2
        consistent = chi2 / dof <= 1.0 + CHI2_SIGMAS * np.sqrt(2.0 / dof)
        extras["consistent"] = bool(consistent)
        return PayloadEstimate.from_parameters(
            theta,
            cov[:4, :4],
            mask,
            valid=bool(converged and usable_mass and consistent and not pinned.any()),
            settled=bool(converged),
            residual_rms=float(np.sqrt(np.mean(residual**2))),
            condition_number=cond,
            n_samples=int(usable.sum()),
            n_rejected=int((~usable).sum()),
            extras=extras,
        )

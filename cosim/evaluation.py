"""Every estimator on the same simulated data: Table I's statistics per stage.

For each stage of a run: the paper's algorithm (its running average of 20
samples), skyscale's batch fit and skyscale's online estimator — both with a
servo calibration fitted on separate runs (other poses, other seeds) — and
the Cramér–Rao bound of that stage's samples. The statistics are taken over the
settled part of each stage (after ``skip`` seconds), as Table I does.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dynamics import ArmModel, Payload
from estimator import (
    BatchEstimator,
    CalibrationResult,
    OnlineEstimator,
    PaperEstimator,
    Recording,
    calibrate,
    cramer_rao_bound,
)

from .scenario import Scenario
from .scenarios import series_a
from .servo_model import ServoModel, paper_servos
from .simulation import simulate

#: Poses of the calibration runs [°]: none of the paper's evaluation poses.
CALIBRATION_POSES = ((30, 60), (60, 30), (20, 100), (70, -20))
#: Known masses of the calibration runs [kg].
CALIBRATION_MASSES = (0.1, 0.2, 0.3)
#: Settling tolerance: 5 % of the load, at least this [kg].
SETTLE_FLOOR = 0.005
#: Seconds at the start of each stage that the statistics leave out [s].
SKIP = 2.0
#: The batch fit's centre-of-mass box [m, tool frame] given the paper's
#: assumption (the object at the grasp point), and without it.
CENTRED_COM = ((0.0, 0.0),) * 3
FREE_COM = ((-0.15, 0.15),) * 3


@dataclass(frozen=True)
class StageResult:
    """One estimator on one stage of one run.

    Attributes:
        run: The run's name. stage: The stage's name.
        estimator: ``"paper"`` (running average of 20 samples), ``"batch"``
            or ``"online"``.
        truth: The payload in that stage [kg].
        mean: Mean estimate over the settled part [kg].
        error: ``mean − truth`` [kg]. rel_error: ``error / truth`` (NaN at 0).
        std_direct: Std of the per-sample value [kg] (paper: the direct mass;
            online: its estimate; batch: NaN).
        std_settled: Std of the smoothed value after settling [kg] (paper:
            its running average of 20 samples; online: its estimate; batch: NaN).
        settling_time: From the stage's start until the value stays within
            5 % (at least 5 g) of the truth [s]; NaN if it never does.
        reported_std: The estimator's own std [kg] (NaN for the paper's).
        crb_std: Cramér–Rao bound on the mass for this stage's samples [kg].
    """

    run: str
    stage: str
    estimator: str
    truth: float
    mean: float
    error: float
    rel_error: float
    std_direct: float
    std_settled: float
    settling_time: float
    reported_std: float
    crb_std: float


def measurement_noise(servos: Sequence[ServoModel]) -> np.ndarray:
    """Std of each joint's torque reading [N·m]: load noise and quantisation.

    In joint-torque units, i.e. after calibration (the servo's torque per
    register unit): ``k · sqrt(σ² + 1/12)``.
    """
    return np.array(
        [s.torque_per_duty * np.sqrt(s.load_noise**2 + 1 / 12) for s in servos]
    )


def calibration_runs(arm: ArmModel, servos, seed: int = 1000, stage_duration=5.0):
    """Simulated runs with known masses at the calibration poses, settled parts only."""
    runs = []
    for i, pose in enumerate(CALIBRATION_POSES):
        scenario = series_a(pose, CALIBRATION_MASSES, stage_duration=stage_duration)
        rec = simulate(scenario, arm, servos, seed=seed + i)
        runs.append(rec.select(settled(scenario, rec, skip=SKIP)))
    return runs


def fit_calibration(
    arm: ArmModel, servos=None, seed: int = 1000, runs=None
) -> CalibrationResult:
    """The servo calibration skyscale's estimators use in the evaluation.

    Fitted on :func:`calibration_runs` (``runs``: those, if already
    simulated with these servos and seed); each joint's back-EMF damping
    comes from its servo's datasheet (``calibrate(..., servos=...)``), as a
    user who knows which servos they bolted on would give it.
    """
    servos = paper_servos() if servos is None else servos
    runs = calibration_runs(arm, servos, seed) if runs is None else runs
    return calibrate(arm, runs, servos=[s.spec for s in servos])


def settled(scenario: Scenario, rec: Recording, skip: float, stage=None) -> np.ndarray:
    """Samples of ``rec`` at least ``skip`` [s] into their stage (N,) bool.

    ``stage``: that stage's only (its index in ``scenario.stages``).
    """
    stages = np.asarray(rec.truth["stage"], dtype=int)
    start = scenario.starts[stages]
    keep = rec.t >= start + skip
    return keep if stage is None else keep & (stages == stage)


def _settling_time(t, value, truth, t0, t1) -> float:
    tol = max(0.05 * truth, SETTLE_FLOOR)
    inside = (t >= t0) & (t < t1)
    bad = inside & ~(np.abs(value - truth) <= tol)
    if not inside.any():
        return float("nan")
    if not bad.any():
        return 0.0
    last_bad = t[np.flatnonzero(bad)[-1]]
    after = t[inside & (t > last_bad)]
    return float(after[0] - t0) if after.size else float("nan")


#: The online filter given the paper's assumption (object at the grasp
#: point): prior std of the mass 0.5 kg; the first moments m·c start at 0
#: with a 1e-4 kg·m (0.1 g·m) std.
CENTRED_TUNING = {"prior_std": (0.5, 1e-4, 1e-4, 1e-4)}


def estimate_runs(rec, arm, calibration, noise_std=None, centred: bool = True):
    """The paper's algorithm and skyscale's online estimator over ``rec``.

    Returns ``(PaperRun, list[PayloadEstimate])``; ``noise_std`` and
    ``centred`` as in :func:`evaluate`.
    """
    noise_std = calibration.noise_std if noise_std is None else noise_std
    tuning = CENTRED_TUNING if centred else {}
    online = OnlineEstimator(arm, calibration, noise_std=noise_std, **tuning)
    return PaperEstimator().run(rec), online.run(rec)


def evaluate(
    name: str,
    scenario: Scenario,
    rec: Recording,
    arm: ArmModel,
    calibration: CalibrationResult,
    noise_std=None,
    *,
    skip: float = SKIP,
    centred: bool = True,
    runs=None,
) -> list[StageResult]:
    """Table I's statistics of every estimator on every stage of ``rec``.

    Args:
        name: The run's name, for the table.
        scenario: The scenario ``rec`` was simulated from.
        rec: The simulated recording.
        arm: The arm model.
        calibration: Servo calibration for skyscale's estimators.
        noise_std: Torque noise per joint [N·m], for the online filter and
            the bound; default the jitter the calibration runs showed (an
            AX-18A's compliance controller hunts by a punch around its goal,
            far more than one register unit).
        skip: Seconds at the start of each stage left out of the statistics.
        centred: Give skyscale the paper's assumption that the object's
            centre of mass is at the grasp point (without it, POS(0, 90)
            cannot tell mass from offset along the link).
        runs: :func:`estimate_runs` of ``rec`` if already computed.
    """
    if noise_std is None:
        noise_std = calibration.noise_std
    com_bounds = CENTRED_COM if centred else FREE_COM
    if runs is None:
        runs = estimate_runs(rec, arm, calibration, noise_std, centred)
    paper, online = runs
    online_mass = np.array([e.mass for e in online])
    online_std = np.array([e.mass_std for e in online])
    batch = BatchEstimator(arm, calibration, com_bounds=com_bounds)
    results = []
    ends = np.r_[scenario.starts[1:], scenario.duration]
    for k, stage in enumerate(scenario.stages):
        sel = settled(scenario, rec, skip, k)
        truth = stage.payload_mass
        part = rec.select(sel)
        fit = batch.fit(part)
        bound = cramer_rao_bound(
            arm,
            part,
            noise_std,
            Payload(max(truth, 1e-3)),
            fixed=(False, centred, centred, centred),
        )
        crb = float(np.sqrt(bound[0, 0]))
        t0, t1 = scenario.starts[k], ends[k]
        common = dict(run=name, stage=stage.name, truth=truth, crb_std=crb)
        rows = [
            ("paper", paper.averages[20], paper.mass, np.nan),
            ("online", online_mass, online_mass, np.nanmedian(online_std[sel])),
        ]
        for label, smooth, direct, reported in rows:
            mean = float(np.nanmean(smooth[sel]))
            results.append(
                StageResult(
                    estimator=label,
                    mean=mean,
                    error=mean - truth,
                    rel_error=(mean - truth) / truth if truth > 0 else np.nan,
                    std_direct=float(np.nanstd(direct[sel])),
                    std_settled=float(np.nanstd(smooth[sel])),
                    settling_time=_settling_time(rec.t, smooth, truth, t0, t1),
                    reported_std=float(reported),
                    **common,
                )
            )
        results.append(
            StageResult(
                estimator="batch",
                mean=fit.mass,
                error=fit.mass - truth,
                rel_error=(fit.mass - truth) / truth if truth > 0 else np.nan,
                std_direct=np.nan,
                std_settled=np.nan,
                settling_time=np.nan,
                reported_std=fit.mass_std,
                **common,
            )
        )
    return results

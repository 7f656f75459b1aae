"""The simulator's speed and the estimators' accuracy on the paper's series.

    python benchmarks/bench_cosim.py [--runs 30]

Prints: the simulation's speed against real time (median over the paper's
six runs), the accuracy table of every estimator on every stage (what
``skyscale demo`` prints), the batch fit's error at POS(0, 90) given the
servos' exact calibration (what friction alone leaves), and, with the gears'
friction switched off, the batch fit's mass std over seeded runs divided by
the Cramér–Rao bound.

Targets (issue 4, 2-core machine): simulation ≥ 20× real time; skyscale's
mass error ≤ ⅓ of the paper algorithm's on every stage; online settling to
5 % within 0.2 s; frictionless batch std ≤ 1.2 × the bound (reads locked
to the servos' control loop, given the bound's noise model; also shown with
the noise learned from the residuals, and for reads at random phases).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace

import numpy as np

from cosim import Scenario, Stage, paper_series, paper_servos, simulate
from cosim.demo import run_demo
from cosim.evaluation import CENTRED_COM, SKIP, measurement_noise, settled
from dynamics import ArmModel, Payload
from estimator import BatchEstimator, cramer_rao_bound


def simulation_speed(arm) -> tuple[float, dict]:
    """Median simulated seconds per wall-clock second over the paper's runs.

    Returns it and the runs: name → (scenario, recording), seed i for run i
    as in the demo.
    """
    ratios, runs = [], {}
    for i, (name, scenario) in enumerate(paper_series().items()):
        t0 = time.perf_counter()
        runs[name] = scenario, simulate(scenario, arm, seed=i)
        ratios.append(
            (scenario.duration + scenario.settle) / (time.perf_counter() - t0)
        )
    return float(np.median(ratios)), runs


def frictionless_efficiency(arm, runs: int) -> dict[str, tuple[float, float]]:
    """Batch mass std / Cramér–Rao bound with frictionless servos, and the bound.

    Without friction the AX-18A hunts around its goal, a limit cycle at the
    control loop's rate that is the same in every run. Three fits:

    * reads locked to the loop (``read_jitter`` 0), so that the seeds change
      only the sensor noise (one register unit plus quantisation): the fit
      given the bound's noise model (the efficiency test proper), and the
      fit learning the noise from its residuals (which weights each joint by
      its whole jitter, hunting included), both against that bound;
    * reads at random phases of the loop (the default): the limit cycle is
      read as noise then, which the sensor-noise bound lacks, so the fit
      learning its noise is held against the bound for the noise it learned
      (median over the runs). Below 1 there: that white noise per joint
      overstates what the hunting does to the mass, so the σ the fit
      reports is conservative.

    Returns label → (ratio, the median bound [kg]).
    """
    poses = ((45, 45), (30, 60), (60, 10), (0, 90))
    stages = tuple(Stage(f"{p}", 3.0, p, 0.273) for p in poses)
    scenario = Scenario("frictionless", stages)
    out = {}
    for locked in (True, False):
        servos = tuple(s.without_friction() for s in paper_servos())
        if locked:
            servos = tuple(replace(s, read_jitter=0.0) for s in servos)
        # the servos' exact calibration, so that what is measured is the estimator
        cal = {
            name: s.exact_calibration()
            for name, s in zip(arm.joint_names, servos, strict=True)
        }
        noise = measurement_noise(servos)
        fits = {"bound's noise": noise} if locked else {}
        fits["noise learned"] = None
        masses = {label: [] for label in fits}
        learned, parts = [], []
        for seed in range(runs):
            rec = simulate(scenario, arm, servos, seed=seed)
            part = rec.select(settled(scenario, rec, 1.0))
            parts.append(part)
            for label, given in fits.items():
                estimate = BatchEstimator(arm, cal, noise_std=given).fit(part)
                masses[label].append(estimate.mass)
                if given is None:
                    learned.append(estimate.extras["noise_std"])
        # one bound per pass: the sensor noise, or the noise the fit learned
        given = noise if locked else np.median(learned, axis=0)
        bound = float(
            np.median(
                [
                    np.sqrt(cramer_rao_bound(arm, p, given, Payload(0.273))[0, 0])
                    for p in parts
                ]
            )
        )
        reads = "locked reads" if locked else "random-phase reads"
        for label, m in masses.items():
            out[f"{reads}, {label}"] = (float(np.std(m, ddof=1) / bound), bound)
    return out


def friction_floor(arm, scenario, rec) -> list[tuple[str, float]]:
    """Batch error per stage of ``rec`` (a run of ``scenario``) with exact calibrations.

    The servos' exact calibration (gain, offset, back-EMF; no direction
    term) and a 20 mN·m friction band, on each stage's settled part, the
    payload centred, as ``cosim.evaluation.evaluate`` fits it: on a still
    UAV what is left is what the servos' held friction and hunting put in
    the readings, which no calibration removes (on a moving one the model's
    errors in the motion too). ``rec`` simulated with the paper's servos.
    Returns (stage name, error [kg]) per stage.
    """
    servos = paper_servos()
    cal = {
        name: replace(s.exact_calibration(), friction=0.02)
        for name, s in zip(arm.joint_names, servos, strict=True)
    }
    batch = BatchEstimator(arm, cal, com_bounds=CENTRED_COM)
    out = []
    for k, stage in enumerate(scenario.stages):
        fit = batch.fit(rec.select(settled(scenario, rec, SKIP, k)))
        out.append((stage.name, fit.mass - stage.payload_mass))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30, help="frictionless runs")
    parser.add_argument("--skip-demo", action="store_true", help="no accuracy table")
    args = parser.parse_args()
    arm = ArmModel.from_urdf()
    speed, runs = simulation_speed(arm)
    print(f"simulation speed: median {speed:.1f}× real time")
    if not args.skip_demo:
        with tempfile.TemporaryDirectory() as tmp:
            run_demo(tmp, progress=lambda text: print(text) if "\n" in text else None)
    floor = ", ".join(
        f"{name} {err * 1000:+.1f} g"
        for name, err in friction_floor(arm, *runs["A0-90"])
    )
    print(f"A0-90 batch error with the servos' exact calibration: {floor}")
    for label, (ratio, bound) in frictionless_efficiency(arm, args.runs).items():
        print(
            f"frictionless batch mass std / Cramér–Rao bound over {args.runs} "
            f"runs, {label}: {ratio:.2f} (bound {bound * 1000:.2f} g)"
        )


if __name__ == "__main__":
    main()

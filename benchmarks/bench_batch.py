"""BatchEstimator: speed on 5,000 samples and efficiency against the Cramér–Rao bound.

    python benchmarks/bench_batch.py [--runs 200]

Prints the median wall time of ``BatchEstimator.fit`` on a 5,000-sample
recording of the paper's arm (five poses, Gaussian noise), split into the
model evaluation (Pinocchio, per sample) and the fit, and the ratio of the
batch's Monte Carlo standard deviation to the Cramér–Rao bound.

Targets (issue 3, 2-core machine): fit ≤ 0.5 s; std / bound ≤ 1.15.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dynamics import ArmModel, Payload
from estimator import BatchEstimator, Recording, cramer_rao_bound
from estimator.payload_model import regression_data

POSES = np.radians([(0, 90), (45, 45), (90, 0), (30, 60), (60, 10)])
SIGMA = 0.01  # [N·m]


def _recording(arm, payload, n, rng) -> Recording:
    q = np.repeat(POSES, n // len(POSES), axis=0)
    tau = np.array([arm.joint_torques(x, payload=payload) for x in q])
    tau += rng.normal(scale=SIGMA, size=tau.shape)
    return Recording(np.arange(len(q)) / 50.0, q, tau)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200, help="Monte Carlo runs")
    parser.add_argument("--repeats", type=int, default=7, help="timed fits")
    args = parser.parse_args()
    arm = ArmModel.from_urdf()
    payload = Payload(0.273, (0.01, 0.0, -0.015))
    rng = np.random.default_rng(0)
    big = _recording(arm, payload, 5000, rng)
    estimator = BatchEstimator(arm)
    estimator.fit(big)  # builds the solver once
    fit_times, model_times = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        regression_data(arm, big)
        model_times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        estimator.fit(big)
        fit_times.append(time.perf_counter() - t0)
    print(
        f"BatchEstimator.fit, {len(big)} samples: median {np.median(fit_times):.3f} s "
        f"(of which the model per sample {np.median(model_times):.3f} s)"
    )

    small = _recording(arm, payload, 100, rng)
    bound = cramer_rao_bound(arm, small, SIGMA, payload=payload)
    masses = []
    for _ in range(args.runs):
        noisy = Recording(
            small.t, small.q, small.tau + rng.normal(scale=SIGMA, size=small.tau.shape)
        )
        masses.append(estimator.fit(noisy).mass)
    ratio = np.std(masses, ddof=1) / np.sqrt(bound[0, 0])
    print(
        f"mass std / Cramér–Rao bound over {args.runs} runs of {len(small)} samples: "
        f"{ratio:.3f} (bound {np.sqrt(bound[0, 0]) * 1000:.2f} g)"
    )


if __name__ == "__main__":
    main()

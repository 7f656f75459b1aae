"""The closed loop's figures: altitude and tilt after a grasp, per feed-forward,
and the master's speed.

``python benchmarks/bench_closed_loop.py`` runs :func:`cosim.fmu.closed_loop.
run_closed_loop` (hover at POS(45, 45) under skyscale's UAV FMU, grasp 0.3 kg,
the calibration fitted as ``skyscale demo`` fits it) for seeds 0, 10 and 20
and prints, per feed-forward, the peak and RMS altitude error and the peak
tilt after the grasp, and the ratio of the estimate's peak altitude error to
the arm-only one (issue 11's target: ≤ 1/5). Then the master's speed: the
simulated time over the wall time (target ≥ 10× real time), median of three
runs at the 2 ms coupling step, beside the Drake servo simulation alone on
the same scenario (what bounds it). Coarser coupling steps are not offered:
at 10 ms the coupled loop oscillates at the read rate, and with the estimate
fed forward the UAV flipped (``--step 0.01`` shows it).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

from cosim.evaluation import fit_calibration
from cosim.fmu.closed_loop import MODES, grasp_scenario, run_closed_loop
from cosim.simulation import simulate
from dynamics import ArmModel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 10, 20])
    parser.add_argument("--no-speed", action="store_true", help="skip the speed runs")
    parser.add_argument(
        "--step", type=float, default=0.002, help="coupling step [s] (default 2 ms)"
    )
    args = parser.parse_args()
    calibration = fit_calibration(ArmModel.from_urdf())
    print(
        f"{'seed':>4} {'feed-forward':<12} {'alt peak':>9} {'alt rms':>8} "
        f"{'tilt peak':>9}   (mm, mm, °)"
    )
    for seed in args.seeds:
        runs = run_closed_loop(calibration=calibration, seed=seed, step=args.step)
        runs = {r.mode: r for r in runs}
        for mode in MODES:
            r = runs[mode]
            print(
                f"{seed:>4} {mode:<12} {r.altitude_peak * 1000:9.1f} "
                f"{r.altitude_rms * 1000:8.1f} {math.degrees(r.tilt_peak):9.2f}"
            )
        for mode in ("estimate", "valid"):
            ratio = runs[mode].altitude_peak / runs["arm"].altitude_peak
            print(f"{seed:>4} peak altitude, {mode} / arm: {ratio:.3f}  (target ≤ 0.2)")
    simulated = 2.0 + 3.0 + 5.0  # settle + hover + held [s]
    if args.no_speed:
        return
    alone = []
    for _ in range(3):
        started = time.perf_counter()
        simulate(grasp_scenario())
        alone.append(time.perf_counter() - started)
    print(
        f"Drake servo simulation alone: {simulated / statistics.median(alone):5.1f}× "
        "real time"
    )
    for mode in ("arm", "estimate"):
        walls = [
            run_closed_loop(calibration=calibration, modes=[mode], step=args.step)[
                0
            ].seconds
            for _ in range(3)
        ]
        print(
            f"master, coupling step {args.step * 1000:g} ms, {mode:<8}: "
            f"{simulated / statistics.median(walls):5.1f}× real time (target ≥ 10×)"
        )


if __name__ == "__main__":
    main()

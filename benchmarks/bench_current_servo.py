"""A current-sensing servo's bench, simulated (issue 12's second target).

``python benchmarks/bench_current_servo.py [--servo mx106] [--seed 0]``:
there is no held-out real bench of a current-sensing Dynamixel in the
repository, so this one stands in for its protocol. The simulator's MX-106
(firmware 2.0, Present Current, the BAM authors' M3 friction: Coulomb,
viscous and load-dependent) drives a 0.10 m pendulum
(``tests/data/pendulum.urdf``) through ten holds, each pose reached from
both sides, at eight loads: empty, then seven from 0.13 to 0.91 kg at the
tool frame. It is calibrated on the empty and the heaviest run
(``calibrate``, static holds, for both friction families) and weighs every
loaded run with the centre of mass known. Target: mean |error| ≤ 8 % over
the seven loads, no ``valid`` beyond 3σ. Prints each load's mass, error
and σ, and the mean.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cosim import Scenario, Stage, mx64, mx106, simulate, xl330
from dynamics import ArmModel
from estimator import BatchEstimator, calibrate

ROOT = Path(__file__).resolve().parents[1]
LOADS = (0.13, 0.26, 0.39, 0.52, 0.65, 0.78, 0.91)  # [kg]
#: Each pose reached from below and from above [deg].
POSES = (30, 60, 90, 60, 30, -30, -60, -90, -60, -30)
SERVOS = {"mx106": mx106, "mx64": mx64, "xl330": xl330}


def _run(arm, servo, mass: float, seed: int):
    stages = tuple(Stage(f"{a}°", 2.0, (float(a),), mass) for a in POSES)
    return simulate(Scenario(f"{mass} kg", stages), arm, [servo], seed=seed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--servo", choices=sorted(SERVOS), default="mx106")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    servo = SERVOS[args.servo]()
    # the rotor's inertia, reflected: part of what the servo moves (BAM's
    # armature, the simulator's rotor_inertia)
    arm = ArmModel.from_urdf(
        ROOT / "tests" / "data" / "pendulum.urdf",
        "mount",
        "tip",
        armature=[servo.rotor_inertia],
    )
    runs = {m: _run(arm, servo, m, args.seed + k) for k, m in enumerate((0.0, *LOADS))}
    train = [runs[0.0], runs[LOADS[-1]]]
    for friction in ("coulomb", "load"):
        result = calibrate(arm, train, [0.0, LOADS[-1]], friction=friction)
        cal = result.calibrations["joint1"]
        print(
            f"{servo.spec.name}, friction={friction!r}: gain {cal.gain:.3f}, "
            f"offset {cal.offset:+.4f} N·m, Coulomb {cal.coulomb:.4f} N·m, load "
            f"{cal.load_friction:.3f}, band ±{cal.friction:.4f} N·m"
        )
        errors, beyond = [], 0
        for mass in LOADS:
            fit = BatchEstimator(arm, result, com=(0.0, 0.0, 0.0)).fit(runs[mass])
            err, sigmas = (fit.mass - mass) / mass, abs(fit.mass - mass) / fit.mass_std
            errors.append(abs(err))
            beyond += fit.valid and sigmas > 3
            print(
                f"  {mass:.2f} kg: {fit.mass:.4f} ± {fit.mass_std:.4f} kg "
                f"({100 * err:+5.1f} %, {sigmas:4.1f} σ), valid {fit.valid}"
            )
        print(
            f"  mean |error| {100 * np.mean(errors):.1f} % (target ≤ 8 %); "
            f"valid beyond 3σ: {beyond} (target 0)"
        )


if __name__ == "__main__":
    main()

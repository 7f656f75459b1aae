"""What the static calibration fits besides gain and offset, and what the
batch fit makes of a moving sample (estimator.calibration, batch/estimator.py).

* the rest term of either sign (``ServoCalibration.hold``): a servo whose
  rotor coasts past its equilibrium reads low after a lift;
* the sliding friction, from the moves between the holds;
* no back-EMF taken twice off a current or PWM reading;
* a moving sample weighed by what its timing leaves uncertain, which is
  what lets a stiff, heavy-rotored servo's moves not drown its holds.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dynamics import ArmModel, Payload
from dynamics.servo import MX28, ServoCalibration
from estimator import BatchEstimator, Recording, calibrate
from estimator.calibration import _back_emf
from estimator.payload_model import acceleration_std
from estimator.segments import friction_side

URDF = Path(__file__).parent / "data" / "pendulum.urdf"
NOISE = 0.005  # [N·m]


@pytest.fixture(scope="module")
def pendulum():
    return ArmModel.from_urdf(URDF, "mount", "tip")


def _hold_runs(arm, cal, seed, loads=(0.0, 0.2, 0.4), poses=(-0.8, -0.3, 0.4, 0.9)):
    """Per load one run through the poses and back (each reached from both
    sides), 30 held samples each, readings made through ``cal``."""
    rng = np.random.default_rng(seed)
    runs = []
    for mass in loads:
        path = [*poses, *poses[-2::-1]]
        q = np.repeat(path, 30)[:, None]
        rec = Recording(t=np.arange(len(q)) * 0.02, q=q, tau=np.zeros_like(q))
        side, _ = friction_side(rec)
        tau = np.array([arm.joint_torques(x, payload=Payload(mass)) for x in q])
        tau += NOISE * rng.standard_normal(tau.shape)
        motor = tau + side * cal.rest_term
        reading = (motor - cal.offset) / (cal.gain * cal.direction)
        runs.append(replace(rec, tau=reading, truth={"mass": np.full(len(q), mass)}))
    return runs


@pytest.mark.parametrize("hold", [0.03, -0.03])
def test_the_rest_term_is_fitted_of_either_sign(pendulum, hold):
    true = ServoCalibration(gain=1.2, offset=0.01, direction=-1, hold=hold)
    (fit,) = calibrate(
        pendulum, _hold_runs(pendulum, true, seed=1)
    ).calibrations.values()
    # ~50 segment means of NOISE/√30 each: the terms to a few mN·m
    assert fit.rest_term == pytest.approx(hold, abs=0.003)
    assert fit.gain == pytest.approx(1.2, rel=0.01)
    assert fit.coulomb >= 0.0  # sliding friction never pushes a joint along
    # held: the band is the noise's, not the term's
    assert fit.friction < 3 * NOISE


def test_the_sliding_friction_comes_from_the_moves(pendulum):
    # holds, and a swing between them where the joint slides against 0.05
    # N·m of Coulomb friction: the holds fix gain and offset, the swing the
    # Coulomb term (the holds alone show none: reached one way only)
    true = ServoCalibration(gain=1.0, coulomb=0.05)
    t = np.arange(0, 4, 0.01)
    q = (0.6 * np.sin(2 * np.pi * 0.5 * t))[:, None]
    v = (0.6 * np.pi * np.cos(2 * np.pi * 0.5 * t))[:, None]
    a = (-0.6 * np.pi**2 * np.sin(2 * np.pi * 0.5 * t))[:, None]
    swing = Recording(t=t, q=q, tau=np.zeros_like(q), v=v, a=a)
    side, _ = friction_side(swing)
    rng = np.random.default_rng(2)
    runs = []
    for mass in (0.0, 0.3):
        states = zip(q, v, a, strict=True)
        tau = np.array(
            [pendulum.joint_torques(*x, payload=Payload(mass)) for x in states]
        )
        sliding = np.abs(v) > 0.1
        reading = tau + np.where(sliding, side * true.coulomb, 0.0)
        reading += NOISE * rng.standard_normal(reading.shape)
        runs.append(replace(swing, tau=reading, truth={"mass": np.full(len(t), mass)}))
    (fit,) = calibrate(pendulum, runs).calibrations.values()
    assert fit.coulomb == pytest.approx(true.coulomb, abs=0.005)


def test_no_back_emf_is_taken_twice_off_a_current_or_pwm_reading(pendulum):
    # decoded through the DC motor, Present Current and Present PWM hold the
    # back-EMF already; Present Load is the controller's duty, which does not
    assert _back_emf(pendulum, ["XL330"])[0] == 0.0
    assert _back_emf(pendulum, [MX28.name])[0] == pytest.approx(MX28.back_emf)


def test_the_mass_matrix_is_the_torque_per_acceleration():
    arm = ArmModel.from_urdf(armature=[0.004, 0.002])  # the paper's arm
    q, zero = np.array([0.3, 0.7]), np.zeros(2)
    columns = [
        arm.joint_torques(q, zero, unit) - arm.joint_torques(q, zero, zero)
        for unit in np.eye(2)
    ]
    np.testing.assert_allclose(arm.mass_matrix(q), np.array(columns).T, atol=1e-14)
    # a constant acceleration is sure; a jump by Δa leaves M·Δa/2
    rec = Recording(
        t=np.arange(3) * 0.02,
        q=np.tile(q, (3, 1)),
        tau=np.zeros((3, 2)),
        a=np.array([[1.0, 0.0], [1.0, 0.0], [3.0, 0.0]]),
    )
    std = acceleration_std(arm, rec)
    np.testing.assert_allclose(std[:2], 0.0)
    np.testing.assert_allclose(std[2], np.abs(arm.mass_matrix(q)[:, 0]) * 1.0)


@pytest.mark.slow  # eight simulated runs of 20 s
def test_a_heavy_rotored_current_servo_bench(pendulum):
    # the simulator's MX-106 (Present Current, BAM M3 friction, a rotor of
    # 0.025 kg·m² that coasts past its goal): calibrated on the empty and
    # the heaviest run, the others weighed with the centre of mass known.
    # Its moves slam the joint (160 rad/s² within one 20 ms read): weighed
    # as held samples they drowned the holds (errors of 50-170 %)
    from cosim import Scenario, Stage, mx106, simulate

    servo = mx106()
    arm = ArmModel.from_urdf(URDF, "mount", "tip", armature=[servo.rotor_inertia])
    poses = (30, 60, 90, 60, 30, -30, -60, -90, -60, -30)

    def run(mass, seed):
        stages = tuple(Stage(f"{p}", 2.0, (float(p),), mass) for p in poses)
        return simulate(Scenario("bench", stages), arm, [servo], seed=seed)

    result = calibrate(arm, [run(0.0, 0), run(0.91, 1)], [0.0, 0.91])
    (cal,) = result.calibrations.values()
    assert cal.rest_term < 0  # it coasts past: reads low after a lift
    errors = []
    for k, mass in enumerate((0.26, 0.52, 0.78)):
        fit = BatchEstimator(arm, result, com=(0, 0, 0)).fit(run(mass, 2 + k))
        errors.append(abs(fit.mass - mass) / mass)
        assert abs(fit.mass - mass) <= 3 * fit.mass_std  # honest σ
    assert np.mean(errors) <= 0.08  # issue 12's bench target


def test_a_gain_that_differs_between_poses_is_the_calibrations_gain_error(pendulum):
    # held out one pose at a time, the others' gain misses this pose's by
    # what the gain varies: a servo whose gain is 10 % higher at two of
    # four poses leaves a gain error of that order, one gain none
    same = ServoCalibration(gain=1.2, offset=0.01, direction=-1, hold=0.02)
    (fit,) = calibrate(
        pendulum, _hold_runs(pendulum, same, seed=3)
    ).calibrations.values()
    assert fit.gain_std < 0.01
    runs = []
    for seed, poses in ((4, (-0.8, -0.3)), (5, (0.4, 0.9))):
        gain = 1.2 if seed == 4 else 1.32
        servo = ServoCalibration(gain=gain, offset=0.01, direction=-1, hold=0.02)
        runs += _hold_runs(pendulum, servo, seed=seed, poses=poses)
    (fit,) = calibrate(pendulum, runs).calibrations.values()
    assert 0.02 < fit.gain_std < 0.2

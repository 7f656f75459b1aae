"""Load-dependent friction, the calibration's gain error, and real logs.

Readings made through a known calibration with load-dependent friction (the
BAM authors' M3 family: the motor supplies τ + d·(coulomb + L·|τ|)) on a
swinging one-joint arm: ``calibrate(friction="load")`` must find L again on
moving data and on static holds, the estimators must apply it, and the
calibration's held-out gain error must reach the batch fit's σ. Last, the
online change detector on a real XL330 log (tests/data/bam-xl330,
Apache-2.0), whose stuck gear sweeps its reading through the band at each
turning point.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from estimator_data import swing_recording

from dynamics import ArmModel, Payload
from dynamics.servo import ServoCalibration
from estimator import (
    BatchEstimator,
    OnlineEstimator,
    Recording,
    Undetermined,
    calibrate,
    read_log,
)
from estimator.segments import REST_SPEED, friction_side

DATA = Path(__file__).parent / "data"
TRUE = ServoCalibration(
    gain=0.8, offset=0.01, direction=-1, coulomb=0.02, damping=0.01, load_friction=0.25
)
NOISE = 0.01  # [N·m] on the joint torque


@pytest.fixture(scope="module")
def pendulum():
    return ArmModel.from_urdf(DATA / "pendulum.urdf", "mount", "tip")


def _readings(cal, tau, side, v):
    """What the servo reads for joint torques tau [N·m] (a sliding joint's
    friction with its Stribeck term; a held one's, sides 0, none)."""
    friction = np.where(np.abs(v) > REST_SPEED, cal.sliding_friction(v), cal.rest_term)
    motor = tau + side * (friction + cal.load_friction * np.abs(tau))
    return (motor + cal.damping * v - cal.offset) / (cal.gain * cal.direction)


def _swing(arm, mass, seed, cal=TRUE):
    rec = swing_recording(arm, mass, seed, NOISE)
    # the friction's side as the estimators see it: the velocity's sign
    # where the joint slides, its last motion's through each turning point
    side, _ = friction_side(rec)
    return replace(rec, tau=_readings(cal, rec.tau, side, rec.v))


def test_a_moving_calibration_finds_the_load_dependent_friction(pendulum):
    runs = [_swing(pendulum, m, seed=k) for k, m in enumerate((0.0, 0.2, 0.5))]
    result = calibrate(pendulum, runs, moving=True, friction="load")
    (cal,) = result.calibrations.values()
    # unbiased: the least-squares σ is ~1e-3 on each (NOISE over ~4,000
    # sliding samples and a torque spread of ~0.5 N·m)
    assert cal.direction == TRUE.direction
    assert cal.gain == pytest.approx(TRUE.gain, abs=0.01)
    assert cal.load_friction == pytest.approx(TRUE.load_friction, abs=0.01)
    assert cal.coulomb == pytest.approx(TRUE.coulomb, abs=0.003)
    assert cal.damping == pytest.approx(TRUE.damping, abs=0.003)
    # the same servo, one gain for all three runs: no gain error beyond noise
    assert cal.gain_std < 0.01
    # without the term the fit cannot take it out: the gain lands between
    # lifting's 1 + L and lowering's 1 − L and the residuals grow
    plain = calibrate(pendulum, runs, moving=True)
    assert plain.calibrations["joint1"].load_friction == 0.0
    assert plain.noise_std[0] > 2 * NOISE


def test_the_estimators_apply_the_load_dependent_friction(pendulum):
    runs = [_swing(pendulum, m, seed=10 + k) for k, m in enumerate((0.0, 0.2, 0.5))]
    result = calibrate(pendulum, runs, moving=True, friction="load")
    weighed = _swing(pendulum, 0.3, seed=20)
    batch = BatchEstimator(pendulum, result, com=(0, 0, 0)).fit(weighed)
    assert abs(batch.mass - 0.3) <= 3 * batch.mass_std
    assert batch.mass_std < 0.01
    online = OnlineEstimator(pendulum, result, com=(0, 0, 0)).run(weighed)
    # the same model sample by sample: ends where the batch fit is, and a
    # friction that flips at every swing raises no change
    assert online[-1].mass == pytest.approx(batch.mass, rel=0.02)
    assert not any("change" in e.events for e in online)
    # a gain fitted alongside has no linear form with this friction
    with pytest.raises(ValueError, match="load_friction"):
        BatchEstimator(pendulum, result, fit_calibration=True)


def _holds(arm, cal, seed, loads=(0.0, 0.15, 0.3, 0.45), n=40):
    """Static holds at five poses, each reached from both sides, per load."""
    rng = np.random.default_rng(seed)
    recs = []
    for mass in loads:
        for side in (1.0, -1.0):
            for angle in (-0.9, -0.45, 0.3, 0.6, 1.0):
                q = np.full((n, 1), angle)
                zeros = np.zeros((n, 1))
                tau = np.array([arm.joint_torques(q[0], payload=Payload(mass))] * n)
                tau += NOISE * rng.standard_normal(tau.shape)
                # the side the gear's friction acts on: the last motion's
                last = np.full((n, 1), side)
                reading = _readings(cal, tau, last, zeros)
                # the run reaches the pose moving in `side`: its first
                # sample, a step before it, says so (no motion seen yet there:
                # no friction side, read as its torque alone)
                before = np.array([angle - side * 0.05])
                first = np.array([arm.joint_torques(before, payload=Payload(mass))])
                first = _readings(cal, first, np.zeros((1, 1)), np.zeros((1, 1)))
                q_path = np.vstack([before[None], q])
                reading = np.vstack([first, reading])
                recs.append(
                    Recording(
                        t=np.arange(n + 1) * 0.02,
                        q=q_path,
                        tau=reading,
                        v=np.zeros((n + 1, 1)),
                        a=np.zeros((n + 1, 1)),
                        truth={"mass": np.full(n + 1, mass)},
                    )
                )
    return recs


def test_a_static_calibration_finds_the_load_dependent_friction(pendulum):
    cal = ServoCalibration(gain=0.8, offset=0.01, direction=-1, coulomb=0.02)
    cal = ServoCalibration(**{**cal.to_dict(), "load_friction": 0.2})
    runs = _holds(pendulum, cal, seed=3)
    (fit,) = calibrate(pendulum, runs, friction="load").calibrations.values()
    assert fit.gain == pytest.approx(cal.gain, abs=0.01)
    assert fit.load_friction == pytest.approx(cal.load_friction, abs=0.02)
    assert fit.coulomb == pytest.approx(cal.coulomb, abs=0.005)
    # the default family leaves it in the band, several times wider
    (plain,) = calibrate(pendulum, runs).calibrations.values()
    assert plain.load_friction == 0.0 and plain.friction > 3 * fit.friction


def test_unknown_families_and_unphysical_fits_are_refused(pendulum):
    runs = [_swing(pendulum, m, seed=k) for k, m in enumerate((0.0, 0.5))]
    with pytest.raises(ValueError, match=r"friction.*coulomb, stribeck, load"):
        calibrate(pendulum, runs, moving=True, friction="directional")
    # friction that outgrows the torque it carries (L = 1.5) has no
    # physical calibration: refused, not returned
    rec = _swing(pendulum, 0.5, seed=5, cal=ServoCalibration())
    side, _ = friction_side(rec)
    tau = rec.tau * (1.0 + 1.5 * side * np.sign(rec.tau))
    with pytest.raises(Undetermined, match="load_friction"):
        calibrate(pendulum, [replace(rec, tau=tau)], moving=True, friction="load")


def test_a_gain_that_differs_between_runs_reaches_the_batch_sigma(pendulum):
    # three calibration runs whose servo's gain differs by ±5 % (a gear
    # warming up, a supply that sags): held out one at a time, each is
    # off by that much, and the batch fit's σ on a fourth must say so
    gains = (0.76, 0.8, 0.84)
    servos = [ServoCalibration(**{**TRUE.to_dict(), "gain": g}) for g in gains]
    runs = [
        _swing(pendulum, m, seed=30 + k, cal=servo)
        for k, (m, servo) in enumerate(zip((0.0, 0.25, 0.5), servos, strict=True))
    ]
    result = calibrate(pendulum, runs, moving=True, friction="load")
    cal = result.calibrations["joint1"]
    # each run held out is fitted on the other two: off by ~|g − mean|/g
    assert 0.02 < cal.gain_std < 0.1
    weighed = _swing(pendulum, 0.3, seed=40)
    fit = BatchEstimator(pendulum, result, com=(0, 0, 0)).fit(weighed)
    blind = {"joint1": ServoCalibration(**{**cal.to_dict(), "gain_std": None})}
    narrow = BatchEstimator(pendulum, blind, com=(0, 0, 0)).fit(weighed)
    assert fit.mass == pytest.approx(narrow.mass, abs=1e-9)  # σ only
    # the held gain error scales the whole calibrated torque: at least its
    # share of the payload's 0.3 kg, beyond the noise's σ
    assert fit.mass_std >= 0.5 * cal.gain_std * 0.3
    assert fit.mass_std > 3 * narrow.mass_std


BAM_COLUMNS = {"t": "timestamp", "q": "position", "v": "speed", "pwm": "load"}
BAM_COLUMNS["voltage"] = "input_volts"


def test_a_real_swing_raises_no_change_event():
    # the BAM XL330 bench, calibrated on its lift_and_drop run, weighed
    # online on its sin_sin run: the load (0.49 kg) never changes, the
    # friction flips at every turning point and the stuck gear sweeps its
    # reading through the band while the goal moves on
    arm = ArmModel.from_urdf(
        DATA / "pendulum.urdf", "mount", "tip", armature=[0.0018141672784458866]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the bench's 7.3 V is above the rating
        runs = [
            read_log(DATA / "bam-xl330" / name, ["XL330"], BAM_COLUMNS, cutoff=8.0)
            for name in ("lift_and_drop_kp100.json", "sin_sin_kp100.json")
        ]
    runs = [r.select(np.abs(r.tau[:, 0]) > 0) for r in runs]  # torque enabled
    result = calibrate(arm, runs[:1], [0.49], moving=True, friction="load")
    online = OnlineEstimator(arm, result, com=(0, 0, 0)).run(runs[1])
    assert [e.t for e in online if "change" in e.events] == []
    assert np.isfinite(online[-1].mass)


def test_skyscale_calibrate_fits_the_load_dependent_friction_of_a_log(tmp_path, capsys):
    import json

    from cosim.cli import main
    from dynamics.servo import load_calibration

    columns = tmp_path / "columns.yaml"
    columns.write_text(
        "columns: {t: timestamp, q: position, v: speed, pwm: load, "
        "voltage: input_volts}\ncutoff: 8.0\n"
    )
    log = str(DATA / "bam-xl330" / "sin_sin_kp100.json")
    arm = ["--urdf", str(DATA / "pendulum.urdf"), "--mount", "mount", "--tool", "tip"]
    reader = ["--servos", "xl330", "--columns", str(columns)]
    cal = tmp_path / "cal.json"
    argv = ["calibrate", log, *arm, *reader, "--masses", "0.49", "--moving"]
    with pytest.warns(UserWarning, match="supply"):  # 7.3 V, above the rating
        assert main([*argv, "--friction", "load", "-o", str(cal)]) == 0
    (fitted,) = load_calibration(cal).values()
    assert 0.0 < fitted.load_friction < 1.0 and fitted.gain_std is None  # one run
    # the fit weighs the load it was calibrated on (in sample: the plumbing)
    fit = ["fit", log, *arm, *reader, "--calibration", str(cal), "--com", "0,0,0"]
    capsys.readouterr()
    with pytest.warns(UserWarning, match="supply"):
        assert main([*fit, "--json"]) in (0, 1)
    mass = json.loads(capsys.readouterr().out)["mass_kg"]
    assert mass == pytest.approx(0.49, rel=0.05)
    with pytest.raises(SystemExit) as exit_info:  # argparse names the choices
        main([*argv, "--friction", "directional", "-o", str(cal)])
    assert exit_info.value.code == 2


def test_a_moving_calibration_finds_the_stribeck_friction(pendulum):
    # the BAM authors' M2: friction higher as the joint slows, 0.03 N·m more
    # at rest falling to 1/e at 0.5 rad/s; the swing's speeds span it
    true = ServoCalibration(
        gain=0.8,
        offset=0.01,
        direction=-1,
        coulomb=0.02,
        damping=0.01,
        stribeck=0.03,
        stribeck_speed=0.5,
        stribeck_exponent=2.0,
    )
    runs = [
        _swing(pendulum, m, seed=k, cal=true) for k, m in enumerate((0.0, 0.2, 0.5))
    ]
    result = calibrate(pendulum, runs, moving=True, friction="stribeck")
    (cal,) = result.calibrations.values()
    # the grid holds the true shape: found, and the terms to a few mN·m
    assert (cal.stribeck_speed, cal.stribeck_exponent) == pytest.approx((0.5, 2.0))
    assert cal.stribeck == pytest.approx(0.03, abs=0.004)
    assert cal.coulomb == pytest.approx(0.02, abs=0.003)
    # Coulomb alone leaves it in the residuals
    plain = calibrate(pendulum, runs, moving=True)
    assert plain.noise_std[0] > result.noise_std[0] * 1.05
    # the estimators apply it: the online filter ends where the batch fit is
    weighed = _swing(pendulum, 0.3, seed=20, cal=true)
    batch = BatchEstimator(pendulum, result, com=(0, 0, 0)).fit(weighed)
    assert abs(batch.mass - 0.3) <= 3 * batch.mass_std
    online = OnlineEstimator(pendulum, result, com=(0, 0, 0)).run(weighed)
    assert online[-1].mass == pytest.approx(batch.mass, rel=0.02)

"""calibrate(): the paper's correction factors, an offset and a friction band."""

from __future__ import annotations

import numpy as np
import pytest
from estimator_data import static_recording

from dynamics import ArmModel, Payload, ServoCalibration
from estimator import (
    BatchEstimator,
    CalibrationResult,
    NotEnoughData,
    Recording,
    calibrate,
)

# what the servos do to the true torque: the paper's factors 2.4 and 1.65,
# an offset, a Coulomb band, and a reading that counts the other way
TRUE = [
    ServoCalibration(gain=2.4, offset=0.03, friction=0.02, direction=-1),
    ServoCalibration(gain=1.65, offset=-0.01, friction=0.01, direction=-1),
]
POSES = [(0, 90), (45, 45), (90, 0), (30, 60), (60, -20)]
MASSES = [0.0, 0.138, 0.273, 0.360]


@pytest.fixture(scope="module")
def arm(paper_arm) -> ArmModel:
    return paper_arm  # the session's (conftest), under this module's name


def _servo_run(arm, mass, rng, poses=POSES, samples=100, noise=1e-4) -> Recording:
    clean = static_recording(arm, poses, Payload(mass), samples_per_pose=samples)
    band = np.array([cal.friction for cal in TRUE])
    # friction holds each pose somewhere in its band, a new draw at each pose
    segment = np.repeat(np.arange(len(poses)), samples)
    stuck = rng.uniform(-1.0, 1.0, size=(len(poses), arm.nq))[segment] * band
    reading = np.column_stack(
        [TRUE[j].invert(clean.tau[:, j] - stuck[:, j]) for j in range(arm.nq)]
    )
    reading += rng.normal(scale=noise, size=reading.shape)
    return Recording(clean.t, clean.q, reading, truth=clean.truth)


@pytest.fixture(scope="module")
def result(arm) -> CalibrationResult:
    rng = np.random.default_rng(6)
    return calibrate(arm, [_servo_run(arm, m, rng) for m in MASSES])


def test_gain_offset_direction_and_friction_are_recovered(arm, result):
    # 20 segments (5 poses × 4 loads), each held at a uniform draw in ±F.
    # Over 40 seeds of this fixture the fit's spread (sd) per joint is: gain
    # 1.1 % / 0.94 %, offset 4.9 / 2.9 mN·m, friction band 0.09 F / 0.11 F
    # (the 99th percentile of 20 residuals ≈ their maximum, |U| plus the
    # gain's and offset's own error); the tolerances are 4 sd
    gain_rel, offset_abs, band_sd = (0.045, 0.038), (0.020, 0.012), (0.09, 0.11)
    for j, (name, true) in enumerate(zip(arm.joint_names, TRUE, strict=True)):
        fit = result.calibrations[name]
        assert fit.direction == true.direction
        assert fit.gain == pytest.approx(true.gain, rel=gain_rel[j])
        assert fit.offset == pytest.approx(true.offset, abs=offset_abs[j])
        assert fit.friction == pytest.approx(true.friction, rel=4 * band_sd[j])
    # the jitter within a segment is the sample noise, in joint torque
    np.testing.assert_allclose(result.noise_std, 1e-4 * np.array([2.4, 1.65]), rtol=0.1)


def test_cross_validation_error_is_about_the_friction_spread(result):
    assert result.n_poses == len(POSES)
    # what is left at an unseen pose is the stuck friction, uniform in ±F:
    # its RMS is F/√3; a refit of up to 3 parameters (gain, offset, a Coulomb
    # term) on the other 16 segments adds its own error to the held-out ones.
    # Over 40 seeds the ratio is 1.09 ± 0.16 / 1.11 ± 0.14 (mean ± sd, per
    # joint): the bounds are 4 sd about 1.1
    spread = np.array([cal.friction for cal in TRUE]) / np.sqrt(3)
    ratio = result.cv_rms / spread
    assert (ratio > 1.1 - 4 * 0.16).all() and (ratio < 1.1 + 4 * 0.16).all()
    # a held-out pose's own error is not fitted away: over those 40 seeds the
    # cross-validated RMS is at least 1.045 × the in-sample one
    assert (result.cv_rms > 1.02 * result.residual_rms).all()


def test_estimators_accept_the_result_and_its_file(arm, result, tmp_path):
    rng = np.random.default_rng(7)
    run = _servo_run(arm, 0.2, rng, poses=[(45, 45), (30, 20), (60, 10)], samples=50)
    direct = BatchEstimator(arm, result).fit(run)
    result.save(tmp_path / "cal.json")
    from_file = BatchEstimator(arm, CalibrationResult.load(tmp_path / "cal.json")).fit(
        run
    )
    assert direct.mass == pytest.approx(from_file.mass, rel=1e-12)
    # friction is a bias up to ±F held per pose: the std says how far off
    # (over 40 seeds at most 2.85 of its std; 4 allows for a rare draw)
    assert abs(direct.mass - 0.2) < 4 * direct.mass_std
    # without calibration (the paper's problem) the readings are 2.4× and
    # 1.65× too small and read backwards: the model does not fit (χ²/dof is
    # 3–4 × 10⁶ over 15 seeds), and the std widens with it, to 2.2–7.6 × the
    # calibrated one over those seeds
    uncalibrated = BatchEstimator(arm).fit(run)
    assert uncalibrated.extras["chi2_per_dof"] > 1e5
    assert uncalibrated.mass_std > 1.5 * direct.mass_std


def test_per_sample_masses_and_payload_objects(arm):
    rng = np.random.default_rng(8)
    runs = [_servo_run(arm, m, rng, samples=20) for m in (0.0, 0.273)]
    by_truth = calibrate(arm, runs)
    by_value = calibrate(arm, runs, payloads=[0.0, Payload(0.273)])
    by_array = calibrate(arm, runs, payloads=[np.zeros(len(runs[0])), 0.273])
    for other in (by_value, by_array):
        for name in arm.joint_names:
            assert other.calibrations[name] == by_truth.calibrations[name]


def test_bad_calibration_input(arm):
    rng = np.random.default_rng(9)
    run = _servo_run(arm, 0.1, rng, samples=5)
    with pytest.raises(NotEnoughData):
        calibrate(arm, [])
    with pytest.raises(ValueError, match="2 payloads for 1"):
        calibrate(arm, [run], payloads=[0.1, 0.2])
    with pytest.raises(ValueError, match="≥ 0"):
        calibrate(arm, [run], payloads=[-0.1])
    no_truth = Recording(run.t, run.q, run.tau)
    with pytest.raises(ValueError, match="truth"):
        calibrate(arm, [no_truth])


def test_coulomb_term_is_found_when_segments_are_reached_both_ways(arm):
    # a servo lifted into a pose reads high by F_c, one sagged into it low
    rng = np.random.default_rng(21)
    true = ServoCalibration(gain=2.0, offset=0.01, direction=-1, coulomb=0.025)
    runs = []
    for mass in MASSES:
        clean = static_recording(arm, POSES, Payload(mass), samples_per_pose=30)
        motion = np.where(rng.random((len(POSES), arm.nq)) < 0.5, 1.0, -1.0)
        motion = np.repeat(motion, 30, axis=0)
        reading = np.column_stack(
            [
                true.invert(clean.tau[:, j] + motion[:, j] * true.coulomb)
                for j in range(2)
            ]
        )
        reading += rng.normal(scale=1e-4, size=reading.shape)
        runs.append(
            Recording(clean.t, clean.q, reading, truth=clean.truth, last_motion=motion)
        )
    result = calibrate(arm, runs)
    for name in arm.joint_names:
        fit = result.calibrations[name]
        # only the 0.1 mN·m reading noise (× gain 2) is left to err by: over
        # 20 seeds the Coulomb term is within 0.09 %, the gain 1e-4, the
        # band 0.1 mN·m; the tolerances are about 5 × those
        assert fit.coulomb == pytest.approx(0.025, rel=5e-3)
        assert fit.gain == pytest.approx(2.0, rel=5e-4)
        assert fit.friction < 5e-4


def test_the_calibration_carries_its_noise_to_both_estimators(tmp_path):
    # issue 13: an estimator built from a calibration file used 0.01 N·m
    from pathlib import Path

    from dynamics import ArmModel, Payload
    from dynamics.servo import ServoCalibration, load_calibration, save_calibration
    from estimator import BatchEstimator, OnlineEstimator, Recording

    arm = ArmModel.from_urdf(
        Path(__file__).parent / "data" / "pendulum.urdf", "mount", "tip"
    )
    path = tmp_path / "cal.json"
    save_calibration(path, {"joint1": ServoCalibration(noise_std=0.003)})
    cal = load_calibration(path)
    assert cal["joint1"].noise_std == 0.003
    online = OnlineEstimator(arm, cal, com=(0, 0, 0))
    from estimator.online.layout import param_layout

    # the step's parameters hold the σ per joint
    assert online._params[param_layout(1).noise_std] == pytest.approx(0.003)
    assert BatchEstimator(arm, cal).noise_std.tolist() == [0.003]
    # given explicitly, the caller's wins; no calibration noise: the default
    assert BatchEstimator(arm, cal, noise_std=0.02).noise_std.tolist() == [0.02]
    assert BatchEstimator(arm).noise_std is None  # learnt from the residuals
    t = np.arange(50) * 0.02
    q = (0.5 * np.sin(t))[:, None]
    tau = np.array([arm.joint_torques(qk, payload=Payload(0.1)) for qk in q])
    assert online.run(Recording(t=t, q=q, tau=tau))[-1].mass == pytest.approx(
        0.1, rel=0.05
    )


@pytest.mark.slow  # three simulated runs
def test_calibrate_cuts_the_transients_after_each_load_change():
    # issue 13: uncut, the servos catching each new load widened the band
    # from 0.009 to 0.128 N·m; cut by hand (2 s) or by calibrate itself alike
    from cosim import Scenario, Stage, simulate
    from dynamics import ArmModel
    from estimator import calibrate

    arm = ArmModel.from_urdf()
    runs = []
    for i, pose in enumerate([(0, 90), (90, 0), (45, 45)]):
        stages = tuple(
            Stage(f"{m} kg", 4.0, pose, payload_mass=m) for m in (0.0, 0.138, 0.36)
        )
        runs.append(simulate(Scenario(f"cal{i}", stages), arm, seed=100 + i))
    servos = ["MX-28", "AX-18A"]
    uncut = calibrate(arm, runs, servos=servos, transient=0.0)
    cut = calibrate(arm, runs, servos=servos)  # the default: 1 s
    by_hand = calibrate(arm, runs, servos=servos, transient=2.0)
    for joint in arm.joint_names:
        band = cut.calibrations[joint].friction
        assert uncut.calibrations[joint].friction > 2 * band
        assert band == pytest.approx(by_hand.calibrations[joint].friction, rel=0.3)
    with pytest.raises(ValueError, match="transient"):
        calibrate(arm, runs, transient=-1.0)


def test_the_calibrations_own_error_widens_the_batch_sigma(arm, result):
    # calibrate's held-out error beyond its in-sample one travels as bias_std,
    # and the batch fit's σ takes it in (a bias that does not average out)
    from dataclasses import replace

    rng = np.random.default_rng(11)
    run = _servo_run(arm, 0.2, rng, poses=[(45, 45), (30, 20), (60, 10)], samples=50)
    cals = {k: replace(c, bias_std=None) for k, c in result.calibrations.items()}
    without = BatchEstimator(arm, cals).fit(run)
    biased = {k: replace(c, bias_std=0.02) for k, c in cals.items()}
    with_bias = BatchEstimator(arm, biased).fit(run)
    assert with_bias.mass == pytest.approx(without.mass, rel=1e-9)  # σ only
    assert with_bias.mass_std > without.mass_std
    # a 0.02 N·m bias at a ~0.15 m lever of 9.81 m/s²: some 10 g of mass
    assert with_bias.mass_std > 0.005
    # calibrate's own figure: what the held-out error exceeds the in-sample by
    own = np.sqrt(np.maximum(result.cv_rms**2 - result.residual_rms**2, 0.0))
    got = [c.bias_std for c in result.calibrations.values()]
    np.testing.assert_allclose(got, own)

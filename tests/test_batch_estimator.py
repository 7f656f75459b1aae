"""BatchEstimator and the Cramér–Rao bound: recovery, identifiability, efficiency."""

from __future__ import annotations

import numpy as np
import pytest
from estimator_data import static_recording

from dynamics import ArmModel, Payload
from estimator import (
    BatchEstimator,
    NotEnoughData,
    Recording,
    cramer_rao_bound,
)

POSES = [(45, 45), (30, 60), (60, 10), (0, 90)]


@pytest.fixture(scope="module")
def arm(paper_arm) -> ArmModel:
    return paper_arm  # the session's (conftest), under this module's name


@pytest.mark.parametrize(
    "payload",
    [
        Payload(0.2, (0.01, 0.0, -0.02)),
        Payload(0.0363),
        Payload(0.36, (-0.02, 0, 0.03)),
    ],
)
def test_noise_free_data_are_recovered_exactly(arm, payload):
    est = BatchEstimator(arm, noise_std=0.01).fit(static_recording(arm, POSES, payload))
    assert est.valid and est.settled
    assert est.mass == pytest.approx(payload.mass, rel=1e-8)
    np.testing.assert_allclose(est.com[[0, 2]], payload.com[[0, 2]], rtol=0, atol=1e-8)
    # along the joint axes the offset never shows in these torques
    assert np.isnan(est.com[1]) and not est.identifiable[2]
    assert est.residual_rms < 1e-10


def test_recovery_on_a_moving_base_and_arm(arm):
    # the general model: every sample with its own motion (noise free)
    rng = np.random.default_rng(4)
    payload = Payload(0.25, (0.015, 0.0, -0.01))
    n = 60
    q = rng.uniform(-1.0, 1.0, size=(n, 2))
    v, a = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    from model_cases import random_base

    bases = [random_base(rng) for _ in range(n)]
    tau = np.array(
        [arm.joint_torques(q[k], v[k], a[k], bases[k], payload) for k in range(n)]
    )
    rec = Recording(
        np.arange(n) * 0.02,
        q,
        tau,
        v=v,
        a=a,
        base=np.array([b.as_vector() for b in bases]),
    )
    est = BatchEstimator(arm, noise_std=0.01).fit(rec)
    assert est.mass == pytest.approx(0.25, rel=1e-8)
    # rotation about other axes than the joints' makes cy visible too
    assert est.identifiable.all()
    np.testing.assert_allclose(est.com, payload.com, rtol=0, atol=1e-8)


@pytest.mark.parametrize(
    "poses,expected",
    [
        ([(0, 0)], [False, False, False, False]),  # straight down: no torque at all
        ([(30, 20)], [True, False, False, False]),  # one pose: m, one combination
        ([(30, 20), (30, 60)], [True, True, False, True]),  # two values of α + β
        (POSES, [True, True, False, True]),  # the joint-axis offset: never
    ],
)
def test_identifiability_on_the_paper_arm(arm, poses, expected):
    payload = Payload(0.273, (0.01, 0.0, -0.01))
    est = BatchEstimator(arm, noise_std=0.01).fit(static_recording(arm, poses, payload))
    np.testing.assert_array_equal(est.identifiable, expected)
    values = np.r_[est.mass, est.com]
    assert np.isnan(values[~est.identifiable]).all()
    assert np.isfinite(values[est.identifiable]).all()
    assert np.isnan(est.covariance[~est.identifiable]).all()


def test_no_load_gives_no_centre_of_mass(arm):
    est = BatchEstimator(arm, noise_std=0.01).fit(static_recording(arm, POSES, None))
    assert est.mass == pytest.approx(0.0, abs=1e-9)
    assert not est.identifiable[1:].any()


@pytest.mark.slow
def test_monte_carlo_matches_the_cramer_rao_bound(arm):
    """≥ 200 seeded runs: unbiased, efficient, and honest about its spread."""
    rng = np.random.default_rng(2024)
    payload = Payload(0.273, (0.01, 0.0, -0.015))
    sigma = 0.01
    clean = static_recording(arm, POSES, payload, samples_per_pose=25)
    bound = cramer_rao_bound(arm, clean, sigma)
    runs = 200
    estimates, reported = [], []
    estimator = BatchEstimator(arm)  # the noise level is learnt from residuals
    for _ in range(runs):
        noisy = Recording(
            clean.t, clean.q, clean.tau + rng.normal(scale=sigma, size=clean.tau.shape)
        )
        est = estimator.fit(noisy)
        estimates.append([est.mass, est.com[0], est.com[2]])
        reported.append([est.mass_std, est.com_std[0], est.com_std[2]])
    estimates, reported = np.array(estimates), np.array(reported)
    crb_std = np.sqrt(np.diag(bound)[[0, 1, 3]])
    observed = estimates.std(axis=0, ddof=1)
    truth = np.array([payload.mass, payload.com[0], payload.com[2]])
    # mean error within 3 standard errors of zero
    assert (np.abs(estimates.mean(axis=0) - truth) < 3 * observed / np.sqrt(runs)).all()
    # a sample std of 200 runs has ≈ 5 % relative spread: 15 % is 3σ
    np.testing.assert_allclose(observed / crb_std, 1.0, atol=0.15)
    np.testing.assert_allclose(np.median(reported, axis=0) / observed, 1.0, atol=0.15)


def test_cramer_rao_bound_scales_with_noise_and_samples(arm):
    rec = static_recording(arm, POSES, Payload(0.2, (0.01, 0, 0)), samples_per_pose=10)
    more = static_recording(arm, POSES, Payload(0.2, (0.01, 0, 0)), samples_per_pose=40)
    b1 = cramer_rao_bound(arm, rec, 0.01)
    np.testing.assert_allclose(
        cramer_rao_bound(arm, rec, 0.02)[0, 0], 4 * b1[0, 0], rtol=1e-10
    )
    np.testing.assert_allclose(
        cramer_rao_bound(arm, more, 0.01)[0, 0], b1[0, 0] / 4, rtol=1e-10
    )
    assert np.isnan(b1[2]).all()  # cy


def test_huber_loss_resists_outliers(arm):
    rng = np.random.default_rng(5)
    payload = Payload(0.2)
    rec = static_recording(arm, POSES, payload, noise_std=0.005, rng=rng)
    tau = rec.tau.copy()
    tau[::15, 0] += 0.3  # one sample in 15: a 0.3 N·m knock
    bad = Recording(rec.t, rec.q, tau)
    l2 = BatchEstimator(arm).fit(bad)
    huber = BatchEstimator(arm, loss="huber").fit(bad)
    assert abs(huber.mass - 0.2) < abs(l2.mass - 0.2) / 3


def test_saturated_samples_are_dropped_and_counted(arm):
    rec = static_recording(arm, POSES, Payload(0.2))
    saturated = np.zeros_like(rec.tau, dtype=bool)
    saturated[:5, 1] = True
    tau = rec.tau.copy()
    tau[:5, 1] = 99.0  # what a saturated reading says is only a bound
    est = BatchEstimator(arm, noise_std=0.01).fit(
        Recording(rec.t, rec.q, tau, saturated=saturated)
    )
    assert est.n_rejected == 5
    assert est.mass == pytest.approx(0.2, rel=1e-8)


def test_too_few_samples_is_an_error(arm):
    rec = static_recording(arm, [(45, 45)], Payload(0.2), samples_per_pose=1)
    with pytest.raises(NotEnoughData, match="at least 2"):
        BatchEstimator(arm).fit(rec)


def test_wrong_number_of_joints_is_an_error(arm):
    rec = Recording(np.arange(3) * 0.1, np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="q"):
        BatchEstimator(arm).fit(rec)


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"loss": "l1"}, "'l1'"),
        ({"com_bounds": ((0, -1),) * 3}, "com_bounds"),
        ({"max_mass": 0}, "max_mass"),
        ({"noise_std": -0.1}, "noise_std"),
    ],
)
def test_bad_settings_name_the_value(arm, kwargs, message):
    with pytest.raises(ValueError, match=message):
        BatchEstimator(arm, **kwargs)


@pytest.mark.slow
def test_friction_held_per_pose_is_reported_honestly(arm):
    """A servo stuck in its band at each pose: the std must cover that bias."""
    from dynamics import ServoCalibration

    rng = np.random.default_rng(31)
    friction, sigma = 0.03, 0.002  # [N·m]
    cal = {name: ServoCalibration(friction=friction) for name in arm.joint_names}
    payload = Payload(0.273, (0.01, 0.0, -0.015))
    clean = static_recording(arm, POSES, payload, samples_per_pose=25)
    poses = np.repeat(np.arange(len(POSES)), 25)
    estimator = BatchEstimator(arm, cal, noise_std=sigma)
    errors, reported = [], []
    for _ in range(150):
        stuck = rng.uniform(-friction, friction, size=(len(POSES), arm.nq))[poses]
        noise = rng.normal(scale=sigma, size=clean.tau.shape)
        est = estimator.fit(Recording(clean.t, clean.q, clean.tau + stuck + noise))
        errors.append(est.mass - payload.mass)
        reported.append(est.mass_std)
    observed = np.std(errors, ddof=1)
    # 150 runs: the sample std is good to ≈ 6 %; ±20 % is about 3σ of that
    assert 0.8 < np.median(reported) / observed < 1.25
    # without the per-pose bias term the std would claim ~5× better than this
    white_only = BatchEstimator(arm, noise_std=np.sqrt(sigma**2 + friction**2 / 3))
    naive = white_only.fit(Recording(clean.t, clean.q, clean.tau)).mass_std
    assert naive < 0.5 * observed


def test_known_centre_of_mass_makes_a_single_pose_enough(arm):
    # POS(0, 90): joint 1 at zero, the two joints see the same lever, so mass
    # and offset along the link cannot be told apart ...
    rec = static_recording(
        arm, [(0, 90)], Payload(0.273), noise_std=0.002, rng=np.random.default_rng(12)
    )
    free = BatchEstimator(arm, noise_std=0.002).fit(rec)
    assert not free.identifiable[0] and np.isnan(free.mass)
    # ... unless the object is known to sit on the grasp point, as the paper's
    centred = BatchEstimator(
        arm, noise_std=0.002, com_bounds=((-0.1, 0.1), (0, 0), (0, 0))
    )
    est = centred.fit(rec)
    assert est.valid and est.identifiable[0]
    assert est.mass == pytest.approx(0.273, abs=4 * est.mass_std)
    assert est.com[2] == 0.0 and est.com_std[2] == 0.0


def test_ill_conditioned_mass_is_not_valid(arm):
    # joint 1 sagged 0.2° off zero: the mass is formally identifiable from a
    # 0.26 mm lever: its std is a large fraction of a kilogram (the noise's
    # 0.6 mN·m on the mean torque difference over g × 0.26 mm) — no estimate
    rec = static_recording(
        arm,
        [(-0.2, 90)],
        Payload(0.273),
        noise_std=0.002,
        rng=np.random.default_rng(13),
    )
    est = BatchEstimator(arm, noise_std=0.002).fit(rec)
    assert not est.valid
    assert np.isfinite(est.mass_std) and est.mass_std > 0.1


def _geared_run(arm, payload, seed):
    """Readings of servos with gain 2 and offset 0.01 N·m, reading backwards."""
    from dynamics import ServoCalibration

    true = ServoCalibration(gain=2.0, offset=0.01, direction=-1)
    poses = [(45, 45), (30, 60), (60, 10), (0, 90), (80, -40), (20, 100)]
    clean = static_recording(arm, poses, payload, samples_per_pose=30)
    rng = np.random.default_rng(seed)
    reading = true.invert(clean.tau) + rng.normal(scale=5e-4, size=clean.tau.shape)
    return Recording(clean.t, clean.q, reading)


def test_fit_calibration_recovers_the_gain_with_a_known_centre_of_mass(arm):
    from dynamics import ServoCalibration

    start = {name: ServoCalibration(gain=1.8, direction=-1) for name in arm.joint_names}
    estimator = BatchEstimator(
        arm, start, fit_calibration=True, com_bounds=((0, 0),) * 3
    )
    est = estimator.fit(_geared_run(arm, Payload(0.2), seed=3))
    assert est.valid
    gain_std = np.sqrt(np.diag(est.extras["calibration_covariance"])[: arm.nq])
    # within 4 of the fit's own standard deviations
    assert (np.abs(est.extras["gain"] - 2.0) < 4 * gain_std).all()
    assert abs(est.mass - 0.2) < 4 * est.mass_std


def test_fit_calibration_learns_its_noise_at_the_gain_it_fits(arm):
    # the readings' jitter (5e-4 in reading units, gain 2: 1e-3 N·m) is the
    # noise, whatever gain the fit starts from; with one residual per held
    # window, χ²/dof averages 1 (20 fits: its mean's spread is ~0.13)
    from dynamics import ServoCalibration

    def fit(gain, seed):
        start = {n: ServoCalibration(gain=gain, direction=-1) for n in arm.joint_names}
        estimator = BatchEstimator(
            arm, start, fit_calibration=True, com_bounds=((0, 0),) * 3
        )
        return estimator.fit(_geared_run(arm, Payload(0.2), seed=seed))

    low, high = fit(1.0, 3), fit(4.0, 3)
    assert high.mass_std == pytest.approx(low.mass_std, rel=1e-6)
    # ~170 samples' scatter per joint: σ within ±25 % (over 4 of its spreads)
    np.testing.assert_allclose(low.extras["noise_std"], 1e-3, rtol=0.25)
    chi2 = [fit(1.0, seed).extras["chi2_per_dof"] for seed in range(20)]
    assert 0.5 < np.mean(chi2) < 1.5


def test_fit_calibration_with_a_free_centre_of_mass_is_not_trusted(arm):
    # gain, mass and offset along the link trade off across these poses: the
    # fit's std says so (0.58 kg), it covers the truth, and the fit must not
    # call that an estimate
    from dynamics import ServoCalibration

    start = {name: ServoCalibration(direction=-1) for name in arm.joint_names}
    est = BatchEstimator(arm, start, fit_calibration=True).fit(
        _geared_run(arm, Payload(0.2, (0.01, 0.0, -0.01)), seed=3)
    )
    assert est.mass_std > BatchEstimator(arm).valid_mass_std
    assert abs(est.mass - 0.2) < 3 * est.mass_std
    assert not est.valid

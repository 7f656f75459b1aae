"""The motor's back-EMF (``ServoCalibration.damping``) and static poses held.

A servo's load reading is its controller's duty: at speed v the motor
delivers ``damping·v`` less than that. And at a held pose the encoder
flickers across a tick edge while the reading jumps with it — controller
behaviour that the batch fit must not read as load. A shaking UAV re-seats
the gears at every sample, so the friction's side is not the last motion's.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from estimator_data import static_recording

from dynamics import (
    AX18A,
    MX28,
    ArmModel,
    BaseMotion,
    InvalidInput,
    Payload,
    ServoCalibration,
)
from estimator import BatchEstimator, OnlineEstimator, Recording, calibrate
from estimator.payload_model import hold_static_poses, regression_data

PAYLOAD = Payload(0.2)
#: The batch fit's CoM box pinned at the grasp point [m].
CENTRED = ((0.0, 0.0),) * 3
#: The online filter told the same: prior std of m 0.5 kg, of each m·c
#: 1e-4 kg·m (m·c held near 0).
CENTRED_PRIOR = (0.5, 1e-4, 1e-4, 1e-4)
#: The paper's servos' back-EMF at a gain of 1 [N·m·s/rad].
DAMPING = np.array([MX28.back_emf, AX18A.back_emf])


def _lifting(arm: ArmModel, damping: np.ndarray) -> Recording:
    """The arm lifted from POS(20, 20) to POS(60, 70) in 4 s (half-cosine).

    Readings are the duty: the delivered torque plus ``damping·v`` (one-way,
    so back-EMF biases rather than averages out).
    """
    t = np.arange(0, 4, 0.02)
    w = np.pi / 4
    amp = np.radians([40.0, 50.0])
    q = np.radians([20.0, 20.0]) + amp * (1 - np.cos(w * t))[:, None] / 2
    v = amp * w * np.sin(w * t)[:, None] / 2
    a = amp * w**2 * np.cos(w * t)[:, None] / 2
    torque = np.array(
        [arm.joint_torques(*x, payload=PAYLOAD) for x in zip(q, v, a, strict=True)]
    )
    truth = {"mass": np.full(len(t), PAYLOAD.mass), "com": np.zeros((len(t), 3))}
    return Recording(t, q, torque + damping * v, v=v, a=a, truth=truth)


@pytest.fixture
def calibrations(paper_arm):
    names = paper_arm.joint_names
    with_emf = {
        n: ServoCalibration(damping=d) for n, d in zip(names, DAMPING, strict=True)
    }
    return with_emf, {n: ServoCalibration() for n in names}


def test_batch_takes_the_back_emf_out(paper_arm, calibrations):
    with_emf, without = calibrations
    rec = _lifting(paper_arm, DAMPING)
    # analytic accelerations, readings at the sample's instant: no timing
    # error to weigh by (timing=False)
    fit = BatchEstimator(paper_arm, with_emf, com_bounds=CENTRED, timing=False).fit(rec)
    # noise-free, exact model: IPOPT's result is polished to round-off
    assert fit.mass == pytest.approx(PAYLOAD.mass, abs=1e-9)
    biased = BatchEstimator(paper_arm, without, com_bounds=CENTRED).fit(rec)
    # up to 0.12 N·m (0.27 rad/s on joint 1) against ~1 N·m/kg: 51 g here
    assert abs(biased.mass - PAYLOAD.mass) > 0.01


def test_online_takes_the_back_emf_out(paper_arm, calibrations):
    with_emf, without = calibrations
    rec = _lifting(paper_arm, DAMPING)
    tuning = {"prior_std": CENTRED_PRIOR}
    last = OnlineEstimator(paper_arm, with_emf, noise_std=0.01, **tuning).run(rec)
    assert last[-1].mass == pytest.approx(PAYLOAD.mass, abs=1e-4)
    biased = OnlineEstimator(paper_arm, without, noise_std=0.01, **tuning).run(rec)
    assert abs(biased[-1].mass - PAYLOAD.mass) > 0.005  # 11 g here


def test_calibrate_takes_the_damping_from_the_datasheet(paper_arm):
    poses = [(0, 90), (30, 60), (60, 30), (90, 0)]
    # readings half the torque: a fitted gain of 2, which the damping carries
    half = ServoCalibration(gain=2.0)
    runs = [
        Recording(r.t, r.q, half.invert(r.tau), truth=r.truth)
        for r in (
            static_recording(paper_arm, poses, None),
            static_recording(paper_arm, poses, PAYLOAD),
        )
    ]
    result = calibrate(paper_arm, runs, servos=["MX-28", AX18A])
    for cal, spec in zip(result.calibrations.values(), (MX28, AX18A), strict=True):
        assert cal.gain == pytest.approx(2.0, rel=1e-9)
        assert cal.damping == pytest.approx(2.0 * spec.back_emf, rel=1e-9)
    plain = calibrate(paper_arm, runs)
    assert all(c.damping == 0.0 for c in plain.calibrations.values())
    with pytest.raises(InvalidInput, match="servos"):
        calibrate(paper_arm, runs, servos=["MX-28"])
    with pytest.raises(InvalidInput, match="XL-320"):
        calibrate(paper_arm, runs, servos=["XL-320", "MX-28"])


def _flickering(arm: ArmModel, n: int = 500) -> Recording:
    """POS(45, 45) held: joint 2 flickers across a tick edge (0.29°), its
    acceleration from a quantised Present Speed spikes ±3 rad/s² with each
    flicker, and its reading jumps by 0.03 N·m (10 AX-18A register units)
    with it; all zero-mean over the run."""
    pose = np.radians([45.0, 45.0])
    flick = np.arange(n) % 2 - 0.5
    q = np.tile(pose, (n, 1))
    q[:, 1] += np.radians(300 / 1024) * flick
    a = np.zeros((n, 2))
    a[:, 1] = 6.0 * flick
    torque = np.tile(arm.joint_torques(pose, payload=PAYLOAD), (n, 1))
    torque[:, 1] += 0.03 * flick
    truth = {"mass": np.full(n, PAYLOAD.mass), "com": np.zeros((n, 3))}
    t = np.arange(n) / 50.0
    return Recording(t, q, torque, v=np.zeros((n, 2)), a=a, truth=truth)


def test_encoder_flicker_with_a_jumping_reading_is_no_load(paper_arm):
    # with a friction band the segment's bias is common and only the
    # within-segment co-variation is left: regressed per sample it read 39 g
    # into the flicker; held over the rest window the mean of the two
    # flicker poses' torques differs from the mean pose's by a second-order
    # term (~τ''·δ²/8 ≈ 1e-6 N·m per joint): 5.6 mg measured here, which
    # 10 mg bounds (the per-sample regression's error was 39 g)
    band = {n: ServoCalibration(friction=0.03) for n in paper_arm.joint_names}
    fit = BatchEstimator(paper_arm, band, com_bounds=CENTRED).fit(
        _flickering(paper_arm)
    )
    assert fit.mass == pytest.approx(PAYLOAD.mass, abs=1e-5)


def test_online_holds_the_pose_under_encoder_flicker(paper_arm):
    # with a friction band declared the bias is common within one draw and
    # what is left to learn from is how the reading co-varies with H: per
    # sample, the filter read 36 g into the flicker; with the kinematics held
    # at their mean since the joint last moved it sees a constant load, the
    # random walk's weighting of the zero-mean jumps leaving about 0.5 g
    rec = _flickering(paper_arm)
    band = {n: ServoCalibration(friction=0.03) for n in paper_arm.joint_names}
    tuning = {"prior_std": CENTRED_PRIOR}
    last = OnlineEstimator(paper_arm, band, noise_std=0.01, **tuning).run(rec)[-1]
    assert last.n_rejected == 0
    assert last.mass == pytest.approx(PAYLOAD.mass, abs=2e-3)


def test_hold_static_poses_averages_only_held_segments(paper_arm):
    rec = static_recording(paper_arm, [(0, 90), (45, 45)], PAYLOAD, samples_per_pose=5)
    data = regression_data(paper_arm, rec)
    labels = np.array([0] * 5 + [1, 2, 3, 4, 5])  # the second pose: one-sample
    jitter = np.linspace(-1, 1, 10)[:, None, None] * 1e-3
    noisy = dataclasses.replace(data, regressor=data.regressor + jitter)
    held = hold_static_poses(noisy, labels)
    np.testing.assert_allclose(
        held.regressor[:5], np.broadcast_to(noisy.regressor[:5].mean(0), (5, 2, 10))
    )
    np.testing.assert_array_equal(held.regressor[5:], noisy.regressor[5:])
    np.testing.assert_array_equal(held.reading, noisy.reading)
    alone = hold_static_poses(noisy, np.arange(10))
    np.testing.assert_array_equal(alone.regressor, noisy.regressor)


@pytest.mark.parametrize("hz", [3.0, 6.0])
def test_online_follows_an_arm_moving_inside_one_friction_draw(paper_arm, hz):
    # POS(45, 45) ± 15 mrad, over the 6 mrad that counts as a motion, with
    # the friction's re-draw set above it (0.02 rad) to keep one draw; exact
    # data, 5 mN·m noise.
    # Held at a running mean the arm's own motion would be lost (most samples
    # gated); a joint that moves restarts its mean, so the model follows it.
    rng = np.random.default_rng(int(hz))
    t = np.arange(0.0, 10.0, 0.02)
    w, sense = 2 * np.pi * hz, np.array([1.0, -1.0])
    q = np.radians([45.0, 45.0]) + 0.015 * np.sin(w * t)[:, None] * sense
    v = 0.015 * w * np.cos(w * t)[:, None] * sense
    a = -0.015 * w**2 * np.sin(w * t)[:, None] * sense
    tau = np.array(
        [
            paper_arm.joint_torques(*x, payload=PAYLOAD)
            for x in zip(q, v, a, strict=True)
        ]
    )
    tau += rng.normal(0.0, 0.005, tau.shape)
    band = {n: ServoCalibration(friction=0.02) for n in paper_arm.joint_names}
    tuning = {"prior_std": CENTRED_PRIOR, "friction_decorrelation": 0.02}
    estimator = OnlineEstimator(paper_arm, band, noise_std=0.005, **tuning)
    run = estimator.run(Recording(t, q, tau, v=v, a=a))
    assert run[-1].n_rejected <= 0.03 * len(t)  # the χ² gate's share, and a few
    assert np.mean([e.valid for e in run]) > 0.95
    assert abs(run[-1].mass - PAYLOAD.mass) <= 2 * run[-1].mass_std
    # one draw all along: every accepted sample is in it (a change or a
    # re-draw would restart the count)
    from estimator.online.layout import state_layout

    st = state_layout(paper_arm.nq)
    state = estimator.state
    assert state[st.n_changes] == 0
    assert state[st.draw_samples] == state[st.n_accepted]


@pytest.mark.parametrize("speed", [0.02, 0.05])
def test_online_follows_a_slow_creep(paper_arm, speed):
    # both joints creeping at 0.02 or 0.05 rad/s (under rest_speed), exact
    # data: the held mean restarts every motion_threshold (6 mrad) of travel,
    # so it lags by at most 3 mrad, ~3 mN·m of torque: 3 g at worst; averaged
    # over the draw, 0.27 and 0.23 g measured (without the restart on travel
    # 1.33 and 0.72 g): 0.6 g bounds it
    t = np.arange(0.0, 10.0, 0.02)
    q = np.radians([20.0, 20.0]) + speed * t[:, None]
    v, a = np.full_like(q, speed), np.zeros_like(q)
    tau = np.array(
        [
            paper_arm.joint_torques(*x, payload=PAYLOAD)
            for x in zip(q, v, a, strict=True)
        ]
    )
    band = {n: ServoCalibration(friction=0.02) for n in paper_arm.joint_names}
    tuning = {"prior_std": CENTRED_PRIOR, "friction_decorrelation": 0.02}
    run = OnlineEstimator(paper_arm, band, noise_std=0.005, **tuning).run(
        Recording(t, q, tau, v=v, a=a)
    )
    assert run[-1].n_rejected == 0
    assert np.abs([e.mass - PAYLOAD.mass for e in run[50:]]).max() < 0.0006


def test_fitted_gain_carries_the_back_emf_with_it(paper_arm):
    # servos of gain 2 reading backwards, their back-EMF 2·back_emf; the fit
    # starts at gain 1.8 with damping 1.8·back_emf (the datasheet ratio) and
    # must take the back-EMF along as it moves the gain
    true = [
        ServoCalibration(gain=2.0, offset=0.01, direction=-1, damping=2.0 * d)
        for d in DAMPING
    ]
    lift = _lifting(paper_arm, np.zeros(2))
    load = lift.tau + np.array([c.damping for c in true]) * lift.v
    reading = np.column_stack([c.invert(load[:, j]) for j, c in enumerate(true)])
    rec = Recording(lift.t, lift.q, reading, v=lift.v, a=lift.a)
    start = {
        n: ServoCalibration(gain=1.8, direction=-1, damping=1.8 * d)
        for n, d in zip(paper_arm.joint_names, DAMPING, strict=True)
    }
    fit = BatchEstimator(
        paper_arm, start, fit_calibration=True, com_bounds=CENTRED
    ).fit(rec)
    # noise-free and exact: IPOPT's result is polished to round-off
    np.testing.assert_allclose(fit.extras["gain"], 2.0, atol=1e-9)
    assert fit.mass == pytest.approx(PAYLOAD.mass, abs=1e-9)


def test_online_rest_means_restart_as_documented(paper_arm):
    # the held kinematics against their definition, over a random walk of
    # flicker, steps past motion_threshold, jumps past the re-draw, and
    # speeds under and over rest_speed; a flagged sample changes nothing
    from estimator.online.layout import param_layout, state_layout

    rng = np.random.default_rng(11)
    n, nq = 400, paper_arm.nq
    est = OnlineEstimator(paper_arm, noise_std=0.01, friction_decorrelation=0.02)
    lay, st = param_layout(nq), state_layout(nq)
    threshold = est.params[lay.motion_threshold]
    decorrelation = est.params[lay.friction_decorrelation]
    rest_speed = est.params[lay.rest_speed]
    moves = rng.choice([0.0, 0.002, -0.002, 0.008, -0.008, 0.03], (n, nq))
    q = np.radians([45.0, 45.0]) + np.cumsum(moves, axis=0) * 0.5
    v = rng.normal(0.0, 0.05, (n, nq)) * np.where(rng.random((n, nq)) < 0.1, 5, 1)
    a = rng.normal(0.0, 0.5, (n, nq))
    shake = rng.random(n) < 0.05  # the UAV shakes: a re-draw
    # by either criterion: an acceleration or a rate past its threshold
    by_rate = rng.random(n) < 0.5
    bases = [
        BaseMotion(angular_velocity=(0.0, 0.0, 0.2))
        if s and r
        else BaseMotion(linear_acceleration=(0.0, 0.0, 1.0 if s else 0.0))
        for s, r in zip(shake, by_rate, strict=True)
    ]
    count, mean = np.zeros(3 * nq), np.zeros(3 * nq)
    q_last = q_ref = None
    for k in range(n):
        tau = paper_arm.joint_torques(q[k], v[k], a[k], base=bases[k], payload=PAYLOAD)
        if k % 37 == 5:  # flagged: the state stays
            before = est.state
            est.update(k * 0.02, q[k], [np.nan, 0.0], v=v[k], a=a[k], base=bases[k])
            np.testing.assert_array_equal(
                est.state[st.rest_kinematics], before[st.rest_kinematics]
            )
            continue
        est.update(k * 0.02, q[k], tau, v=v[k], a=a[k], base=bases[k])
        if q_last is None:
            q_last, q_ref, redraw, moving = q[k], q[k], True, np.zeros(nq, bool)
        else:
            moving = np.abs(q[k] - q_last) > threshold
            q_last = np.where(moving, q[k], q_last)
            redraw = bool((np.abs(q[k] - q_ref) > decorrelation).any())
            redraw = redraw or bool(shake[k])
            q_ref = q[k] if redraw else q_ref
        rates = (np.abs(v[k]) > rest_speed) | redraw
        restart = np.r_[rates | moving, rates, rates]
        count = np.where(restart, 0, count)
        mean = mean + (np.r_[q[k], v[k], a[k]] - mean) / (count + 1)
        count = (count + 1) * (
            not shake[k]
        )  # what follows a shaking sample starts anew
        np.testing.assert_allclose(est.state[st.rest_kinematics], mean, atol=1e-12)
        np.testing.assert_array_equal(est.state[st.rest_samples], count)


def test_rest_windows_end_at_travel_and_at_a_fast_sample():
    from estimator.segments import REST_SPEED, rest_windows

    q = np.zeros((8, 2))
    q[5:, 0] = 0.007  # a step past motion_threshold (6 mrad) at sample 5
    v = np.zeros((8, 2))
    v[2, 1] = 2 * REST_SPEED  # a fast sample at 2 starts a window
    labels = np.array([0] * 7 + [1])  # a new friction segment at 7
    np.testing.assert_array_equal(rest_windows(q, v, labels), [0, 0, 1, 1, 1, 2, 2, 3])
    np.testing.assert_array_equal(rest_windows(q, None, labels), [0] * 5 + [1, 1, 2])


def test_a_joint_that_moves_re_seats_its_gears(paper_arm):
    # one travel for "moved" everywhere: past motion_threshold (6 mrad) from
    # where the segment began a new friction segment starts, as the online
    # filter re-draws there; a tick's flicker (5 mrad) stays one segment
    from estimator.motion import MOTION_THRESHOLD
    from estimator.online.tuning import OnlineTuning
    from estimator.segments import friction_segments

    rec = static_recording(paper_arm, [(45, 45)], PAYLOAD, samples_per_pose=8)
    q = rec.q.copy()
    q[[1, 3], 1] += 0.005  # an AX-18A tick back and forth
    q[4:, 0] += 0.004  # a creep in two steps, each under the threshold
    q[5:, 0] += 0.004
    moved = Recording(rec.t, q, rec.tau)
    np.testing.assert_array_equal(friction_segments(moved), [0] * 5 + [1] * 3)
    assert OnlineTuning().friction_decorrelation == MOTION_THRESHOLD


@pytest.mark.parametrize("criterion", [0, 1])
def test_a_shaking_uav_re_seats_the_gears_at_every_sample(paper_arm, criterion):
    # either criterion shakes: the IMU's acceleration or its rate, each twice
    # its threshold (a vertical acceleration, a yaw rate) at samples 3, 4
    from dynamics.base_motion import ANGULAR_VELOCITY, LINEAR_ACCELERATION
    from estimator.segments import SHAKING, friction_segments

    rec = static_recording(paper_arm, [(45, 45)], PAYLOAD, samples_per_pose=8)
    base = np.tile(rec.base_vectors()[0], (8, 1))
    block = (LINEAR_ACCELERATION, ANGULAR_VELOCITY)[criterion]
    base[3:5, block.start + 2] = 2 * SHAKING[criterion]
    shaking = Recording(rec.t, rec.q, rec.tau, base=base)
    # each shaking sample its own segment; the still ones after start another
    np.testing.assert_array_equal(friction_segments(shaking), [0, 0, 0, 1, 2, 3, 3, 3])


def _shaken(arm: ArmModel, coulomb: float) -> Recording:
    """A sag into POS(45, 45), held under a UAV shaken vertically at 2 Hz, ±5 cm.

    0.5 s in hover from POS(47, 47) (half-cosine), sliding with its Coulomb
    friction against the sag (a reading low by coulomb); then 6 s of
    shaking, which re-seats the gears: each reading holds the Coulomb
    friction on a side that flips with the UAV's velocity (``coulomb·s``,
    s = ±1: in quadrature with the acceleration, as friction against a
    sinusoidal motion is), though the joints' last motion was the sag
    (d = −1). 12 whole periods, so s averages to 0; no shaking sample comes
    near the acceleration's zero (|a| ≥ 0.5 m/s²). Noise-free.
    """
    w_sag, amp = np.pi / 0.5, np.radians(2.0)
    t_sag = np.arange(0, 0.5, 0.02)
    q_sag = np.radians(45.0) + amp * (1 + np.cos(w_sag * t_sag)) / 2
    v_sag = -amp * w_sag * np.sin(w_sag * t_sag) / 2
    a_sag = -amp * w_sag**2 * np.cos(w_sag * t_sag) / 2
    t = np.arange(0, 6, 0.02)
    w, phase = 2 * np.pi * 2.0, 0.02 * np.pi
    accel = -0.05 * w**2 * np.sin(w * t + phase)
    bases = [BaseMotion()] * len(t_sag)
    bases += [BaseMotion(linear_acceleration=(0.0, 0.0, z)) for z in accel]
    q = np.concatenate(
        [np.tile(q_sag[:, None], 2), np.full((len(t), 2), np.radians(45.0))]
    )
    v = np.concatenate([np.tile(v_sag[:, None], 2), np.zeros((len(t), 2))])
    a = np.concatenate([np.tile(a_sag[:, None], 2), np.zeros((len(t), 2))])
    torque = np.array(
        [
            arm.joint_torques(*x, base=b, payload=PAYLOAD)
            for *x, b in zip(q, v, a, bases, strict=True)
        ]
    )
    side = np.r_[-np.ones(len(t_sag)), np.sign(np.cos(w * t + phase))][:, None]
    base = np.array([b.as_vector() for b in bases])
    times = np.r_[t_sag, 0.5 + t]
    return Recording(times, q, torque + coulomb * side, v=v, a=a, base=base)


def test_a_shaking_uav_takes_the_frictions_side_away(paper_arm):
    # The direction term (friction against the last motion, the sag) would
    # add coulomb to every shaking reading here, 20 mN·m: 13–19 g at this
    # pose's levers. Off where the UAV shakes, with the Coulomb friction in
    # the band instead.
    coulomb = 0.02
    rec = _shaken(paper_arm, coulomb)
    shaking = np.flatnonzero(rec.t >= 0.5)
    assert (rec.last_motion[shaking] == -1).all()  # the sag was seen
    assert not regression_data(paper_arm, rec).friction_side[shaking].any()
    cal = {
        n: ServoCalibration(coulomb=coulomb, friction=0.01)
        for n in paper_arm.joint_names
    }
    for noise in (None, 0.002):
        fit = BatchEstimator(paper_arm, cal, noise_std=noise, com_bounds=CENTRED).fit(
            rec
        )
        assert abs(fit.mass - PAYLOAD.mass) < 3 * fit.mass_std
        # and absolutely, so that a σ grown wide cannot hide a bias: a sixth
        # of the 13–19 g the direction term would add
        assert abs(fit.mass - PAYLOAD.mass) < 0.003
    # given the noise, the shaking samples' residuals (±coulomb) are what the
    # band says: χ²/dof 0.92 (with coulomb² left out of the band, 10.7); the
    # sag before them, where d = 0 for its first 6 mrad, is left out
    shaken = BatchEstimator(paper_arm, cal, noise_std=0.002, com_bounds=CENTRED)
    assert shaken.fit(rec.select(rec.t >= 0.5)).extras["chi2_per_dof"] < 1.5
    tuning = dict(prior_std=CENTRED_PRIOR, noise_std=0.002)  # σ [N·m]
    online = OnlineEstimator(paper_arm, cal, **tuning).run(rec)
    # no false grasp or release while it shakes (during the sag the
    # direction is not known before 6 mrad of travel: a change there)
    assert not any(e.events for e in online[shaking[0] :])
    last = online[-1]
    assert abs(last.mass - PAYLOAD.mass) < max(3 * last.mass_std, 0.003)
    # the same filter blind to the shaking (one draw, the direction term on,
    # a band without coulomb) is far off and fires false changes
    blind = OnlineEstimator(
        paper_arm, cal, shaking_acceleration=1e9, shaking_rate=1e9, **tuning
    ).run(rec)
    assert abs(blind[-1].mass - PAYLOAD.mass) > 5 * blind[-1].mass_std
    assert sum("change" in e.events for e in blind[shaking[0] :]) > 10


def test_still_samples_after_shaking_are_a_new_friction_draw(paper_arm):
    # Bursts of shaking (10 samples) between stills (10 samples): each burst
    # re-seats the gears, so each still spell holds a new friction draw.
    # Read as the previous draw, the first still sample would look like a
    # load change.
    rng = np.random.default_rng(5)
    n, burst = 300, 10
    t = np.arange(n) * 0.02
    shaking = (np.arange(n) // burst) % 2 == 1
    w = 2 * np.pi * 2.0
    accel = np.where(shaking, -0.05 * w**2 * np.sin(w * t + 0.3), 0.0)
    bases = [BaseMotion(linear_acceleration=(0.0, 0.0, z)) for z in accel]
    q = np.tile(np.radians([45.0, 45.0]), (n, 1))
    torque = np.array(
        [
            paper_arm.joint_torques(x, base=b, payload=PAYLOAD)
            for x, b in zip(q, bases, strict=True)
        ]
    )
    coulomb, band = 0.02, 0.01
    spell = np.cumsum(shaking)  # a new value after each shaking sample
    draws = rng.uniform(-band, band, size=(spell.max() + 1, 2))
    side = np.sign(np.cos(w * t + 0.3))[:, None]
    friction = np.where(shaking[:, None], coulomb * side, draws[spell])
    reading = torque + friction + rng.normal(scale=0.002, size=torque.shape)
    base = np.array([b.as_vector() for b in bases])
    rec = Recording(t, q, reading, base=base)
    cal = {
        name: ServoCalibration(coulomb=coulomb, friction=band)
        for name in paper_arm.joint_names
    }
    tuning = dict(prior_std=CENTRED_PRIOR, noise_std=0.002)  # σ [N·m]
    online = OnlineEstimator(paper_arm, cal, **tuning).run(rec)
    assert not any("change" in e.events for e in online)
    last = online[-1]
    assert abs(last.mass - PAYLOAD.mass) < 3 * last.mass_std
    fit = BatchEstimator(paper_arm, cal, noise_std=0.002, com_bounds=CENTRED).fit(rec)
    assert abs(fit.mass - PAYLOAD.mass) < 3 * fit.mass_std
    # and its residuals are what its noise model says (0.88–0.98 on seeds
    # 5–7; 4.8 with the still samples after shaking read as the draw before,
    # which also triples σ, so that the check above alone would still pass)
    assert fit.extras["chi2_per_dof"] < 1.5


def test_a_sliding_joint_holds_its_friction_against_its_velocity(paper_arm):
    # Both joints swing ±0.05 rad at 2 Hz under a UAV shaken vertically at
    # 2 Hz, their velocity in phase with its acceleration (they slide down
    # as the load peaks): kinetic friction against the velocity, so it
    # correlates with the load. Its side is the velocity's (|v| > rest
    # speed), not unknown: treated as unknown, it would read as mass.
    from estimator.segments import REST_SPEED, friction_side, shaking_samples

    t = np.arange(0, 6, 0.02)
    w = 2 * np.pi * 2.0
    swing = 0.05
    q = np.radians([45.0, 45.0]) - swing * np.cos(w * t)[:, None]
    v = np.tile((swing * w * np.sin(w * t))[:, None], 2)
    a = np.tile((swing * w**2 * np.cos(w * t))[:, None], 2)
    accel = -0.05 * w**2 * np.sin(w * t)
    bases = [BaseMotion(linear_acceleration=(0.0, 0.0, z)) for z in accel]
    torque = np.array(
        [
            paper_arm.joint_torques(*x, base=b, payload=PAYLOAD)
            for *x, b in zip(q, v, a, bases, strict=True)
        ]
    )
    coulomb = 0.02
    # the motor works against it; at the turning points (v = 0 there, to
    # rounding) the friction still holds against the motion just before
    side = np.sign(v)
    turning = np.abs(v) < 1e-9
    side[turning] = np.sign(np.roll(v, 1, axis=0))[turning]
    side_true = side
    reading = torque + coulomb * side_true
    base = np.array([b.as_vector() for b in bases])
    rec = Recording(t, q, reading, v=v, a=a, base=base)
    side, unknown = friction_side(rec)
    sliding = np.abs(v) > REST_SPEED
    np.testing.assert_array_equal(side[sliding], np.sign(v[sliding]))
    shaking = shaking_samples(rec)[:, None]
    np.testing.assert_array_equal(unknown, shaking & ~sliding)
    cal = {
        n: ServoCalibration(coulomb=coulomb, friction=0.002)
        for n in paper_arm.joint_names
    }
    # analytic accelerations, readings at the sample's instant: no timing
    exact = dict(noise_std=0.002, com_bounds=CENTRED, timing=False)
    fit = BatchEstimator(paper_arm, cal, **exact).fit(rec)
    tuning = dict(prior_std=CENTRED_PRIOR, noise_std=0.002)  # σ [N·m]
    online = OnlineEstimator(paper_arm, cal, **tuning).run(rec)[-1]
    # noise-free: 0.05 g off for the batch fit (the 12 % of samples at the
    # turning points, |v| under the rest speed, have their side unknown; on
    # the sliding samples alone it is exact to round-off), 0.002 g for the
    # online filter: 0.1 g bounds both
    for estimate in (fit, online):
        assert abs(estimate.mass - PAYLOAD.mass) < 1e-4
    # the online filter takes the side from v, not from the travel: with the
    # angles read as held still (the same v, a and friction; no travel, so
    # no last motion to lean on) it is as exact (−1.9 g with the side from
    # the last motion alone)
    held = np.tile(q.mean(axis=0), (len(t), 1))
    torque_held = np.array(
        [
            paper_arm.joint_torques(*x, base=b, payload=PAYLOAD)
            for *x, b in zip(held, v, a, bases, strict=True)
        ]
    )
    still = OnlineEstimator(paper_arm, cal, **tuning).run(
        Recording(t, held, torque_held + coulomb * side_true, v=v, a=a, base=base)
    )[-1]
    assert abs(still.mass - PAYLOAD.mass) < 1e-4
    # the same data without the speeds (the accelerations kept): no joint
    # slides, the side is unknown under the shaking, and the friction,
    # correlated with the load, is read as mass
    blind = BatchEstimator(paper_arm, cal, **exact).fit(
        Recording(t, q, reading, a=a, base=base)
    )
    assert abs(blind.mass - PAYLOAD.mass) > 3 * blind.mass_std

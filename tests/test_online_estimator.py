"""OnlineEstimator and its one CasADi step function, on the paper's arm.

Data come from Pinocchio (``ArmModel.joint_torques``) with seeded Gaussian
torque noise; tolerances are derived from the statistics of that noise, as
each test says.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from dynamics import ArmModel, BaseMotion, Payload
from dynamics.exceptions import InvalidInput
from dynamics.servo import ServoCalibration
from estimator.online_estimator import OnlineEstimator
from estimator.online_layout import (
    EVENT_NONFINITE,
    EVENT_QUATERNION,
    OUTPUT,
    STATE,
    event_names,
    initial_state,
    input_layout,
    param_layout,
)
from estimator.online_tuning import chi2_quantile
from estimator.recording import Recording

RATE = 50.0  # [Hz], the paper's loop
DT = 1.0 / RATE
SIGMA = 0.005  # [N·m] torque noise of the grasp, spike and false-alarm tests
POS_45_45 = np.radians([45.0, 45.0])
LOAD = 0.273  # [kg], the paper's series B object
HOVER = BaseMotion.hover().as_vector()


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.from_urdf()


def feed(est, t, q, tau):
    """Update over rows; returns the list of estimates."""
    return [est.update(tk, qk, tauk) for tk, qk, tauk in zip(t, q, tau, strict=True)]


def constant_run(arm, payload, n, seed, q=POS_45_45):
    """n samples at one pose with seeded noise: t, q, tau."""
    rng = np.random.default_rng(seed)
    tau = arm.joint_torques(q, payload=payload) + rng.normal(0.0, SIGMA, (n, 2))
    return np.arange(n) * DT, np.tile(q, (n, 1)), tau


def fields_of(e):
    """Every field that must not change when a sample is flagged."""
    return dict(
        mass=e.mass,
        com=e.com,
        mass_std=e.mass_std,
        com_std=e.com_std,
        covariance=e.covariance,
        identifiable=e.identifiable,
        valid=e.valid,
        settled=e.settled,
        residual_rms=e.residual_rms,
        condition_number=e.condition_number,
        n_samples=e.n_samples,
        t=e.t,
    )


def assert_same_estimate(a, b):
    for (name, x), y in zip(fields_of(a).items(), fields_of(b).values(), strict=True):
        np.testing.assert_array_equal(x, y, err_msg=name)  # NaN == NaN here


# ---------------------------------------------------------------- accuracy
def test_noise_free_poses_converge_and_tool_y_is_unknown(arm):
    # Noise-free data are consistent, so the error decays geometrically; a
    # small assumed σ shortens the filter's memory √(R/Q) and with it the
    # time to forget the prior. 1e-6 relative is far above round-off.
    payload = Payload(0.2, (0.01, 0.0, -0.02))
    poses = np.radians([(45, 45), (30, 60), (60, 10)])
    est = OnlineEstimator(arm, noise_std=1e-3)
    for k in range(600):
        q = poses[k % 3]
        e = est.update(k * DT, q, arm.joint_torques(q, payload=payload))
    np.testing.assert_allclose(e.mass, 0.2, rtol=1e-6)
    np.testing.assert_allclose(e.com[[0, 2]], [0.01, -0.02], rtol=1e-6)
    # the joint axes are along tool y: that offset never loads a joint
    assert np.isnan(e.com[1]) and np.isnan(e.com_std[1])
    assert e.identifiable.tolist() == [True, True, False, True]
    assert np.isnan(e.covariance[2]).all() and np.isnan(e.covariance[:, 2]).all()
    assert np.isfinite(e.covariance[np.ix_([0, 1, 3], [0, 1, 3])]).all()
    assert e.valid and e.settled and e.events == ()
    assert est.n_accepted == 600 and est.n_rejected == 0 and est.n_flagged == 0


def test_moving_arm_on_a_moving_base(arm):
    # Tilt, rotation, base and joint accelerations all enter through the twin.
    # The payload sits at the tool origin, so the neglected inertia columns
    # (m(|c|² 1 − c cᵀ) about that origin) are zero and the data stay exact.
    rng = np.random.default_rng(21)
    payload = Payload(0.25)
    est = OnlineEstimator(arm, noise_std=1e-3)
    for k in range(300):
        quat = np.r_[rng.normal(0.0, 0.1, 3), 1.0]
        base = BaseMotion(quat / np.linalg.norm(quat), *rng.normal(0.0, 1.0, (3, 3)))
        q, v, a = rng.uniform(0.2, 1.2, 2), rng.normal(0, 1, 2), rng.normal(0, 3, 2)
        tau = arm.joint_torques(q, v, a, base, payload)
        e = est.update(k * DT, q, tau, v, a, base)
    np.testing.assert_allclose(e.mass, 0.25, rtol=1e-6)
    np.testing.assert_allclose(e.com, 0.0, atol=1e-8)  # [m]
    # a rotating base swings a tool-y offset (α × c, ω × (ω × c)) into forces
    # with a lever about the joint axes: unlike in hover, it is determined
    assert e.identifiable.all() and est.n_accepted == 300


def test_one_pose_cannot_separate_the_in_plane_offset(arm):
    # At POS(45, 45) α + β = 90°: the tool x offset has no lever, and at
    # POS(0, 90) sin α = 0: mass and offset are one combination (τ1 = τ2).
    payload = Payload(0.2, (0.01, 0.0, -0.02))
    est = OnlineEstimator(arm, noise_std=SIGMA)
    e = feed(est, *constant_run(arm, payload, 200, seed=1))[-1]
    assert e.identifiable.tolist() == [True, False, False, True]
    assert abs(e.mass - 0.2) < 5 * e.mass_std
    est = OnlineEstimator(arm, noise_std=SIGMA)
    e = feed(est, *constant_run(arm, payload, 200, 2, np.radians([0, 90])))[-1]
    assert not e.identifiable.any() and np.isnan(e.mass) and not e.valid


def test_grasp_and_release_are_detected_fast(arm):
    # 2 s empty, 2 s holding 0.273 kg, 2 s empty. A change is gated at first;
    # the CUSUM fires on its third sample (40 ms). After the reset the mass
    # std per sample is ≈ 14 g (√2 σ over the 0.51 m lever difference), so 8
    # samples give 5 g: 5 % of 0.273 kg (13.7 g) is 2.8σ at 0.2 s, more later.
    n = 100
    empty, loaded = Payload(0.0), Payload(LOAD)
    parts = [
        constant_run(arm, p, n, s) for p, s in ((empty, 1), (loaded, 2), (empty, 3))
    ]
    t = np.arange(3 * n) * DT
    q = np.vstack([p[1] for p in parts])
    tau = np.vstack([p[2] for p in parts])
    est = OnlineEstimator(arm, noise_std=SIGMA)
    estimates = feed(est, t, q, tau)
    events = [(e.t, e.events) for e in estimates if "change" in e.events]
    assert len(events) == 2
    (t_grasp, grasp), (t_release, release) = events
    assert "grasp" in grasp and 2.0 < t_grasp <= 2.2
    assert "release" in release and 4.0 < t_release <= 4.2
    mass = np.array([e.mass for e in estimates])
    holding = (t >= 2.2) & (t < 4.0)
    assert np.all(np.abs(mass[holding] - LOAD) < 0.05 * LOAD)
    # the truth is 0 after the release: 5 % of the change it made
    assert np.all(np.abs(mass[t >= 4.2]) < 0.05 * LOAD)
    at = {round(e.t, 2): e for e in estimates}
    assert not at[t_grasp].valid and at[2.2].valid and at[2.2].settled
    assert at[t_grasp].extras["t_change"] == t_grasp


def test_no_false_alarm_in_a_minute(arm):
    # 3000 samples of an unchanged load: the CUSUM (k = 1.5σ, h = 8σ) has a
    # mean run to false alarm of ~1e11 samples. The 3σ gate rejects 0.27 %
    # (≈ 8 of 3000, sd ≈ 3): 1 % is a bound that no seed should reach.
    est = OnlineEstimator(arm, noise_std=SIGMA)
    estimates = feed(est, *constant_run(arm, Payload(LOAD), 3000, seed=7))
    assert all("change" not in e.events for e in estimates)
    assert est.n_rejected < 30
    assert all(e.valid for e in estimates[10:])
    assert abs(estimates[-1].mass - LOAD) < 5 * estimates[-1].mass_std


def test_spikes_are_gated(arm):
    # The paper's series B: single samples with 0.3 kg worth of extra torque
    # (both signs), one a second. Each must be gated (estimate untouched,
    # well under the 1 % asked) and none may count as a change.
    t, q, tau = constant_run(arm, Payload(LOAD), 1000, seed=11)
    spike = arm.joint_torques(POS_45_45, payload=Payload(0.3)) - arm.joint_torques(
        POS_45_45
    )
    at = np.arange(100, 1000, 50)
    tau[at] += spike * np.where(np.arange(at.size) % 2, -1.0, 1.0)[:, None]
    est = OnlineEstimator(arm, noise_std=SIGMA)
    estimates = feed(est, t, q, tau)
    for k in at:
        before, after = estimates[k - 1], estimates[k]
        assert "gated" in after.events
        assert abs(after.mass - before.mass) < 0.01 * LOAD
    assert all("change" not in e.events for e in estimates)
    assert est.n_rejected >= at.size


def test_a_slip_is_a_change_but_not_a_grasp(arm):
    # The object slides 3 cm along tool z, same mass: 16σ of torque on both
    # joints but none in τ1 − τ2, the only mass signal. The gate rejects it,
    # the run of rejections resets P (five in a row: 0.1 s), no mass event.
    parts = [
        constant_run(arm, p, 100, s)
        for p, s in ((Payload(LOAD), 1), (Payload(LOAD, (0, 0, -0.03)), 2))
    ]
    est = OnlineEstimator(arm, noise_std=SIGMA)
    estimates = feed(
        est,
        np.arange(200) * DT,
        np.vstack([p[1] for p in parts]),
        np.vstack([p[2] for p in parts]),
    )
    changes = [e for e in estimates if "change" in e.events]
    assert len(changes) == 1 and changes[0].events == ("change",)
    assert 2.0 < changes[0].t <= 2.2
    last = estimates[-1]
    assert abs(last.com[2] + 0.03) < 5 * last.com_std[2]
    assert abs(last.mass - LOAD) < 5 * last.mass_std


# ---------------------------------------------------------------- bad input
def _warm(arm, **kwargs):
    est = OnlineEstimator(arm, noise_std=SIGMA, **kwargs)
    t, q, tau = constant_run(arm, Payload(LOAD), 30, seed=5)
    return est, feed(est, t, q, tau)[-1], float(t[-1]), tau[-1]


BAD_UPDATES = {
    "q NaN": (lambda t, tau: (t + DT, [np.nan, 0.7], tau), "nonfinite"),
    "q inf": (lambda t, tau: (t + DT, [0.7, np.inf], tau), "nonfinite"),
    "tau NaN": (lambda t, tau: (t + DT, POS_45_45, [np.nan, 0.3]), "nonfinite"),
    "tau -inf": (lambda t, tau: (t + DT, POS_45_45, [0.3, -np.inf]), "nonfinite"),
    "t NaN": (lambda t, tau: (np.nan, POS_45_45, tau), "nonfinite"),
    "t backwards": (lambda t, tau: (t - DT, POS_45_45, tau), "time"),
    "t repeated": (lambda t, tau: (t, POS_45_45, tau), "time"),
    "missing joint": (lambda t, tau: (t + DT, POS_45_45[:1], tau), "malformed"),
    "extra reading": (lambda t, tau: (t + DT, POS_45_45, [*tau, 0.1]), "malformed"),
    "not a number": (lambda t, tau: (t + DT, ["a", "b"], tau), "malformed"),
}


@pytest.mark.parametrize("case", BAD_UPDATES, ids=list(BAD_UPDATES))
def test_bad_update_leaves_the_estimate(arm, case):
    make, name = BAD_UPDATES[case]
    est, before, t, tau = _warm(arm)
    after = est.update(*make(t, tau))
    assert_same_estimate(before, after)
    assert after.events == (name,)
    assert after.n_rejected == before.n_rejected + 1 and est.n_flagged == 1
    good = est.update(t + 2 * DT, POS_45_45, tau)  # and it carries on
    assert good.n_samples == before.n_samples + 1 and good.events == ()


@pytest.mark.parametrize("where", ["v", "a"])
def test_nonfinite_velocity_or_acceleration(arm, where):
    est, before, t, tau = _warm(arm)
    after = est.update(t + DT, POS_45_45, tau, **{where: [0.0, np.nan]})
    assert_same_estimate(before, after)
    assert after.events == ("nonfinite",) and est.n_flagged == 1


def test_base_that_is_not_a_base_motion(arm):
    est, before, t, tau = _warm(arm)
    after = est.update(t + DT, POS_45_45, tau, base=HOVER)  # a vector, not one
    assert_same_estimate(before, after)
    assert after.events == ("malformed",) and est.n_flagged == 1


def test_saturated_reading(arm):
    est, before, t, tau = _warm(arm, saturation=[2.5 * 1023 / 1024, 1.8 * 1023 / 1024])
    after = est.update(t + DT, POS_45_45, [tau[0], 1.8 * 1023 / 1024])
    assert_same_estimate(before, after)
    assert after.events == ("saturated",) and est.n_flagged == 1


@pytest.mark.parametrize(
    "base, bit",
    [
        ([np.nan] + HOVER[1:].tolist(), EVENT_NONFINITE),
        (HOVER[:10].tolist() + [0.0, np.inf, 0.0], EVENT_NONFINITE),
        ([0.0, 0.0, 0.0, 0.5] + HOVER[4:].tolist(), EVENT_QUATERNION),
    ],
    ids=["quaternion NaN", "acceleration inf", "quaternion not unit"],
)
def test_bad_base_vector_in_the_function(arm, base, bit):
    # A BaseMotion cannot hold these: the FMU's raw input can.
    est, before, t, tau = _warm(arm)
    lay = input_layout(arm.nq)
    x = np.zeros(lay.size)
    x[lay.t], x[lay.q], x[lay.tau], x[lay.base] = t + DT, POS_45_45, tau, base
    state = est.state
    state_next, out = (
        np.asarray(r).ravel() for r in est.step_function(state, x, est.params)
    )
    expected = state.copy()
    expected[STATE.n_flagged] += 1
    np.testing.assert_array_equal(state_next, expected)
    assert event_names(int(out[OUTPUT.events])) == event_names(bit)
    np.testing.assert_array_equal(out[OUTPUT.theta], [before.mass, *before.com])


def test_recording_saturated_samples_are_flagged(arm):
    t, q, tau = constant_run(arm, Payload(LOAD), 40, seed=9)
    saturated = np.zeros((40, 2), bool)
    saturated[25, 1] = True
    estimates = OnlineEstimator(arm, noise_std=SIGMA).run(
        Recording(t=t, q=q, tau=tau, saturated=saturated)
    )
    assert estimates[25].events == ("saturated",)
    assert_same_estimate(estimates[24], estimates[25])
    assert estimates[-1].n_samples == 39 and estimates[-1].extras["n_flagged"] == 1


# ------------------------------------------------------- one step function
def test_class_equals_the_raw_function(arm):
    # The wrapper adds no arithmetic: stepping the casadi Function by hand
    # (DM in, DM out) gives the very same numbers, bad samples included.
    t, q, tau = constant_run(arm, Payload(0.0), 60, seed=3)
    tau[30:] += arm.joint_torques(POS_45_45, payload=Payload(LOAD)) - arm.joint_torques(
        POS_45_45
    )
    q[10, 0], t[20] = np.nan, t[19]  # one non-finite, one repeated time
    base = BaseMotion.tilted(0.05, -0.1)
    est = OnlineEstimator(arm, noise_std=SIGMA)
    fn, params = est.step_function, ca.DM(est.params)
    state = ca.DM(initial_state(est.params, arm.nq))
    lay = input_layout(arm.nq)
    for k in range(len(t)):
        e = est.update(t[k], q[k], tau[k], base=base)
        x = np.zeros(lay.size)
        x[lay.t], x[lay.q], x[lay.tau], x[lay.base] = (
            t[k],
            q[k],
            tau[k],
            base.as_vector(),
        )
        state, out = fn(state, x, params)
        o = np.asarray(out).ravel()
        np.testing.assert_array_equal(np.asarray(state).ravel(), est.state)
        np.testing.assert_array_equal([e.mass, *e.com], o[OUTPUT.theta])
        np.testing.assert_array_equal([e.mass_std, *e.com_std], o[OUTPUT.std])
        np.testing.assert_array_equal(e.covariance.ravel(), o[OUTPUT.covariance])
        assert e.events == event_names(int(o[OUTPUT.events]))
        assert (e.valid, e.settled) == (o[OUTPUT.valid] == 1, o[OUTPUT.settled] == 1)
    assert est.n_flagged == 2 and est.estimate.extras["n_changes"] == 1


def test_fallback_without_function_buffer_is_the_same(arm):
    # CasADi builds without Function.buffer() evaluate through DM calls.
    from estimator import online_estimator

    est = OnlineEstimator(arm, noise_std=SIGMA)
    args = (est.state, np.zeros(input_layout(arm.nq).size), np.array(est.params))
    args[1][input_layout(arm.nq).base] = HOVER
    fast = (np.zeros(STATE.size), np.zeros(OUTPUT.size))
    slow = (np.zeros(STATE.size), np.zeros(OUTPUT.size))
    keep, evaluate = online_estimator._evaluator(est.step_function, args, fast)
    _, evaluate_dm = online_estimator._evaluator(est.step_function, args, slow, False)
    evaluate()
    evaluate_dm()
    assert keep is not None
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(a, b)


def test_run_equals_update(arm):
    t, q, tau = constant_run(arm, Payload(LOAD), 50, seed=4)
    by_run = OnlineEstimator(arm, noise_std=SIGMA).run(Recording(t=t, q=q, tau=tau))
    by_update = feed(OnlineEstimator(arm, noise_std=SIGMA), t, q, tau)
    for a, b in zip(by_run, by_update, strict=True):
        assert_same_estimate(a, b)


def test_reset_forgets(arm):
    est, _, _, tau = _warm(arm)
    est.reset()
    assert est.n_accepted == est.n_rejected == est.n_flagged == 0
    assert np.isnan(est.estimate.mass) and np.isnan(est.estimate.t)
    assert est.update(0.0, POS_45_45, tau).n_samples == 1


# ----------------------------------------------------------- noise, gate
def test_friction_band_is_not_overconfident(arm):
    # A servo stuck at 0.8 × its friction band on joint 1: declaring the band
    # (variance f²/3) must never make the reported std smaller than
    # pretending there is no friction.
    friction = 0.03  # [N·m], inside the 0.02–0.09 N·m of Dynamixel-class servos
    t, q, tau = constant_run(arm, Payload(LOAD), 500, seed=8)
    tau[:, 0] += 0.8 * friction
    calibration = {
        name: ServoCalibration(friction=friction) for name in arm.joint_names
    }
    with_band = feed(OnlineEstimator(arm, calibration, noise_std=SIGMA), t, q, tau)
    without = feed(OnlineEstimator(arm, noise_std=SIGMA), t, q, tau)
    for a, b in zip(with_band, without, strict=True):
        assert a.mass_std >= b.mass_std
    errors = [abs(e.mass - LOAD) / e.mass_std for e in (with_band[-1], without[-1])]
    assert errors[0] < errors[1]


def test_gate_is_chi2_at_three_sigma(arm):
    assert chi2_quantile(2, 0.9973) == pytest.approx(-2 * math.log(0.0027), rel=1e-12)
    est = OnlineEstimator(arm)
    gate = est.params[param_layout(arm.nq).gate]
    assert gate == pytest.approx(11.83, abs=5e-3)
    stats = pytest.importorskip("scipy.stats")
    for dof in range(1, 8):
        assert chi2_quantile(dof, 0.9973) == pytest.approx(
            stats.chi2.ppf(0.9973, dof), rel=1e-9
        )


def test_bad_configuration_raises(arm):
    with pytest.raises(InvalidInput):
        OnlineEstimator(arm, {"elbow": ServoCalibration()})
    with pytest.raises(InvalidInput):
        OnlineEstimator(arm, noise_std=0.0)
    with pytest.raises(InvalidInput):
        OnlineEstimator(arm, saturation=[1.0])
    with pytest.raises(InvalidInput):
        OnlineEstimator(arm, valid_std=-1.0)
    with pytest.raises(TypeError):
        OnlineEstimator(arm, no_such_knob=1.0)

"""OnlineEstimator and its one CasADi step function, on the paper's arm.

Data come from Pinocchio (``ArmModel.joint_torques``) with seeded Gaussian
torque noise. Tolerances come from the statistics of that noise or from
float64 round-off, as each test says; the one design margin (the pose
tour's std ratio, a deterministic number: P does not depend on the data)
says so where it is checked.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
from estimator_data import motion_signs

from dynamics import ArmModel, BaseMotion, InvalidInput, Payload, ServoCalibration
from estimator import OnlineEstimator, Recording
from estimator.online.estimator import _evaluator
from estimator.online.layout import (
    EVENT_NONFINITE,
    EVENT_QUATERNION,
    OUTPUT,
    event_names,
    initial_state,
    input_layout,
    param_layout,
    state_layout,
)
from estimator.online.tuning import chi2_quantile

RATE = 50.0  # [Hz], the paper's loop
DT = 1.0 / RATE
SIGMA = 0.005  # [N·m] torque noise of the grasp, spike and false-alarm tests
POS_45_45 = np.radians([45.0, 45.0])
LOAD = 0.273  # [kg], the paper's series B object
HOVER = BaseMotion.hover().as_vector()
FRICTION = 0.03  # [N·m], inside the 0.02–0.09 N·m of Dynamixel-class servos


#: [N·m] Coulomb friction of the MX-28 (joint 1) and AX-18A (joint 2), as
#: cosim.servo_model fits them to the paper; unequal, so that at POS(45, 45)
#: they bias the mass and not only m·cz (see test_direction_term_...).
COULOMB = np.array([0.0206, 0.0147])


def with_friction(arm, friction=FRICTION):
    """A calibration declaring the same Coulomb band on every joint."""
    return {name: ServoCalibration(friction=friction) for name in arm.joint_names}


def with_coulomb(arm, coulomb=COULOMB, friction=0.0):
    """A calibration with the direction term ``coulomb`` (nq,) per joint."""
    return {
        name: ServoCalibration(coulomb=c, friction=friction)
        for name, c in zip(arm.joint_names, coulomb, strict=True)
    }


def feed(est, t, q, tau):
    """Update over rows; returns the list of estimates."""
    return [est.update(tk, qk, tauk) for tk, qk, tauk in zip(t, q, tau, strict=True)]


def constant_run(arm, payload, n, seed, q=POS_45_45):
    """n samples at one pose with seeded noise: t, q, tau."""
    rng = np.random.default_rng(seed)
    tau = arm.joint_torques(q, payload=payload) + rng.normal(0.0, SIGMA, (n, 2))
    return np.arange(n) * DT, np.tile(q, (n, 1)), tau


#: The PayloadEstimate fields a flagged sample does change (or may: extras).
CHANGED_WHEN_FLAGGED = {"n_rejected", "events", "extras"}


def fields_of(e):
    """Every field that must not change when a sample is flagged."""
    return {
        f.name: getattr(e, f.name)
        for f in dataclasses.fields(e)
        if f.name not in CHANGED_WHEN_FLAGGED
    }


def assert_same_estimate(a, b):
    for (name, x), y in zip(fields_of(a).items(), fields_of(b).values(), strict=True):
        np.testing.assert_array_equal(x, y, err_msg=name)  # NaN == NaN here


def raw_input(nq, t, q, tau, base=HOVER):
    """The step function's input vector x of one sample (base: a raw vector)."""
    lay = input_layout(nq)
    x = np.zeros(lay.size)
    x[lay.t], x[lay.q], x[lay.tau], x[lay.base] = t, q, tau, base
    return x


def raw_step(est, state, x):
    """One call of ``est``'s step function on numpy arrays: (state', output)."""
    return tuple(np.asarray(r).ravel() for r in est.step_function(state, x, est.params))


# ---------------------------------------------------------------- accuracy
def test_noise_free_poses_converge_and_tool_y_is_unknown(paper_arm):
    # Noise-free data are consistent, so the error decays geometrically; a
    # small assumed σ shortens the filter's memory √(R/Q) and with it the
    # time to forget the prior. 1e-6 relative is far above round-off.
    payload = Payload(0.2, (0.01, 0.0, -0.02))
    poses = np.radians([(45, 45), (30, 60), (60, 10)])
    est = OnlineEstimator(paper_arm, noise_std=1e-3)
    for k in range(600):
        q = poses[k % 3]
        e = est.update(k * DT, q, paper_arm.joint_torques(q, payload=payload))
    np.testing.assert_allclose(e.mass, 0.2, rtol=1e-6)
    np.testing.assert_allclose(e.com[[0, 2]], [0.01, -0.02], rtol=1e-6)
    # the joint axes are along tool y: that offset never loads a joint
    assert np.isnan(e.com[1]) and np.isnan(e.com_std[1])
    assert e.identifiable.tolist() == [True, True, False, True]
    assert np.isnan(e.covariance[2]).all() and np.isnan(e.covariance[:, 2]).all()
    assert np.isfinite(e.covariance[np.ix_([0, 1, 3], [0, 1, 3])]).all()
    assert e.valid and e.settled and e.events == ()
    assert est.n_accepted == 600 and est.n_rejected == 0 and est.n_flagged == 0


def test_moving_arm_on_a_moving_base(paper_arm):
    # Tilt, rotation, base and joint accelerations all enter through the twin.
    # The payload sits at the tool origin, so the neglected inertia columns
    # (m(|c|² 1 − c cᵀ) about that origin) are zero and the data stay exact.
    rng = np.random.default_rng(21)
    payload = Payload(0.25)
    est = OnlineEstimator(paper_arm, noise_std=1e-3)
    for k in range(300):
        quat = np.r_[rng.normal(0.0, 0.1, 3), 1.0]
        base = BaseMotion(quat / np.linalg.norm(quat), *rng.normal(0.0, 1.0, (3, 3)))
        q, v, a = rng.uniform(0.2, 1.2, 2), rng.normal(0, 1, 2), rng.normal(0, 3, 2)
        tau = paper_arm.joint_torques(q, v, a, base, payload)
        e = est.update(k * DT, q, tau, v, a, base)
    np.testing.assert_allclose(e.mass, 0.25, rtol=1e-6)
    np.testing.assert_allclose(e.com, 0.0, atol=1e-8)  # [m]
    # a rotating base swings a tool-y offset (α × c, ω × (ω × c)) into forces
    # with a lever about the joint axes: unlike in hover, it is determined
    assert e.identifiable.all() and est.n_accepted == 300


def test_one_pose_cannot_separate_the_in_plane_offset(paper_arm):
    # At POS(45, 45) α + β = 90°: the tool x offset has no lever, and at
    # POS(0, 90) sin α = 0: mass and offset are one combination (τ1 = τ2).
    payload = Payload(0.2, (0.01, 0.0, -0.02))
    est = OnlineEstimator(paper_arm, noise_std=SIGMA)
    e = feed(est, *constant_run(paper_arm, payload, 200, seed=1))[-1]
    assert e.identifiable.tolist() == [True, False, False, True]
    assert abs(e.mass - 0.2) < 5 * e.mass_std
    est = OnlineEstimator(paper_arm, noise_std=SIGMA)
    e = feed(est, *constant_run(paper_arm, payload, 200, 2, np.radians([0, 90])))[-1]
    assert not e.identifiable.any() and np.isnan(e.mass) and not e.valid


def test_grasp_and_release_are_detected_fast(paper_arm):
    # 2 s empty, 2 s holding 0.273 kg, 2 s empty. A change is gated at first;
    # the CUSUM fires on its third sample (40 ms). After the reset the mass
    # std per sample is ≈ 14 g (√2 σ over the 0.51 m²/s² difference of
    # g·lever, g times 5.2 cm), so 8 samples give 5 g: 5 % of 0.273 kg
    # (13.7 g) is 2.8σ at 0.2 s, more later.
    n = 100
    empty, loaded = Payload(0.0), Payload(LOAD)
    parts = [
        constant_run(paper_arm, p, n, s)
        for p, s in ((empty, 1), (loaded, 2), (empty, 3))
    ]
    t = np.arange(3 * n) * DT
    q = np.vstack([p[1] for p in parts])
    tau = np.vstack([p[2] for p in parts])
    est = OnlineEstimator(paper_arm, noise_std=SIGMA)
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


def test_no_false_alarm_in_a_minute(paper_arm):
    # 3000 samples of an unchanged load: the CUSUM (k = 1.5σ, h = 8σ) has a
    # mean run to false alarm of ~1e11 samples. The 3σ gate rejects 0.27 %
    # (≈ 8 of 3000, sd ≈ 3): 1 % is a bound that no seed should reach.
    est = OnlineEstimator(paper_arm, noise_std=SIGMA)
    estimates = feed(est, *constant_run(paper_arm, Payload(LOAD), 3000, seed=7))
    assert all("change" not in e.events for e in estimates)
    assert est.n_rejected < 30
    assert all(e.valid for e in estimates[10:])
    assert abs(estimates[-1].mass - LOAD) < 5 * estimates[-1].mass_std


def test_spikes_are_gated(paper_arm):
    # The paper's series B: single samples with 0.3 kg worth of extra torque
    # (both signs), one a second. Each must be gated and none may count as a
    # change. A gated sample never reaches the update: mass and com stay bit
    # for bit what they were (far inside the 1 % asked).
    t, q, tau = constant_run(paper_arm, Payload(LOAD), 1000, seed=11)
    spike = paper_arm.joint_torques(
        POS_45_45, payload=Payload(0.3)
    ) - paper_arm.joint_torques(POS_45_45)
    at = np.arange(100, 1000, 50)
    tau[at] += spike * np.where(np.arange(at.size) % 2, -1.0, 1.0)[:, None]
    est = OnlineEstimator(paper_arm, noise_std=SIGMA)
    estimates = feed(est, t, q, tau)
    for k in at:
        before, after = estimates[k - 1], estimates[k]
        assert "gated" in after.events
        np.testing.assert_array_equal(after.mass, before.mass)
        np.testing.assert_array_equal(after.com, before.com)  # NaN == NaN here
    assert all("change" not in e.events for e in estimates)
    assert est.n_rejected >= at.size


def test_a_slip_is_a_change_but_not_a_grasp(paper_arm):
    # The object slides 3 cm along tool z, same mass: 16σ of torque on both
    # joints but none in τ1 − τ2, the only mass signal. The gate rejects it,
    # the run of rejections resets P (five in a row: 0.1 s), no mass event.
    parts = [
        constant_run(paper_arm, p, 100, s)
        for p, s in ((Payload(LOAD), 1), (Payload(LOAD, (0, 0, -0.03)), 2))
    ]
    est = OnlineEstimator(paper_arm, noise_std=SIGMA)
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
def _warm(arm, calibration=None, **kwargs):
    est = OnlineEstimator(arm, calibration, noise_std=SIGMA, **kwargs)
    t, q, tau = constant_run(arm, Payload(LOAD), 30, seed=5)
    return est, feed(est, t, q, tau)[-1], float(t[-1]), tau[-1]


#: [N·m] the load registers' full scale, 1023/1024 of each servo's stall torque
SATURATION = [2.5 * 1023 / 1024, 1.8 * 1023 / 1024]


def call(*args, **kwargs):
    """OnlineEstimator.update's arguments, as (args, kwargs)."""
    return args, kwargs


#: A bad sample after the last good one at (t, tau), and the event it raises.
BAD_UPDATES = {
    "q NaN": (lambda t, tau: call(t + DT, [np.nan, 0.7], tau), "nonfinite"),
    "q inf": (lambda t, tau: call(t + DT, [0.7, np.inf], tau), "nonfinite"),
    "tau NaN": (lambda t, tau: call(t + DT, POS_45_45, [np.nan, 0.3]), "nonfinite"),
    "tau -inf": (lambda t, tau: call(t + DT, POS_45_45, [0.3, -np.inf]), "nonfinite"),
    "t NaN": (lambda t, tau: call(np.nan, POS_45_45, tau), "nonfinite"),
    "v NaN": (
        lambda t, tau: call(t + DT, POS_45_45, tau, v=[0.0, np.nan]),
        "nonfinite",
    ),
    "a NaN": (
        lambda t, tau: call(t + DT, POS_45_45, tau, a=[0.0, np.nan]),
        "nonfinite",
    ),
    "t backwards": (lambda t, tau: call(t - DT, POS_45_45, tau), "time"),
    "t repeated": (lambda t, tau: call(t, POS_45_45, tau), "time"),
    "missing joint": (lambda t, tau: call(t + DT, POS_45_45[:1], tau), "malformed"),
    "extra reading": (lambda t, tau: call(t + DT, POS_45_45, [*tau, 0.1]), "malformed"),
    "not a number": (lambda t, tau: call(t + DT, ["a", "b"], tau), "malformed"),
    "base a vector": (  # a raw base vector, not a BaseMotion
        lambda t, tau: call(t + DT, POS_45_45, tau, base=HOVER),
        "malformed",
    ),
    "saturated": (
        lambda t, tau: call(t + DT, POS_45_45, [tau[0], SATURATION[1]]),
        "saturated",
    ),
}


@pytest.mark.parametrize("bad", BAD_UPDATES)
def test_bad_update_leaves_the_estimate(paper_arm, bad):
    make, name = BAD_UPDATES[bad]
    # the register limits are declared where the sample reaches one
    warm = {"saturation": SATURATION} if name == "saturated" else {}
    est, before, t, tau = _warm(paper_arm, **warm)
    args, kwargs = make(t, tau)
    after = est.update(*args, **kwargs)
    assert_same_estimate(before, after)
    assert after.events == (name,)
    assert after.n_rejected == before.n_rejected + 1 and est.n_flagged == 1
    good = est.update(t + 2 * DT, POS_45_45, tau)  # and it carries on
    assert good.n_samples == before.n_samples + 1 and good.events == ()


@pytest.mark.parametrize(
    "base, bit",
    [
        ([np.nan] + HOVER[1:].tolist(), EVENT_NONFINITE),
        (HOVER[:10].tolist() + [0.0, np.inf, 0.0], EVENT_NONFINITE),
        ([0.0, 0.0, 0.0, 0.5] + HOVER[4:].tolist(), EVENT_QUATERNION),
    ],
    ids=["quaternion NaN", "acceleration inf", "quaternion not unit"],
)
def test_bad_base_vector_in_the_function(paper_arm, base, bit):
    # A BaseMotion cannot hold these: the FMU's raw input can. Friction is
    # declared so that C, q_ref and the draw's means are live and must stay.
    est, before, t, tau = _warm(paper_arm, with_friction(paper_arm))
    st = state_layout(paper_arm.nq)
    assert np.abs(est.state[st.cross_covariance]).max() > 1e-5
    assert est.state[st.draw_samples] == 30
    state = est.state
    state_next, out = raw_step(
        est, state, raw_input(paper_arm.nq, t + DT, POS_45_45, tau, base)
    )
    expected = state.copy()
    expected[st.n_flagged] += 1
    np.testing.assert_array_equal(state_next, expected)
    assert event_names(int(out[OUTPUT.events])) == event_names(bit)
    np.testing.assert_array_equal(out[OUTPUT.theta], [before.mass, *before.com])


def test_recording_saturated_samples_are_flagged(paper_arm):
    t, q, tau = constant_run(paper_arm, Payload(LOAD), 40, seed=9)
    saturated = np.zeros((40, 2), bool)
    saturated[25, 1] = True
    estimates = OnlineEstimator(paper_arm, noise_std=SIGMA).run(
        Recording(t=t, q=q, tau=tau, saturated=saturated)
    )
    assert estimates[25].events == ("saturated",)
    assert_same_estimate(estimates[24], estimates[25])
    assert estimates[-1].n_samples == 39 and estimates[-1].extras["n_flagged"] == 1


# ------------------------------------------------------- one step function
@pytest.mark.parametrize(
    "friction, coulomb",
    [(0.0, 0.0), (FRICTION, 0.0), (0.0, 1.0), (FRICTION, 1.0)],
    ids=["plain", "friction", "coulomb", "both"],
)
def test_class_equals_the_raw_function(paper_arm, friction, coulomb):
    # The wrapper adds no arithmetic: stepping the casadi Function by hand
    # (DM in, DM out) gives the very same numbers, bad samples included. The
    # arm moves (joint 1 up, joint 2 down, then back) in steps of 0.25°
    # (4.4 mrad, under motion_threshold one by one, over it two at a time),
    # so d changes sign and q_last lags behind q as motion_signs says.
    rng = np.random.default_rng(3)
    steps = np.zeros((60, 2))
    steps[12:17], steps[42:47] = np.radians([0.25, -0.25]), np.radians([-0.25, 0.25])
    q = POS_45_45 + np.cumsum(steps, axis=0)
    # the flagged samples (10 and 20, below) hold still, so the reference
    # over all rows is that over the processed ones
    d, q_last = motion_signs(q)
    assert d[15].tolist() == [1, -1] and d[46].tolist() == [-1, 1]
    assert (q_last[16] != q[16]).all()  # its last step was under the threshold
    base = BaseMotion.tilted(0.05, -0.1)
    load = [Payload(LOAD if k >= 30 else 0.0) for k in range(60)]
    tau = np.array(
        [
            paper_arm.joint_torques(qk, base=base, payload=p)
            for qk, p in zip(q, load, strict=True)
        ]
    )
    tau += coulomb * COULOMB * d + rng.normal(0.0, SIGMA, (60, 2))
    t = np.arange(60) * DT
    q[10, 0], t[20] = np.nan, t[19]  # one non-finite, one repeated time
    calibration = with_coulomb(paper_arm, coulomb * COULOMB, friction)
    est = OnlineEstimator(paper_arm, calibration, noise_std=SIGMA)
    fn, params = est.step_function, ca.DM(est.params)
    state = ca.DM(initial_state(est.params, paper_arm.nq))
    st = state_layout(paper_arm.nq)
    for k in range(len(t)):
        e = est.update(t[k], q[k], tau[k], base=base)
        x = raw_input(paper_arm.nq, t[k], q[k], tau[k], base.as_vector())
        state, out = fn(state, x, params)
        o = np.asarray(out).ravel()
        np.testing.assert_array_equal(np.asarray(state).ravel(), est.state)
        np.testing.assert_array_equal([e.mass, *e.com], o[OUTPUT.theta])
        np.testing.assert_array_equal([e.mass_std, *e.com_std], o[OUTPUT.std])
        np.testing.assert_array_equal(e.covariance.ravel(), o[OUTPUT.covariance])
        assert e.events == event_names(int(o[OUTPUT.events]))
        assert (e.valid, e.settled) == (o[OUTPUT.valid] == 1, o[OUTPUT.settled] == 1)
        np.testing.assert_array_equal(est.state[st.q_last], q_last[k])
        np.testing.assert_array_equal(est.state[st.last_motion], d[k])
    assert est.n_flagged == 2 and est.estimate.extras["n_changes"] == 1


def test_fallback_without_function_buffer_is_the_same(paper_arm):
    # CasADi builds without Function.buffer() evaluate through DM calls. At
    # POS(45, 45) holding the load the regressor is live and every step moves
    # the state, so both paths do the filter's arithmetic (not zeros) over
    # ten steps, each from the state the last one left, bit for bit as
    # update's.
    est = OnlineEstimator(paper_arm, noise_std=SIGMA)
    reference = OnlineEstimator(paper_arm, noise_std=SIGMA)
    state, x = est.state, np.zeros(input_layout(paper_arm.nq).size)
    args = (state, x, np.array(est.params))
    size = state_layout(paper_arm.nq).size
    fast = (np.zeros(size), np.zeros(OUTPUT.size))
    slow = (np.zeros(size), np.zeros(OUTPUT.size))
    keep, evaluate = _evaluator(est.step_function, args, fast)
    _, evaluate_dm = _evaluator(est.step_function, args, slow, False)
    assert keep is not None
    for k, (tk, qk, tauk) in enumerate(
        zip(*constant_run(paper_arm, Payload(LOAD), 10, seed=6), strict=True)
    ):
        x[:] = raw_input(paper_arm.nq, tk, qk, tauk)  # in place: bound memory
        evaluate()
        evaluate_dm()
        for a, b in zip(fast, slow, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"step {k}")
        reference.update(tk, qk, tauk)
        np.testing.assert_array_equal(fast[0], reference.state, err_msg=f"step {k}")
        assert not np.array_equal(fast[0], state)
        state[:] = fast[0]


def test_run_equals_update(paper_arm):
    t, q, tau = constant_run(paper_arm, Payload(LOAD), 50, seed=4)
    by_run = OnlineEstimator(paper_arm, noise_std=SIGMA).run(
        Recording(t=t, q=q, tau=tau)
    )
    by_update = feed(OnlineEstimator(paper_arm, noise_std=SIGMA), t, q, tau)
    for a, b in zip(by_run, by_update, strict=True):
        assert_same_estimate(a, b)


def test_reset_forgets(paper_arm):
    est, _, _, tau = _warm(paper_arm)
    est.reset()
    assert est.n_accepted == est.n_rejected == est.n_flagged == 0
    assert np.isnan(est.estimate.mass) and np.isnan(est.estimate.t)
    assert est.update(0.0, POS_45_45, tau).n_samples == 1


# ------------------------------------------------ friction: a consider bias
NOISE = 0.002  # [N·m] white torque noise of the friction tests, well under it


def _assert_filter_state(state, st, nq, x, cov, cross, q_ref, cov_rtol=1e-8) -> None:
    """The step function's state equals the numpy reference filter's.

    Round-off only: the step forms P and C in Joseph form, the reference as
    written, so they differ by float64 round-off over the tour's updates
    (``cov_rtol``, the caller's, for P and C); q_ref is copied: exact.
    """
    np.testing.assert_allclose(state[st.pi], x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        state[st.covariance].reshape(4, 4), cov, rtol=cov_rtol, atol=1e-15
    )
    np.testing.assert_allclose(
        state[st.cross_covariance].reshape(4, nq), cross, rtol=cov_rtol, atol=1e-15
    )
    np.testing.assert_array_equal(state[st.q_ref], q_ref)


def numpy_filter(arm, params, samples, consider=True):
    """The filter's update in numpy, each sample accepted: [(π4, P, C, q_ref)].

    ``consider=False`` is a textbook Kalman filter (S = H P Hᵀ + Rσ,
    P ← (I − K H) P, no bias at all); ``consider=True`` the Schmidt–Kalman
    equations as written (P ← P − K (H P + Cᵀ), not the step's Joseph form)
    with C ← 0 and q_ref ← q when a joint has moved by more than the
    decorrelation. Both predict as the step does: P += Q·dt, then each
    variance capped at the prior's by D P D (and C ← D C). Both subtract the
    direction term d·coulomb, d updated before it is used as
    :func:`motion_signs` does (a Schmitt trigger; the params' coulomb and
    motion_threshold). Both evaluate the arm's model with each joint at its
    mean since it last moved (d set) or the bias re-drew, this sample in.
    """
    lay, nq = param_layout(arm.nq), arm.nq
    coulomb, d, q_last = params[lay.coulomb], np.zeros(nq), None
    x, p0 = params[lay.prior].copy(), np.diag(params[lay.prior_std] ** 2)
    rates = [params[lay.process_noise_mass]] + [params[lay.process_noise_moment]] * 3
    bias, noise = (
        np.diag(params[lay.friction] ** 2 / 3),
        np.diag(params[lay.noise_std] ** 2),
    )
    cov, cross, t_last, q_ref, out = p0.copy(), np.zeros((4, nq)), None, None, []
    for t, q, tau in samples:
        if q_last is None:
            q_last = q
        moved = np.abs(q - q_last) > params[lay.motion_threshold]
        d = np.where(moved, np.sign(q - q_last), d)
        q_last = np.where(moved, q, q_last)
        if t_last is None:
            n_rest, q_bar = np.zeros(nq), q
        n_rest = np.where(moved, 0, n_rest)
        if t_last is not None:
            cov = cov + np.diag(np.square(rates)) * (t - t_last)
        scale = np.minimum(1.0, np.sqrt(np.diag(p0) / np.diag(cov)))
        cov, cross = scale[:, None] * cov * scale, scale[:, None] * cross
        if (
            q_ref is None
            or (np.abs(q - q_ref) > params[lay.friction_decorrelation]).any()
        ):
            cross, q_ref, n_rest = np.zeros((4, nq)), q, np.zeros(nq)
        # each joint held at its mean since it last moved, this sample in
        n_rest = n_rest + 1
        q_bar = q_bar + (q - q_bar) / n_rest
        y = tau - d * coulomb - arm.joint_torques(q_bar)
        h = arm.payload_regressor(q_bar)[:, :4]
        nu = y - h @ x
        if consider:
            s = h @ cov @ h.T + h @ cross + cross.T @ h.T + bias + noise
            gain = (cov @ h.T + cross) @ np.linalg.inv(s)
            cov, cross = (
                cov - gain @ (h @ cov + cross.T),
                cross - gain @ (h @ cross + bias),
            )
        else:
            gain = cov @ h.T @ np.linalg.inv(h @ cov @ h.T + noise)
            cov = (np.eye(4) - gain @ h) @ cov
        x, cov, t_last = x + gain @ nu, 0.5 * (cov + cov.T), t
        out.append((x, cov, cross, q_ref))
    return out


def pose_tour(arm, seed, friction=FRICTION):
    """t, q, tau: 13 samples over three poses, with a 0.5° nudge of joint 1
    at the first, in two 0.25° steps (4.4 mrad, under motion_threshold and
    the friction's re-draw; 8.7 mrad together: over both), and a new draw
    in the band at each pose."""
    rng = np.random.default_rng(seed)
    degrees = [(45, 45)] * 3 + [(45.25, 45), (45.5, 45)]
    degrees += [(30, 60)] * 4 + [(60, 10)] * 4
    q = np.radians(degrees)
    draws = rng.uniform(-friction, friction, (3, 2))[[0] * 5 + [1] * 4 + [2] * 4]
    tau = np.array(
        [arm.joint_torques(qk, payload=Payload(LOAD, (0.01, 0, -0.02))) for qk in q]
    )
    return np.arange(len(q)) * DT, q, tau + draws + rng.normal(0.0, NOISE, tau.shape)


def test_friction_zero_is_a_plain_kalman_filter(paper_arm):
    # No band: B = 0, so C stays 0 and the consider equations are the plain
    # filter's; 1e-9 relative is far above the round-off of 13 updates, far
    # below any difference in the equations.
    t, q, tau = pose_tour(paper_arm, seed=1, friction=0.0)
    est = OnlineEstimator(paper_arm, noise_std=NOISE)
    reference = numpy_filter(
        paper_arm, est.params, zip(t, q, tau, strict=True), consider=False
    )
    st = state_layout(paper_arm.nq)
    for k, (x, cov, cross, q_ref) in enumerate(reference):
        assert est.update(t[k], q[k], tau[k]).events == ()
        state = est.state
        _assert_filter_state(state, st, paper_arm.nq, x, cov, cross, q_ref, 1e-9)
        assert not state[st.cross_covariance].any()  # exactly: B = 0


def test_consider_update_is_the_schmidt_kalman_filter(paper_arm):
    # With the band declared the step equals the Schmidt–Kalman equations
    # in numpy: C kept through the nudge's first 0.25° (< 6 mrad), zeroed
    # once it adds up past the threshold and at each new pose; a flagged
    # sample in between changes none of it.
    t, q, tau = pose_tour(paper_arm, seed=2)
    est = OnlineEstimator(paper_arm, with_friction(paper_arm), noise_std=NOISE)
    reference = numpy_filter(paper_arm, est.params, zip(t, q, tau, strict=True))
    st = state_layout(paper_arm.nq)
    for k, (x, cov, cross, q_ref) in enumerate(reference):
        if k == 6:
            before = est.state
            assert est.update(t[k] - 0.5 * DT, q[k], [np.nan, 0.0]).events == (
                "nonfinite",
            )
            np.testing.assert_array_equal(
                est.state[: st.n_flagged], before[: st.n_flagged]
            )
            np.testing.assert_array_equal(
                est.state[st.n_flagged + 1 :], before[st.n_flagged + 1 :]
            )
        assert est.update(t[k], q[k], tau[k]).events == ()
        state = est.state
        _assert_filter_state(state, st, paper_arm.nq, x, cov, cross, q_ref)
    assert np.abs(reference[3][2]).max() > 1e-4  # the first step kept C
    np.testing.assert_array_equal(reference[3][3], q[0])
    np.testing.assert_array_equal(reference[4][3], q[4])  # a motion: re-drawn


def test_friction_bias_is_covered_at_one_pose(paper_arm):
    # POS(45, 45) with 0.8 × the band stuck on joint 1 for 10 s. Treated as
    # white noise (the old filter) the error was +47 g at a reported 2.8 g.
    # The floor is checked, not a plateau ratio, because it is exact: with
    # infinitely many samples at one pose y − ε → H π4 + b, so the best P
    # is the posterior of π4 given H π4 + b from the prior P0 and B alone,
    # P∞ = P0 − P0 Hᵀ (H P0 Hᵀ + B)⁻¹ H P0 (with the prior: the 0.5 kg prior
    # is 1 % of the information, so pinv(H) would claim 48.2 g, not 47.6 g).
    # The filter may exceed it only by the random walk's 10 s and by the
    # noise of 500 samples: 2 %.
    rng = np.random.default_rng(8)
    tau = paper_arm.joint_torques(POS_45_45, payload=Payload(LOAD))
    tau = tau + [0.8 * FRICTION, 0.0] + rng.normal(0.0, NOISE, (500, 2))
    est = OnlineEstimator(paper_arm, with_friction(paper_arm), noise_std=NOISE)
    estimates = [est.update(k * DT, POS_45_45, tau[k]) for k in range(500)]
    last = estimates[-1]
    assert abs(last.mass - LOAD) <= 3.0 * last.mass_std
    h = paper_arm.payload_regressor(POS_45_45)[:, :4]
    p0 = np.diag(np.array(est.tuning.prior_std) ** 2)
    bias = np.eye(2) * FRICTION**2 / 3.0
    floor = p0 - p0 @ h.T @ np.linalg.solve(h @ p0 @ h.T + bias, h @ p0)
    floor_std = math.sqrt(floor[0, 0])
    assert floor_std <= last.mass_std <= 1.02 * floor_std
    assert estimates[99].mass_std >= floor_std  # never below it on the way
    assert all("change" not in e.events for e in estimates)


@pytest.mark.slow
def test_friction_averages_out_over_poses(paper_arm):
    # Four rounds of (45,45) → (30,60) → (60,10), 50 samples each, the stuck
    # value a fresh uniform draw in the band at each visit. P does not depend
    # on the data (bar gating), so the std must fall visit after visit in
    # every run; and the std must be the spread of the final errors over the
    # runs. 200 runs: the errors are sums of 24 uniform draws and noise,
    # near normal, so the sample spread's relative error is 1/√(2·199) = 5 %
    # and [0.8, 1.2] is ±4 of it; the top is 1.25 because the random walk
    # Q makes P a little conservative on purpose (the truth does not drift).
    # No run may raise a change: the bias jumps at every visit.
    # The std's fall over the tour is deterministic, not a statistic (P
    # does not depend on the data). The optimum is computed here on its own:
    # the information of the prior and of each visit's mean reading,
    # H π4 + b + ē with covariance B + R/50. An honest P cannot be below it,
    # and Q and the consider form (the bias is not estimated) keep the
    # filter's above it. Twelve independent draws bring the optimum to
    # about 1/√12 = 0.29 of one visit's std; the filter must reach 0.35, a
    # design margin of 1.2 × 1/√12 (a choice, not a derived tolerance).
    payload = Payload(LOAD, (0.01, 0.0, -0.02))
    poses = np.radians([(45, 45), (30, 60), (60, 10)])
    clean = [paper_arm.joint_torques(qk, payload=payload) for qk in poses]
    visits, per_visit, runs = 12, 50, 200
    errors, stds, history = [], [], []
    for run in range(runs):
        rng = np.random.default_rng([3, run])
        draws = rng.uniform(-FRICTION, FRICTION, (visits, 2))
        noise = rng.normal(0.0, NOISE, (visits, per_visit, 2))
        est = OnlineEstimator(paper_arm, with_friction(paper_arm), noise_std=NOISE)
        ends = []
        for v in range(visits):
            for k in range(per_visit):
                tau = clean[v % 3] + draws[v] + noise[v, k]
                e = est.update((v * per_visit + k) * DT, poses[v % 3], tau)
            ends.append(e.mass_std)
        assert e.extras["n_changes"] == 0
        errors.append(e.mass - LOAD)
        stds.append(e.mass_std)
        history.append(ends)
    assert (np.diff(history, axis=1) < 0).all()
    information = np.linalg.inv(np.diag(np.array(est.tuning.prior_std) ** 2))
    visit_cov = np.eye(2) * (FRICTION**2 / 3 + NOISE**2 / per_visit)
    optimum = []
    for v in range(visits):
        h = paper_arm.payload_regressor(poses[v % 3])[:, :4]
        information = information + h.T @ np.linalg.solve(visit_cov, h)
        optimum.append(math.sqrt(np.linalg.inv(information)[0, 0]))
    assert (np.array(history) >= optimum).all()
    assert optimum[-1] < 0.35 * optimum[0]  # the margin holds for the optimum
    assert np.mean(stds) < 0.35 * np.mean(history, axis=0)[0]  # vs one pose
    spread = np.std(errors, ddof=1)
    assert 0.8 <= np.mean(stds) / spread <= 1.25
    assert abs(np.mean(errors)) < 4.0 * spread / math.sqrt(runs)


def test_friction_grasp_release_and_no_false_alarm(paper_arm):
    # The band declared and a reading stuck in it: the grasp and release are
    # still found within 0.2 s (a 0.273 kg step is ~8× the band in τ1 − τ2),
    # and a minute holding still, on a hovering or a swaying base, raises
    # nothing: between re-draws the CUSUM sees the friction-free difference
    # of each reading from the draw's mean (corrected by (H − H̄) π̂ for the
    # sway), not the stuck bias again.
    stuck = np.array([0.02, -0.01])  # [N·m], inside ±0.03
    parts = [
        constant_run(paper_arm, Payload(m), 100, s)
        for m, s in ((0, 1), (LOAD, 2), (0, 3))
    ]
    t, q = np.arange(300) * DT, np.vstack([p[1] for p in parts])
    tau = np.vstack([p[2] for p in parts]) + stuck
    est = OnlineEstimator(paper_arm, with_friction(paper_arm), noise_std=SIGMA)
    st, lay = state_layout(paper_arm.nq), param_layout(paper_arm.nq)
    changes = []
    for k in range(300):
        e = est.update(t[k], q[k], tau[k])
        if "change" in e.events:
            # reset to P0 with C ← 0, then this sample: C = −K0 B exactly
            h = paper_arm.payload_regressor(q[k])[:, :4]
            p0 = np.diag(est.params[lay.prior_std] ** 2)
            bias = np.diag(est.params[lay.friction] ** 2 / 3)
            s = h @ p0 @ h.T + bias + np.diag(est.params[lay.noise_std] ** 2)
            cross = est.state[st.cross_covariance].reshape(4, paper_arm.nq)
            np.testing.assert_allclose(
                cross, -p0 @ h.T @ np.linalg.solve(s, bias), rtol=1e-9, atol=1e-15
            )
            changes.append((e.t, e.events))
        if k == 199:
            assert abs(e.mass - LOAD) <= 3.0 * e.mass_std
    assert len(changes) == 2
    assert "grasp" in changes[0][1] and 2.0 < changes[0][0] <= 2.2
    assert "release" in changes[1][1] and 4.0 < changes[1][0] <= 4.2
    rng = np.random.default_rng(7)
    for sway in (0.0, 0.1):  # [rad] amplitude of a 0.3 Hz pitch sway
        est = OnlineEstimator(paper_arm, with_friction(paper_arm), noise_std=NOISE)
        for k in range(3000):
            base = BaseMotion.tilted(0.5 * sway, sway * math.sin(2.0 * k * DT))
            tau = paper_arm.joint_torques(POS_45_45, base=base, payload=Payload(LOAD))
            tau = tau + stuck + rng.normal(0.0, NOISE, 2)
            e = est.update(k * DT, POS_45_45, tau, base=base)
            assert "change" not in e.events
        assert est.n_rejected < 30  # 0.27 % of 3000 ≈ 8 (see above)
        # swaying, the floor can pass "identifiable" (prior std / 10 = 50 g)
        # and the output says NaN: so read π4 and P from the state
        state = est.state
        std = math.sqrt(state[st.covariance][0])
        assert abs(state[st.pi][0] - LOAD) <= 3.0 * std
        assert e.identifiable[0] == (std < 0.05)


# ------------------------------------- friction: the direction term
#: [rad] step of a slow approach (0.2 rad/s at 50 Hz): under the default
#: motion_threshold (6 mrad), two of them over it
CREEP = 0.004


def approach(arm, sides, n_hold=250, seed=0):
    """t, q, tau: POS(45, 45) approached over 6 samples, CREEP apart (0.024
    rad in all), joint j from below (``sides[j]`` = +1: q rises to it) or
    above (−1), then held for n_hold samples: d is set on every second step,
    the last landing on the pose (so q_last ends there). A real servo's
    readings: the load torque plus side·F_c on every sample (the gear
    friction acts against the motion, and once at rest against the last
    one), with SIGMA white noise."""
    sides = np.asarray(sides, dtype=float)
    ramp = [POS_45_45 - sides * CREEP * (6 - k) for k in range(6)]
    q = np.vstack(ramp + [POS_45_45] * n_hold)
    rng = np.random.default_rng(seed)
    tau = np.array([arm.joint_torques(qk, payload=Payload(LOAD)) for qk in q])
    tau += sides * COULOMB + rng.normal(0.0, SIGMA, tau.shape)
    return np.arange(len(q)) * DT, q, tau


@pytest.mark.parametrize(
    "sides", [(1, 1), (-1, -1), (1, -1)], ids=["from below", "from above", "mixed"]
)
def test_direction_term_removes_the_coulomb_bias(paper_arm, sides):
    # At POS(45, 45) H's mass column is g·(lever1, lever2) = (1.54, 1.03)
    # m²/s² and m·cz's is −g on both joints: an equal offset on both is all
    # m·cz, the mass sees (d1·F1 − d2·F2) / 0.51 m²/s², 11.6 g for the
    # servos' 0.0206 and 0.0147 N·m from one side (69 g mixed). Without
    # the term the estimate converges to that bias, > 8σ off; with it, to
    # the truth within 3σ. (Until a joint has moved more than
    # motion_threshold its direction is unknown to the filter, d = 0: the
    # first two samples of the creeping approach are read without the term,
    # so the samples after them may be gated, even reset the covariance,
    # before the pose's samples take over.)
    t, q, tau = approach(paper_arm, sides)
    d, _ = motion_signs(q)
    assert not d[:2].any() and (d[2:] == sides).all()
    est = OnlineEstimator(paper_arm, with_coulomb(paper_arm), noise_std=SIGMA)
    fixed = feed(est, t, q, tau)[-1]
    biased = feed(OnlineEstimator(paper_arm, noise_std=SIGMA), t, q, tau)[-1]
    h = paper_arm.payload_regressor(POS_45_45)[:, [0, 3]]  # m and m·cz
    bias = np.linalg.solve(h, np.multiply(sides, COULOMB))[0]  # [kg]
    assert abs(fixed.mass - LOAD) <= 3.0 * fixed.mass_std
    assert abs(fixed.com[2]) <= 3.0 * fixed.com_std[2]  # the truth: cz = 0
    assert abs(bias) > 8.0 * fixed.mass_std
    assert abs(biased.mass - LOAD - bias) <= 3.0 * biased.mass_std
    st = state_layout(paper_arm.nq)
    assert est.state[st.last_motion].tolist() == list(sides)
    np.testing.assert_array_equal(est.state[st.q_last], POS_45_45)


def test_without_coulomb_the_motion_history_changes_nothing(paper_arm):
    # Two arms at the same pose that differ only in how they came to it
    # (from below, above, mixed, not at all: the state's d) give the same
    # estimates, bit for bit, with coulomb 0 (the direction term is an exact
    # zero) and different ones with it. The band is declared, so C and the
    # draw's means are live too.
    t, q, tau = constant_run(paper_arm, Payload(LOAD), 80, seed=12)
    st = state_layout(paper_arm.nq)
    for coulomb, same in ((0.0, True), (1.0, False)):
        est = OnlineEstimator(
            paper_arm, with_coulomb(paper_arm, coulomb * COULOMB, FRICTION)
        )
        feed(est, t[:40], q[:40], tau[:40])
        runs = []
        for d in ([0, 0], [1, 1], [-1, -1], [1, -1]):
            state = est.state
            state[st.last_motion] = d
            outputs = []
            for k in range(40, 80):
                x = raw_input(paper_arm.nq, t[k], q[k], tau[k])
                state, out = raw_step(est, state, x)
                outputs.append(out)
            assert state[st.last_motion].tolist() == d  # no motion: d kept
            state[st.last_motion] = 0
            runs.append((state, np.array(outputs)))
        for state, outputs in runs[1:]:
            if same:
                np.testing.assert_array_equal(state, runs[0][0])
                np.testing.assert_array_equal(outputs, runs[0][1])
            else:
                assert not np.array_equal(
                    outputs[:, OUTPUT.theta], runs[0][1][:, OUTPUT.theta]
                )


def test_direction_term_in_the_consider_update(paper_arm):
    # The tour nudges joint 1 alone (0.25° up: under motion_threshold, d = 0
    # and q_last kept; 0.25° more: d = (+1, 0)), then goes to (30, 60)
    # (d = (−1, +1)) and (60, 10) (d = (+1, −1)); the readings carry d·F_c
    # besides the band's draws. The step equals the Schmidt–Kalman equations
    # in numpy on y = τ_cal − d·coulomb − τ_arm, with d updated before it is
    # used, and keeps d and q_last as motion_signs says.
    t, q, tau = pose_tour(paper_arm, seed=4)
    d, q_last = motion_signs(q)
    assert d[[3, 4, 5, 9]].tolist() == [[0, 0], [1, 0], [-1, 1], [1, -1]]
    np.testing.assert_array_equal(q_last[3], q[0])  # the first 0.25°: no motion
    tau = tau + d * COULOMB
    est = OnlineEstimator(
        paper_arm, with_coulomb(paper_arm, friction=FRICTION), noise_std=NOISE
    )
    reference = numpy_filter(paper_arm, est.params, zip(t, q, tau, strict=True))
    st = state_layout(paper_arm.nq)
    for k, (x, cov, cross, q_ref) in enumerate(reference):
        assert est.update(t[k], q[k], tau[k]).events == ()
        state = est.state
        _assert_filter_state(state, st, paper_arm.nq, x, cov, cross, q_ref)
        np.testing.assert_array_equal(state[st.q_last], q_last[k])
        np.testing.assert_array_equal(state[st.last_motion], d[k])


def test_bad_samples_leave_the_motion_state(paper_arm):
    # After an approach from below (d = +1) every kind of bad sample comes
    # with q 0.01 rad lower (over the 0.006 rad motion_threshold from
    # q_last, the pose), a motion down were it used: none may touch d or
    # q_last (nor anything else but n_flagged). A good sample there then
    # flips d; a gated one (a torque spike) still counts its motion, since
    # its q is sound and only its torque is the outlier.
    t, q, tau = approach(paper_arm, (1, 1), n_hold=30)
    est = OnlineEstimator(
        paper_arm, with_coulomb(paper_arm), noise_std=SIGMA, saturation=SATURATION
    )
    feed(est, t, q, tau)
    st = state_layout(paper_arm.nq)
    assert est.state[st.last_motion].tolist() == [1, 1]
    t_end, lower, tau_end = t[-1], POS_45_45 - 0.01, tau[-1]
    bad = {
        "nonfinite tau": (t_end + DT, lower, [np.nan, tau_end[1]]),
        "nonfinite q": (t_end + DT, [np.nan, lower[1]], tau_end),
        "repeated time": (t_end, lower, tau_end),
        "time backwards": (t_end - DT, lower, tau_end),
        "saturated": (t_end + DT, lower, [tau_end[0], SATURATION[1]]),
        "malformed": (t_end + DT, lower[:1], tau_end),
    }
    for case, sample in bad.items():
        before = est.state
        assert est.update(*sample).events != (), case
        expected = before.copy()
        expected[st.n_flagged] += 1
        np.testing.assert_array_equal(est.state, expected, err_msg=case)
    off_unit = [0.0, 0.0, 0.0, 0.5, *HOVER[4:]]  # and a base quaternion, raw
    x = raw_input(paper_arm.nq, t_end + DT, lower, tau_end, off_unit)
    state_next, _ = raw_step(est, est.state, x)
    np.testing.assert_array_equal(state_next[st.last_motion], [1, 1])
    np.testing.assert_array_equal(state_next[st.q_last], POS_45_45)
    reading = paper_arm.joint_torques(lower, payload=Payload(LOAD)) - COULOMB
    assert est.update(t_end + DT, lower, reading).events == ()
    assert est.state[st.last_motion].tolist() == [-1, -1]
    np.testing.assert_array_equal(est.state[st.q_last], lower)
    spike = paper_arm.joint_torques(POS_45_45, payload=Payload(LOAD + 0.3)) + COULOMB
    assert "gated" in est.update(t_end + 2 * DT, POS_45_45, spike).events
    assert est.state[st.last_motion].tolist() == [1, 1]
    np.testing.assert_array_equal(est.state[st.q_last], POS_45_45)


def test_motion_threshold(paper_arm):
    # A Schmitt trigger: q_last is where d was last set, and only a travel
    # of more than motion_threshold from it is a motion. With the knob at
    # 0.01 rad (not the default 6 mrad, so that it is seen to be used): the
    # first sample only sets q_last; 5 and then 4 mrad (9 mrad in all,
    # over the default) change neither d nor q_last; 3 mrad more (12 mrad)
    # set d = (+1, −1) and q_last ← q. A flicker of ±8 mrad around there
    # (16 mrad from sample to sample, so it would be a motion each time if
    # compared sample to sample) never changes d, nor q_last. The knob must
    # be > 0.
    est = OnlineEstimator(
        paper_arm, with_coulomb(paper_arm), noise_std=SIGMA, motion_threshold=0.01
    )
    assert est.params[param_layout(paper_arm.nq).motion_threshold] == 0.01
    st, sign = state_layout(paper_arm.nq), np.array([1.0, -1.0])

    def update(k, q):
        est.update(k * DT, q, paper_arm.joint_torques(q, payload=Payload(LOAD)))
        return est.state[st.last_motion].tolist(), est.state[st.q_last]

    assert update(0, POS_45_45)[0] == [0, 0]
    for k, travel in enumerate([0.005, 0.009], start=1):  # (a) under it
        d, q_last = update(k, POS_45_45 + sign * travel)
        assert d == [0, 0]
        np.testing.assert_array_equal(q_last, POS_45_45)
    moved = POS_45_45 + sign * 0.012  # (b) the small steps add up to over it
    d, q_last = update(3, moved)
    assert d == [1, -1]
    np.testing.assert_array_equal(q_last, moved)
    for k in range(4, 12):  # (c) a flicker back and forth, under it
        d, q_last = update(k, moved + sign * 0.008 * (-1) ** k)
        assert d == [1, -1]
        np.testing.assert_array_equal(q_last, moved)
    with pytest.raises(InvalidInput):  # (d)
        OnlineEstimator(paper_arm, motion_threshold=0.0)
    for field in ("rest_speed", "shaking_acceleration", "shaking_rate"):
        for bad in (0.0, -0.1, float("nan")):
            with pytest.raises(InvalidInput, match=field):
                OnlineEstimator(paper_arm, **{field: bad})


def test_layouts_grow_with_the_joints():
    # The per-joint state blocks come last: every scalar's index is the same
    # for any nq, so a monitor reading t_last or valid needs no arm.
    for nq in (1, 2, 6):
        st = state_layout(nq)
        assert st.size == 18 * nq + 36 and param_layout(nq).size == 13 * nq + 30
        # params appended since the first landed layout (which ended with
        # prior_std, 7·nq + 23 entries): its indices stand
        par = param_layout(nq)
        # spans say (start, size) whatever the size (nq = 1: gain is an int)
        assert par.spans["gain"] == (0, nq)
        assert par.spans["known_com"] == (8 * nq + 27, 3)
        assert par.spans["load_friction"] == (8 * nq + 30, nq)
        assert par.spans["hold"] == (9 * nq + 30, nq)
        assert par.spans["stribeck_exponent"] == (par.size - nq, nq)
        index = np.arange(par.size)
        assert np.ravel(index[par.gain]).tolist() == list(range(nq))
        assert index[par.prior_std].tolist() == list(range(7 * nq + 19, 7 * nq + 23))
        assert np.ravel(index[par.damping]).tolist() == list(
            range(7 * nq + 23, 8 * nq + 23)
        )
        assert index[par.rest_speed] == 8 * nq + 23
        assert index[par.shaking_acceleration] == 8 * nq + 24
        assert index[par.shaking_rate] == 8 * nq + 25
        assert st.cross_covariance == slice(36, 36 + 4 * nq)
        assert (st.t_last, st.valid, st.draw_samples) == (22, 31, 35)
        # the direction term's blocks, then the held kinematics were
        # appended: older indices stand
        assert st.draw_regressor.stop == st.size - 8 * nq
        assert [b[0] for b in st.blocks[-4:]] == [
            "q_last",
            "last_motion",
            "rest_kinematics",
            "rest_samples",
        ]


# ----------------------------------------------------------- noise, gate
#: χ² quantiles at 0.9973 for dof = 1 … 7: scipy's values
#: (``scipy.stats.chi2.ppf(0.9973, dof)``, scipy 1.17.1), written out
#: because scipy is not a dependency. The bisection runs to machine
#: precision; 1e-9 relative leaves room for the round-off of the
#: closed-form survival function it inverts.
CHI2_9973 = (
    8.999861956749672,  # scipy's value, dof 1
    11.82900701194368,  # scipy's value, dof 2
    14.1562525005409,  # scipy's value, dof 3
    16.251171152210564,  # scipy's value, dof 4
    18.205136741736066,  # scipy's value, dof 5
    20.061901972375512,  # scipy's value, dof 6
    21.84639107125362,  # scipy's value, dof 7
)


def test_gate_is_chi2_at_three_sigma(paper_arm):
    assert chi2_quantile(2, 0.9973) == pytest.approx(-2 * math.log(0.0027), rel=1e-12)
    est = OnlineEstimator(paper_arm)
    gate = est.params[param_layout(paper_arm.nq).gate]
    assert gate == pytest.approx(11.83, abs=5e-3)
    for dof, reference in enumerate(CHI2_9973, start=1):
        assert chi2_quantile(dof, 0.9973) == pytest.approx(reference, rel=1e-9)


def test_bad_configuration_raises(paper_arm):
    with pytest.raises(InvalidInput):
        OnlineEstimator(paper_arm, {"elbow": ServoCalibration()})
    with pytest.raises(InvalidInput):
        OnlineEstimator(paper_arm, noise_std=0.0)
    with pytest.raises(InvalidInput):
        OnlineEstimator(paper_arm, saturation=[1.0])
    with pytest.raises(InvalidInput):
        OnlineEstimator(paper_arm, valid_std=-1.0)
    with pytest.raises(TypeError):
        OnlineEstimator(paper_arm, no_such_knob=1.0)


def test_once_valid_the_online_mass_is_never_nan(paper_arm):
    # a grasp: the change detector resets the filter, whose mass is then
    # undetermined until the poses pin it again; meanwhile it holds the last
    # one, not valid, and says so (issue 13)
    poses = np.radians([(45, 45), (30, 60), (60, 10)])
    rng = np.random.default_rng(1)
    est = OnlineEstimator(paper_arm, noise_std=2e-3)
    out = []
    for k in range(600):
        q = poses[(k // 10) % 3]
        payload = Payload(0.2 if k < 300 else 0.4, (0.01, 0.0, -0.02))
        tau = paper_arm.joint_torques(q, payload=payload)
        out.append(est.update(k * DT, q, tau + 2e-3 * rng.standard_normal(2)))
    start = next(k for k, e in enumerate(out) if e.valid)
    after = out[start:]
    assert all(np.isfinite(e.mass) and np.isfinite(e.mass_std) for e in after)
    held = [e for e in after if "held" in e.events]
    # at the change the reset leaves components undetermined: held, and the
    # estimate not valid (later a held centre of mass may sit beside a
    # valid mass again)
    assert held and not held[0].valid and "change" in held[0].events
    # each centre-of-mass component, once determined, stays a number too
    for axis in (0, 2):
        known = [np.isfinite(e.com[axis]) for e in after]
        assert all(known[known.index(True) :])
    assert out[-1].valid and out[-1].mass == pytest.approx(0.4, rel=0.02)
    # a component never determined (tool y: along the joint axes) stays NaN
    assert np.isnan(out[-1].com[1])


@pytest.mark.slow  # series B simulated
def test_valid_does_not_flicker_on_a_constant_payload_under_a_shaking_uav():
    # issue 13: once valid on a constant payload, it stays so, and the
    # change detector stays quiet while the friction flips with the shaking
    from cosim import simulate
    from cosim.evaluation import fit_calibration
    from cosim.scenarios import series_b

    arm = ArmModel.from_urdf()
    calibration = fit_calibration(arm)
    rec = simulate(series_b(stage_duration=6.0), arm, seed=3)
    estimates = OnlineEstimator(arm, calibration).run(rec)
    valid = np.array([e.valid for e in estimates])
    assert valid[-1]
    assert np.count_nonzero(np.diff(valid.astype(int))) <= 1  # up once, no flicker
    assert not any("change" in e.events for e in estimates)


def test_run_says_its_progress_every_tenth(paper_arm):
    t = np.arange(25) * DT
    q = np.tile(np.radians([45.0, 45.0]), (25, 1))
    rec = Recording(t=t, q=q, tau=np.zeros((25, 2)))
    calls = []
    estimates = OnlineEstimator(paper_arm).run(rec, progress=lambda *a: calls.append(a))
    assert len(estimates) == 25
    assert calls == [(2 * k, 25) for k in range(1, 13)] + [(25, 25)]

"""The online estimator's update as ONE CasADi function: ``skyscale_online_step``.

``skyscale_online_step(state, input, params) -> (state_next, output)`` is a
random-walk Kalman filter on π4 = [m, m·cx, m·cy, m·cz] (payload mass [kg]
and first moment [kg·m] about the tool frame's origin, tool-frame axes),
with χ² innovation gating, CUSUM change detection and valid/settled flags.
It calls the arm's CasADi twin symbolically, so :class:`OnlineEstimator`
and an exported FMU run the same arithmetic; there is no Python logic
inside. The filter, its measurement model, the consider bias of the gears'
friction, the change detector and the flags are derived in
``docs/online_filter.md``; the comments below say where each step is.
"""

from __future__ import annotations

import math

import casadi as ca

from dynamics.base_motion import (
    ANGULAR_VELOCITY,
    LINEAR_ACCELERATION,
    ORIENTATION,
    QUATERNION_NORM_TOLERANCE,
)

from .layout import (
    EVENT_CHANGE,
    EVENT_GATED,
    EVENT_GRASP,
    EVENT_NONFINITE,
    EVENT_QUATERNION,
    EVENT_RELEASE,
    EVENT_SATURATED,
    EVENT_TIME,
    input_layout,
    param_layout,
    state_layout,
)
from .output import output_vector

STEP_NAME = "skyscale_online_step"


def _kalman(cov, cross, h, noise, nu):
    """Consider filter: S, the gain K of π4 and the NIS.

    ``cov`` = P (4×4), ``cross`` = C (4×nq), ``noise`` = B + Rσ (nq×nq).
    """
    hc = h @ cross
    s = h @ cov @ h.T + hc + hc.T + noise
    s_inv = ca.inv(s)
    return s, (cov @ h.T + cross) @ s_inv, nu.T @ s_inv @ nu


def _change_signal(draw, y, h, x, cov, nu, s_pred, sigma2, bias):
    """The innovation the CUSUM sees, and its covariance under "no change".

    Without friction, or on a draw's first sample: ν and S. A considered
    bias makes ν persistent for as long as it does not re-draw (ν ≈ the
    same b every sample), which a CUSUM would sum into a false alarm; so
    from a draw's second sample on it is the reading minus the draw's mean
    reading ȳ, friction-free since b is constant between re-draws:
    ``d = y − ȳ − (H − H̄) π̂ = (H − H̄) e + ε − ε̄`` (H̄ the draw's mean H, e
    the error of π̂), of covariance ``(H − H̄) P (H − H̄)ᵀ + Rσ (1 + 1/n)``
    after n samples: independent from sample to sample (recursive
    residuals), and (H − H̄) keeps a moving base or a slow arm honest.
    The stuck friction need not stay where it sat, though: a servo whose
    goal moves on while static friction holds its joint (a trajectory's
    turning point; an integral term) sweeps its reading through the band
    without any load changing, so each sample's b may differ from the
    draw's mean by anything in the band, ``2·B`` more variance (``bias``, B
    of the joints at rest).
    ``draw`` = (n, ȳ, H̄, 1 if any friction is declared).
    """
    n_draw, y_bar, h_bar, considered = draw
    dh = h - h_bar
    d = y - y_bar - dh @ x
    d_cov = dh @ cov @ dh.T + sigma2 * (1.0 + 1.0 / ca.fmax(n_draw, 1.0))
    d_cov = d_cov + 2.0 * bias
    use = considered * (n_draw >= 1)
    return ca.if_else(use, d, nu), ca.if_else(use, d_cov, s_pred)


def build_step_function(arm) -> ca.Function:
    """Build ``skyscale_online_step`` for an :class:`~dynamics.ArmModel`."""
    twin, nq = arm.casadi_twin(), arm.nq
    lay_in, lay_p, st = input_layout(nq), param_layout(nq), state_layout(nq)
    state = ca.SX.sym("state", st.size)
    inp = ca.SX.sym("input", lay_in.size)
    par = ca.SX.sym("params", lay_p.size)
    t, reading = inp[lay_in.t], inp[lay_in.tau]
    t_last, started = state[st.t_last], state[st.started]
    # -- bad input: decided on the raw input, then the arithmetic runs on a
    # harmless stand-in so that no NaN can reach even an unselected branch
    finite = ca.mmin(ca.fabs(inp) < 1e300)
    quat_norm = ca.norm_2(inp[lay_in.base][ORIENTATION])
    bad_quat = finite * (ca.fabs(quat_norm - 1.0) > QUATERNION_NORM_TOLERANCE)
    bad_time = (ca.fabs(t) < 1e300) * started * (1 - (t > t_last))
    saturated = finite * ca.mmax(ca.fabs(reading) >= par[lay_p.saturation])
    flagged = ca.fmax(ca.fmax(1 - finite, bad_time), ca.fmax(bad_quat, saturated))
    stand_in = ca.DM.zeros(lay_in.size)
    stand_in[lay_in.base.start + 3] = 1.0
    safe = ca.if_else(flagged, stand_in, inp)
    q, v, a, base = (safe[s] for s in (lay_in.q, lay_in.v, lay_in.a, lay_in.base))
    # -- last motion's direction d: sign(q − q_last) where a joint has moved
    # more than the threshold from where d was last set (a Schmitt trigger:
    # an encoder flickering by a tick is no motion); 0/1 arithmetic, exact;
    # the first sample only sets q_last
    motion = state[st.last_motion]
    step = q - state[st.q_last]
    moving = started * (ca.fabs(step) > par[lay_p.motion_threshold])
    motion = motion + moving * (ca.sign(step) - motion)
    q_seen = ca.if_else(moving + (1 - started), q, state[st.q_last])
    # -- predict: random walk, each variance capped at the prior's
    x = state[st.pi]
    cov = ca.reshape(state[st.covariance], 4, 4).T
    cross = ca.reshape(state[st.cross_covariance], nq, 4).T
    p0 = ca.diag(par[lay_p.prior_std] ** 2)
    dt = ca.if_else(started, ca.fmax(safe[lay_in.t] - t_last, 0.0), 0.0)
    rates = ca.vertcat(
        par[lay_p.process_noise_mass], *[par[lay_p.process_noise_moment]] * 3
    )
    cov = cov + ca.diag(rates**2) * dt
    scale = ca.diag(ca.fmin(1.0, ca.sqrt(ca.diag(p0) / ca.diag(cov))))
    cov, cross = scale @ cov @ scale, scale @ cross
    # -- the bias re-draws once a joint has moved, and at every sample of a
    # shaking UAV (it re-seats the gears: as the batch fit's segments); the
    # first sample sets q_ref
    q_ref = state[st.q_ref]
    travelled = ca.fabs(q - q_ref) > par[lay_p.friction_decorrelation]
    moved = ca.mmax(travelled)
    shaking = ca.fmax(
        ca.norm_2(base[LINEAR_ACCELERATION]) > par[lay_p.shaking_acceleration],
        ca.norm_2(base[ANGULAR_VELOCITY]) > par[lay_p.shaking_rate],
    )
    redraw = ca.fmax(ca.fmax(1 - started, moved), shaking)
    cross = ca.if_else(redraw, ca.DM.zeros(4, nq), cross)
    q_ref = ca.if_else(redraw, q, q_ref)
    n_draw = state[st.draw_samples] * (1 - redraw)
    # -- each joint's kinematics held at their mean over the samples since
    # it last moved, this sample in (gated ones too: their kinematics are
    # sound, their torque the outlier). At rest the encoder flickers across
    # a tick edge and the reading jumps with it, which is the controller, not
    # load. Turning faster than rest_speed (or a re-draw) restarts the mean
    # of q, v and a; travel past motion_threshold restarts that of q only,
    # as v and a decoded from Present Speed at such a step are noise-like.
    # The UAV's motion, measured by the IMU, stays per sample.
    turning = ca.fabs(v) > par[lay_p.rest_speed]
    restart_rates = ca.fmax(redraw, turning)
    restart_angles = ca.fmax(restart_rates, moving)
    restart = ca.vertcat(restart_angles, restart_rates, restart_rates)
    n_rest = state[st.rest_samples] * (1 - restart)
    rest = state[st.rest_kinematics]
    kinematics = ca.vertcat(q, v, a)
    kin_fit = rest + (kinematics - rest) / (n_rest + 1.0)
    q_fit, v_fit, a_fit = kin_fit[:nq], kin_fit[nq : 2 * nq], kin_fit[2 * nq :]
    # -- measurement model: the motor torque less the direction term and
    # what back-EMF takes at this sample's speed
    tau_cal = par[lay_p.direction] * par[lay_p.gain] * safe[lay_in.tau]
    tau_cal = tau_cal + par[lay_p.offset]
    tau_arm = twin.torques(q_fit, v_fit, a_fit, base, ca.DM.zeros(10))[0]
    h = twin.regressor(q_fit, v_fit, a_fit, base)[0][:, :4]
    # a known centre of mass c0 makes π4 = m·(1, c0): one column, the moment
    # columns zero, so m·c stays at its prior and only m is estimated
    com_known, c0 = par[lay_p.com_known], par[lay_p.known_com]
    h_mass = ca.horzcat(h[:, 0] + h[:, 1:4] @ c0, ca.SX.zeros(nq, 3))
    h = ca.if_else(com_known > 0.5, h_mass, h)
    # the friction's side: against a turning (sliding) joint's velocity, else
    # its last motion's, unknown (0, coulomb² in the band) where the UAV shakes
    unknown = shaking * (1 - turning)
    side = ca.if_else(turning, ca.sign(v), motion * (1 - unknown))
    # the direction term: Coulomb friction where the joint turns, its rest
    # term (ServoCalibration.rest_term, signed) where it holds still
    stribeck = par[lay_p.stribeck] * ca.exp(
        -((ca.fabs(v) / par[lay_p.stribeck_speed]) ** par[lay_p.stribeck_exponent])
    )
    term = ca.if_else(turning, par[lay_p.coulomb] + stribeck, par[lay_p.hold])
    y_load = tau_cal - side * term - par[lay_p.damping] * v
    # load-dependent friction: y_load = τ + side·L·|τ| (ServoCalibration.load_torque)
    y_load = y_load / (1.0 + side * par[lay_p.load_friction] * ca.sign(y_load))
    y = y_load - tau_arm
    # the band is what a stuck gear may hold: a sliding joint's friction is
    # the Coulomb and viscous terms, what they leave the calibration's noise.
    # Sliding: turning, and travelled past the re-draw's distance (a joint
    # whose Present Speed reads a creep while it stays within a few ticks is
    # stuck, its reading anywhere in the band)
    sliding = turning * travelled
    band = (1 - sliding) * par[lay_p.friction] ** 2 / 3.0
    bias = ca.diag(band + unknown * par[lay_p.hold] ** 2)
    sigma2 = ca.diag(par[lay_p.noise_std] ** 2)  # Rσ [N²·m²]
    noise = bias + sigma2
    # -- change detection: z is the mass correction a fresh filter (P0) would
    # draw from this sample alone, over its spread if nothing has changed
    nu = y - h @ x
    s_pred, gain_pred, nis_pred = _kalman(cov, cross, h, noise, nu)
    _, gain_0, nis_0 = _kalman(p0, ca.DM.zeros(4, nq), h, noise, nu)
    y_bar = state[st.draw_torque]
    h_bar = ca.reshape(state[st.draw_regressor], 4, nq).T
    draw = (n_draw, y_bar, h_bar, ca.mmax(par[lay_p.friction]) > 0)
    signal, signal_cov = _change_signal(draw, y, h, x, cov, nu, s_pred, sigma2, bias)
    spread = (gain_0 @ signal_cov @ gain_0.T)[0, 0]  # [kg²]
    z = ca.if_else(spread > 1e-300, (gain_0 @ signal)[0] / ca.sqrt(spread), 0.0)
    gate = par[lay_p.gate]
    clip, drift = par[lay_p.cusum_clip], par[lay_p.cusum_drift]
    z_clipped = ca.fmin(ca.fmax(z, -clip), clip)
    # the change detector listens while no joint slides (a grasp, a
    # release: the gripper closes on a held pose); a sliding joint's
    # innovation is the friction's and the dynamics' model error as often as
    # a load's (a fast swing, a friction flip, an inertia slightly off),
    # runs of them a CUSUM would sum into a false alarm, and a load changed
    # mid-swing shows once the arm holds again. Its sums are held meanwhile.
    listening = 1 - ca.mmax(sliding)
    up = ca.fmax(0.0, state[st.cusum_up] + listening * (z_clipped - drift))
    down = ca.fmax(0.0, state[st.cusum_down] - listening * (z_clipped + drift))
    run = (state[st.reject_run] + listening) * (nis_pred > gate)  # as the CUSUM
    fired_up = (up > par[lay_p.cusum_threshold]) * (up >= down)
    fired_down = (down > par[lay_p.cusum_threshold]) * (down > up)
    change = ca.fmax(ca.fmax(fired_up, fired_down), run >= par[lay_p.reject_reset])
    # -- update with P0, C = 0 after a change (same sample), else predicted
    cov = ca.if_else(change, p0, cov)
    cross = ca.if_else(change, ca.DM.zeros(4, nq), cross)
    gain = ca.if_else(change, gain_0, gain_pred)
    nis = ca.if_else(change, nis_0, nis_pred)
    test_ratio = nis / gate
    accepted = test_ratio <= 1.0
    # Joseph form of P − K (H P + Cᵀ): e' = (I − K H) e − K b − K ε, so P
    # stays PSD for any K; C − K (H C + B) = (I − K H) C − K B
    ikh = ca.DM.eye(4) - gain @ h
    mixed = ikh @ cross @ gain.T
    cov_upd = ikh @ cov @ ikh.T - mixed - mixed.T + gain @ noise @ gain.T
    cov = ca.if_else(accepted, 0.5 * (cov_upd + cov_upd.T), cov)
    cross = ca.if_else(accepted, ikh @ cross - gain @ bias, cross)
    x = ca.if_else(accepted, x + gain @ nu, x)
    # -- the draw's mean y and H over its accepted samples (a change restarts)
    n_draw = n_draw * (1 - change)
    weight = accepted / (n_draw + 1.0)
    y_bar, h_bar = y_bar + weight * (y - y_bar), h_bar + weight * (h - h_bar)
    residual = y - h @ x
    # -- valid (hysteresis) and settled (latched since the last change)
    var_m = cov[0, 0]
    m_known = var_m < par[lay_p.identifiable_ratio] * p0[0, 0]
    # a mass below zero by more than 3σ is no mass: a calibration off (an
    # uncalibrated servo read 0.2 kg below nothing), never a valid estimate
    plausible = x[0] > -3.0 * ca.sqrt(ca.fmax(var_m, 0.0))
    good = accepted * m_known * (var_m < par[lay_p.valid_std] ** 2) * plausible
    good_run = (state[st.good_run] * (1 - change) + 1) * good
    bad_run = (state[st.bad_run] * (1 - change) + 1) * (1 - good)
    was_valid = state[st.valid] * (1 - change)
    valid = ca.if_else(
        was_valid,
        bad_run < par[lay_p.invalid_count],
        good_run >= par[lay_p.valid_count],
    )
    settled = ca.fmax(
        state[st.settled] * (1 - change),
        m_known * (var_m < par[lay_p.settled_std] ** 2),
    )
    new = ca.SX(state)
    new[st.pi], new[st.covariance] = x, ca.reshape(cov.T, 16, 1)
    # a shaking sample's draw is its own: whatever follows it (shaking or
    # still) starts a new one, its held kinematics too
    still = 1 - shaking
    new[st.cross_covariance] = ca.reshape(cross.T, 4 * nq, 1) * still
    new[st.q_ref], new[st.draw_samples] = q_ref, (n_draw + accepted) * still
    new[st.draw_torque] = y_bar
    new[st.draw_regressor] = ca.reshape(h_bar.T, 4 * nq, 1)
    new[st.rest_kinematics], new[st.rest_samples] = kin_fit, (n_rest + 1) * still
    new[st.cusum_up], new[st.cusum_down] = up * (1 - change), down * (1 - change)
    new[st.t_last], new[st.started] = safe[lay_in.t], 1.0
    new[st.n_accepted] = state[st.n_accepted] + accepted
    new[st.n_rejected] = state[st.n_rejected] + (1 - accepted)
    new[st.n_changes] = state[st.n_changes] + change
    new[st.good_run], new[st.bad_run] = good_run, bad_run
    new[st.reject_run] = run * (1 - change) * (1 - accepted)
    new[st.valid], new[st.settled] = valid, settled
    new[st.q_last], new[st.last_motion] = q_seen, motion
    new[st.t_change] = ca.if_else(change, safe[lay_in.t], state[st.t_change])
    new[st.residual_rms] = ca.norm_2(residual) / math.sqrt(nq)
    kept = ca.SX(state)
    kept[st.n_flagged] = state[st.n_flagged] + 1
    state_next = ca.if_else(flagged, kept, new)
    events = (
        EVENT_NONFINITE * (1 - finite)
        + EVENT_TIME * bad_time
        + EVENT_SATURATED * saturated
        + EVENT_QUATERNION * bad_quat
        + (1 - flagged)
        * (
            EVENT_GATED * (1 - accepted)
            + EVENT_CHANGE * change
            + EVENT_GRASP * fired_up
            + EVENT_RELEASE * fired_down
        )
    )
    nan = ca.DM.nan(1)
    per_sample = [ca.if_else(flagged, nan, e) for e in (test_ratio, nis, z)]
    output = output_vector(state_next, par, lay_p, st, per_sample, events)
    return ca.Function(
        STEP_NAME,
        [state, inp, par],
        [state_next, output],
        ["state", "input", "params"],
        ["state_next", "output"],
    )

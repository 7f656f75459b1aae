"""The online estimator's update as ONE CasADi function: ``skyscale_online_step``.

``skyscale_online_step(state, input, params) -> (state_next, output)`` is a
random-walk Kalman filter on π4 = [m, m·cx, m·cy, m·cz] (payload mass [kg]
and first moment [kg·m] about the tool frame's origin, tool-frame axes),
with χ² innovation gating, CUSUM change detection and valid/settled flags.
It calls the arm's CasADi twin symbolically, so :class:`OnlineEstimator` and
an exported FMU run the same arithmetic; there is no Python logic inside.

Measurement, per sample: ``y = τ_cal − τ_arm(q, v, a, base) = Y[:, :4] π4 + ε``
with ``τ_cal = direction·gain·reading + offset`` per joint and Y the twin's
regressor. The inertia columns Y[:, 4:10] are neglected: they carry the
payload's own rotational inertia, which a gripped object small against the
arm's lever barely shows and which static poses do not excite at all.
``R = diag(σ_j² + friction_j²/3)``: the Coulomb band ±friction enters as a
uniform bounded bias (variance f²/3), so a servo stuck anywhere inside its
band is within the noise the filter assumes instead of being an outlier it
believes it has averaged away. (The filter still treats that bias as white
noise, so over many samples at one pose its std does shrink below the bias's
effect; a consider-state filter would be the next step.)

Per step: bad input (event table in :mod:`estimator.online_layout`, which
also lays out the four flat vectors) leaves the state as it was but for the
flagged counter. Otherwise predict ``P += Q·dt`` (each variance capped at the
prior's, by a congruence D P D that keeps P positive semi-definite, so the
never-observed offset along the joint axes does not grow without bound);
innovation ν, ``S = H P Hᵀ + R``, ``NIS = νᵀ S⁻¹ ν``, test ratio NIS/gate.
A two-sided CUSUM runs on z, the mass correction that a filter reset to
P0 would draw from this sample alone, normalised by its spread under "no
change" (N(0, 1) while the model holds; the offset is free in it, so a slip
of the object in the gripper does not look like a grasp), z clipped to
±clip so a single outlier adds at most clip − drift (< threshold)
and a real change, gated at first, fires after a few samples. On a fire, or
after ``reject_reset`` consecutive gated samples (a change invisible in the
mass direction), P ← P0 and π4 keeps its value; the same sample is then
tested and used with P0, pulling π4 to the new load. The label is the sign of
the CUSUM that fired: up = "grasp", down = "release"; a reset by a run of
rejections alone is only a "change". A sample whose test ratio exceeds 1 is
gated: π4 untouched, P predicted (time has passed), counted.

Outputs are computed from ``state_next`` alone (except the per-sample test
ratio, NIS, z and events), so a flagged sample reports the previous estimate.
"""

from __future__ import annotations

import math

import casadi as ca

from .online_layout import (
    EVENT_CHANGE,
    EVENT_GATED,
    EVENT_GRASP,
    EVENT_NONFINITE,
    EVENT_QUATERNION,
    EVENT_RELEASE,
    EVENT_SATURATED,
    EVENT_TIME,
    OUTPUT,
    STATE,
    input_layout,
    param_layout,
)

STEP_NAME = "skyscale_online_step"

#: As :class:`dynamics.BaseMotion`: a quaternion further from unit norm is a bug.
QUATERNION_TOLERANCE = 1e-3


def _kalman(cov, h, r, nu):
    """Innovation covariance S, gain K and NIS for a prior covariance ``cov``."""
    s = h @ cov @ h.T + r
    s_inv = ca.inv(s)
    return s, cov @ h.T @ s_inv, nu.T @ s_inv @ nu


def build_step_function(arm) -> ca.Function:
    """Build ``skyscale_online_step`` for an :class:`~dynamics.ArmModel`."""
    twin, nq = arm.casadi_twin(), arm.nq
    lay_in, lay_p, st = input_layout(nq), param_layout(nq), STATE
    state = ca.SX.sym("state", st.size)
    inp = ca.SX.sym("input", lay_in.size)
    par = ca.SX.sym("params", lay_p.size)
    t, reading = inp[lay_in.t], inp[lay_in.tau]
    t_last, started = state[st.t_last], state[st.started]
    # -- bad input: decided on the raw input, then the arithmetic runs on a
    # harmless stand-in so that no NaN can reach even an unselected branch
    finite = ca.mmin(ca.fabs(inp) < 1e300)
    quat_norm = ca.norm_2(inp[lay_in.base][:4])
    bad_quat = finite * (ca.fabs(quat_norm - 1.0) > QUATERNION_TOLERANCE)
    bad_time = (ca.fabs(t) < 1e300) * started * (1 - (t > t_last))
    saturated = finite * ca.mmax(ca.fabs(reading) >= par[lay_p.saturation])
    flagged = ca.fmax(ca.fmax(1 - finite, bad_time), ca.fmax(bad_quat, saturated))
    stand_in = ca.DM.zeros(lay_in.size)
    stand_in[lay_in.base.start + 3] = 1.0
    safe = ca.if_else(flagged, stand_in, inp)
    q, v, a, base = (safe[s] for s in (lay_in.q, lay_in.v, lay_in.a, lay_in.base))
    # -- measurement model
    tau_cal = par[lay_p.direction] * par[lay_p.gain] * safe[lay_in.tau]
    tau_arm = twin.torques(q, v, a, base, ca.DM.zeros(10))[0]
    h = twin.regressor(q, v, a, base)[0][:, :4]
    y = tau_cal + par[lay_p.offset] - tau_arm  # payload's torques [N·m]
    r = ca.diag(par[lay_p.noise_std] ** 2 + par[lay_p.friction] ** 2 / 3.0)
    # -- predict: random walk, each variance capped at the prior's
    x = state[st.pi]
    cov = ca.reshape(state[st.covariance], 4, 4).T
    p0 = ca.diag(par[lay_p.prior_std] ** 2)
    dt = ca.if_else(started, ca.fmax(safe[lay_in.t] - t_last, 0.0), 0.0)
    rates = ca.vertcat(
        par[lay_p.process_noise_mass], *[par[lay_p.process_noise_moment]] * 3
    )
    cov = cov + ca.diag(rates**2) * dt
    scale = ca.diag(ca.fmin(1.0, ca.sqrt(ca.diag(p0) / ca.diag(cov))))
    cov = scale @ cov @ scale
    # -- change detection: z is the mass correction a fresh filter (P0) would
    # draw from this sample alone, over its spread if nothing has changed
    # (ν ~ N(0, S)); the offset is free in it, so a slip of the object in the
    # gripper barely moves z while a grasp pins it at the clip.
    nu = y - h @ x
    s_pred, gain_pred, nis_pred = _kalman(cov, h, r, nu)
    _, gain_0, nis_0 = _kalman(p0, h, r, nu)
    spread = (gain_0 @ s_pred @ gain_0.T)[0, 0]  # [kg²]
    z = ca.if_else(spread > 1e-300, (gain_0 @ nu)[0] / ca.sqrt(spread), 0.0)
    gate = par[lay_p.gate]
    clip, drift = par[lay_p.cusum_clip], par[lay_p.cusum_drift]
    z_clipped = ca.fmin(ca.fmax(z, -clip), clip)
    up = ca.fmax(0.0, state[st.cusum_up] + z_clipped - drift)
    down = ca.fmax(0.0, state[st.cusum_down] - z_clipped - drift)
    run = (state[st.reject_run] + 1) * (nis_pred > gate)
    fired_up = (up > par[lay_p.cusum_threshold]) * (up >= down)
    fired_down = (down > par[lay_p.cusum_threshold]) * (down > up)
    change = ca.fmax(ca.fmax(fired_up, fired_down), run >= par[lay_p.reject_reset])
    # -- update with P0 after a change (same sample), else with the prediction
    cov = ca.if_else(change, p0, cov)
    gain = ca.if_else(change, gain_0, gain_pred)
    nis = ca.if_else(change, nis_0, nis_pred)
    test_ratio = nis / gate
    accepted = test_ratio <= 1.0
    ikh = ca.DM.eye(4) - gain @ h
    cov_upd = ikh @ cov @ ikh.T + gain @ r @ gain.T  # Joseph form: stays PSD
    cov = ca.if_else(accepted, 0.5 * (cov_upd + cov_upd.T), cov)
    x = ca.if_else(accepted, x + gain @ nu, x)
    residual = y - h @ x
    # -- valid (hysteresis) and settled (latched since the last change)
    var_m = cov[0, 0]
    m_known = var_m < par[lay_p.identifiable_ratio] * p0[0, 0]
    good = accepted * m_known * (var_m < par[lay_p.valid_std] ** 2)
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
    new[st.cusum_up], new[st.cusum_down] = up * (1 - change), down * (1 - change)
    new[st.t_last], new[st.started] = safe[lay_in.t], 1.0
    new[st.n_accepted] = state[st.n_accepted] + accepted
    new[st.n_rejected] = state[st.n_rejected] + (1 - accepted)
    new[st.n_changes] = state[st.n_changes] + change
    new[st.good_run], new[st.bad_run] = good_run, bad_run
    new[st.reject_run] = run * (1 - change) * (1 - accepted)
    new[st.valid], new[st.settled] = valid, settled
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
    output = _output(state_next, par, lay_p, per_sample, events)
    return ca.Function(
        STEP_NAME,
        [state, inp, par],
        [state_next, output],
        ["state", "input", "params"],
        ["state_next", "output"],
    )


def _output(state, par, lay_p, per_sample, events) -> ca.SX:
    """The output vector from ``state_next``, in ``OUTPUT_BLOCKS`` order."""
    st = STATE
    pi, cov = state[st.pi], ca.reshape(state[st.covariance], 4, 4).T
    known = ca.diag(cov) < par[lay_p.identifiable_ratio] * par[lay_p.prior_std] ** 2
    m = pi[0]
    std_m = ca.sqrt(cov[0, 0])
    # c = m·c / m only where m is known and clearly above zero: below
    # com_min_mass or 3σ_m the quotient is noise divided by noise.
    divide = known[0] * (m > ca.fmax(par[lay_p.com_min_mass], 3.0 * std_m))
    m_safe = ca.if_else(divide, m, 1.0)
    theta = ca.vertcat(m, pi[1:] / m_safe)
    jac = ca.SX.zeros(4, 4)  # ∂θ/∂π4, first-order propagation
    jac[0, 0] = 1.0
    for i in range(1, 4):
        jac[i, 0], jac[i, i] = -theta[i] / m_safe, 1.0 / m_safe
    cov_theta = jac @ cov @ jac.T
    mask = ca.vertcat(known[0], known[1:] * divide)
    nan = ca.DM.nan(1)
    theta = ca.if_else(mask, theta, ca.DM.nan(4))
    both = mask @ mask.T
    cov_theta = ca.if_else(both, cov_theta, ca.DM.nan(4, 4))
    std = ca.if_else(mask, ca.sqrt(ca.fabs(ca.diag(cov_theta))), ca.DM.nan(4))
    test_ratio, nis, z = per_sample
    flat = dict(
        theta=theta,
        std=std,
        valid=state[st.valid],
        settled=state[st.settled],
        test_ratio=test_ratio,
        events=events,
        n_accepted=state[st.n_accepted],
        n_rejected=state[st.n_rejected],
        n_flagged=state[st.n_flagged],
        n_changes=state[st.n_changes],
        identifiable=mask,
        nis=nis,
        t=ca.if_else(state[st.started], state[st.t_last], nan),
        t_change=state[st.t_change],
        residual_rms=state[st.residual_rms],
        z=z,
        covariance=ca.reshape(cov_theta.T, 16, 1),
    )
    return ca.vertcat(*(flat[name] for name, _, _ in OUTPUT.blocks))

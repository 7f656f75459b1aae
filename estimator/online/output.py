"""The online step's output vector, from its next state (``OUTPUT_BLOCKS``).

Part of ``skyscale_online_step`` (:mod:`estimator.online.step`): θ = (m, c)
from π4 = (m, m·c) with its first-order covariance, NaN where a component is
not determined, and the counters, flags and per-sample diagnostics.
"""

from __future__ import annotations

import casadi as ca

from .layout import OUTPUT


def output_vector(state, par, lay_p, st, per_sample, events) -> ca.SX:
    """The output vector from ``state_next``, in ``OUTPUT_BLOCKS`` order.

    Args:
        state: The step's next state (symbolic). par: Its params.
        lay_p, st: The params' and the state's layouts.
        per_sample: (test ratio, NIS, z) of this sample, NaN if flagged.
        events: This sample's event bits.
    """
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
    # a known centre of mass is reported as it is, exact (std 0)
    com_known = par[lay_p.com_known] > 0.5
    theta = ca.if_else(com_known, ca.vertcat(m, par[lay_p.known_com]), theta)
    only_m = ca.DM.zeros(4, 4)
    only_m[0, 0] = 1.0
    cov_theta = ca.if_else(com_known, only_m * cov[0, 0], cov_theta)
    mask = ca.if_else(com_known, ca.vertcat(known[0], 1.0, 1.0, 1.0), mask)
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

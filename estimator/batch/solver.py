"""The batch fit's solve: a quadratic in π(θ) over a box, by IPOPT.

The generalised least squares of :class:`~estimator.BatchEstimator` is a
quadratic ``½ zᵀHz − gᵀz`` in ``z = (π(θ), extras)``, π the point mass's
dynamic parameters of θ = (m, cx, cy, cz) and the extras (gains, offsets)
entering linearly. :func:`point_mass_solver` builds the CasADi/IPOPT
problem once; :func:`solve_point_mass` runs it from a start and polishes the
result with exact Gauss–Newton steps.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..payload_model import parameter_jacobian, point_mass_parameters

_IPOPT = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.tol": 1e-14,
    "ipopt.acceptable_tol": 1e-10,
    "ipopt.max_iter": 200,
}


def point_mass_solver(n_extra: int):
    """The IPOPT problem over x = (θ, extras): ``n_extra`` linear extras.

    Parameters at call time: H (column-major), g and a tiny ridge on θ.
    """
    x = ca.SX.sym("x", 4 + n_extra)
    nz = 10 + n_extra
    hess = ca.SX.sym("H", nz, nz)
    grad = ca.SX.sym("g", nz)
    reg = ca.SX.sym("reg", 4)
    z = ca.vertcat(point_mass_parameters(x[:4], ca), x[4:])
    objective = (
        0.5 * ca.dot(z, hess @ z) - ca.dot(grad, z) + 0.5 * ca.dot(reg * x[:4], x[:4])
    )
    params = ca.vertcat(ca.vec(hess), grad, reg)
    nlp = {"x": x, "f": objective, "p": params}
    return ca.nlpsol("skyscale_batch_fit", "ipopt", nlp, _IPOPT)


def solve_point_mass(solver, hess, grad, start, lo, hi):
    """Minimise ``½ zᵀHz − gᵀz`` over lo ≤ x ≤ hi from ``start``: (x, status).

    ``status`` is IPOPT's return status of this solve.
    """
    # a vanishing pull towards zero makes the directions the data cannot
    # see well-defined without moving the ones it can
    reg = np.full(4, 1e-12 * np.abs(np.diag(hess)).max())
    sol = solver(
        x0=np.clip(start, lo, hi),
        lbx=lo,
        ubx=hi,
        p=np.concatenate([hess.reshape(-1, order="F"), grad, reg]),
    )
    x = np.asarray(sol["x"]).ravel()
    status = solver.stats()["return_status"]
    return _polish(x, hess, grad, lo, hi), status


def _polish(x, hess, grad, lo, hi, steps: int = 3):
    """Gauss–Newton steps on the variables off their bounds.

    IPOPT stops at its tolerance; a few exact steps on the same quadratic
    in z (``½ zᵀHz − gᵀz``) take the free variables to the optimum to
    round-off. A step is kept only if it lowers the cost (halved until it
    does): along a direction the data barely see, a full step could jump
    anywhere. The change of cost is computed from the change of z, not as a
    difference of two costs: a fit that explains its data brings the cost
    to −½ (``BatchEstimator``'s scaling), where that difference is round-off.
    """

    def z_of(x):
        return np.concatenate([point_mass_parameters(x[:4]), x[4:]])

    def change(z, slope, trial):  # cost(trial) − cost(z), from dz
        dz = z_of(trial) - z
        return float(dz @ slope + 0.5 * dz @ hess @ dz)

    for _ in range(steps):
        free = (x > lo + 1e-9) & (x < hi - 1e-9)
        if not free.any():
            break
        z = z_of(x)
        slope = hess @ z - grad  # the cost's gradient in z
        jac = np.zeros((len(z), len(x)))
        jac[:10, :4] = parameter_jacobian(x[:4])
        jac[10:, 4:] = np.eye(len(x) - 4)
        jac = jac[:, free]
        gradient = jac.T @ slope
        step = -np.linalg.lstsq(jac.T @ hess @ jac, gradient, rcond=1e-12)[0]
        for _ in range(20):
            trial = x.copy()
            trial[free] = np.clip(x[free] + step, lo[free], hi[free])
            if change(z, slope, trial) <= 0.0:
                x = trial
                break
            step = step / 2
    return x

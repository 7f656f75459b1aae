"""Speed of the dynamics on the paper's arm: median microseconds per call.

    python benchmarks/bench_dynamics.py

Times ``ArmModel.joint_torques``, ``payload_regressor`` and the two in one
pass, ``torques_and_regressor``, as a fit calls them (Pinocchio, from
Python, argument checks included), the CasADi twin called from Python, and the
twin's generated C called from C (gcc -O2). Each figure is the median over
batches of the mean time per call in a batch; the machine is shared, so
medians, not minima or means, are the honest number.

Targets (issue 2, 2-core machine): joint_torques ≤ 10 µs, payload_regressor
≤ 15 µs, generated C regressor ≤ 1 µs.
"""

from __future__ import annotations

import numpy as np
from timing import BASE, c_array, c_call_us, median_us, print_table

from dynamics import ArmModel, Payload


def _c_regressor_us(arm: ArmModel, batches: int, calls: int) -> float | None:
    setup = f"""
  casadi_int n_arg, n_res, n_iw, n_w;
  skyscale_regressor_work(&n_arg, &n_res, &n_iw, &n_w);
  casadi_real q[{arm.nq}] = {{0.7, 0.8}}, v[{arm.nq}] = {{0.1, -0.2}};
  casadi_real a[{arm.nq}] = {{0.3, 0.4}};
  casadi_real base[13] = {{{c_array(BASE.as_vector())}}};
  casadi_real y[{10 * arm.nq}], y_mount[60];
  const casadi_real* arg[16] = {{q, v, a, base}};
  casadi_real* res[16] = {{y, y_mount}};
  casadi_int* iw = malloc(sizeof(casadi_int) * (n_iw + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (n_w + 1));
"""
    call = "q[0] += 1e-9; skyscale_regressor(arg, res, iw, w, 0); sink += y[0];"
    twin = arm.casadi_twin()
    return c_call_us([twin.regressor], setup, call, batches, calls * 100)


def run(batches: int = 21, calls: int = 2000) -> dict[str, float | None]:
    """Measure every figure; returns name → median µs per call."""
    arm = ArmModel.from_urdf()
    twin = arm.casadi_twin()
    q, v, a = np.array([0.7, 0.8]), np.array([0.1, -0.2]), np.array([0.3, 0.4])
    base = BASE
    payload = Payload(0.273, (0.0, 0.0, -0.01))
    base_vec, pi = base.as_vector(), payload.dynamic_parameters()
    return {
        "joint_torques (hover, static)": median_us(
            lambda: arm.joint_torques(q), batches, calls
        ),
        "joint_torques (moving base, payload)": median_us(
            lambda: arm.joint_torques(q, v, a, base, payload), batches, calls
        ),
        "payload_regressor (moving base)": median_us(
            lambda: arm.payload_regressor(q, v, a, base), batches, calls
        ),
        "torques_and_regressor (moving base)": median_us(
            lambda: arm.torques_and_regressor(q, v, a, base), batches, calls
        ),
        "CasADi twin torques, from Python": median_us(
            lambda: twin.torques(q, v, a, base_vec, pi), batches, calls
        ),
        "CasADi twin regressor, from Python": median_us(
            lambda: twin.regressor(q, v, a, base_vec), batches, calls
        ),
        "generated C regressor, from C": _c_regressor_us(arm, batches, calls),
    }


if __name__ == "__main__":
    print_table(__doc__, run)

"""Speed of the online estimator on the paper's arm: median microseconds per call.

    python benchmarks/bench_online.py

Times ``OnlineEstimator.update`` from Python (argument checks, the step and
the PayloadEstimate included), in hover and on a moving base, and its parts:
the raw ``skyscale_online_step`` called with DM arguments, the same function
through a ``FunctionBuffer`` on bound numpy arrays (what the estimator does),
building the PayloadEstimate, and the step function's generated C called from
C (gcc -O2). Each figure is the median over batches of the mean time per call
in a batch; the machine is shared, so medians, not minima or means.

Target (issue: online estimator, 2-core machine): update ≤ 50 µs.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from timing import BASE, c_array, c_call_us, median_us, print_table

from dynamics import ArmModel, Payload
from estimator.online.estimator import OnlineEstimator
from estimator.online.layout import input_layout


def _c_step_us(est: OnlineEstimator, sample, batches: int, calls: int) -> float | None:
    # inf is not a C literal: a saturation limit far beyond any reading
    params = np.minimum(est.params, 1e300)
    setup = f"""
  casadi_int n_arg, n_res, n_iw, n_w;
  skyscale_online_step_work(&n_arg, &n_res, &n_iw, &n_w);
  double state[{est.state.size}] = {{{c_array(est.state)}}}, next[{est.state.size}];
  double out[{est.step_function.size1_out(1)}];
  double input[{sample.size}] = {{{c_array(sample)}}};
  double params[{params.size}] = {{{c_array(params)}}};
  const casadi_real* arg[8] = {{state, input, params}};
  casadi_real* res[8] = {{next, out}};
  casadi_int* iw = malloc(sizeof(casadi_int) * (n_iw + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (n_w + 1));
"""
    call = f"""input[0] += 0.02;  /* a new sample every call */
      skyscale_online_step(arg, res, iw, w, 0);
      for (int j = 0; j < {est.state.size}; ++j) state[j] = next[j];
      sink += out[0];"""
    return c_call_us([est.step_function], setup, call, batches, calls * 10)


class _Clock:
    """Sample times that always move forward, so no call is flagged."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        self.t += 0.02
        return self.t


def run(batches: int = 21, calls: int = 2000) -> dict[str, float | None]:
    """Measure every figure; returns name → median µs per call."""
    arm = ArmModel.from_urdf()
    q = np.radians([45.0, 45.0])
    tau = arm.joint_torques(q, payload=Payload(0.273)) + 0.003
    q_list, tau_list = q.tolist(), tau.tolist()
    base = BASE
    v, a = np.array([0.1, -0.2]), np.array([0.3, 0.4])
    est = OnlineEstimator(arm, noise_std=0.005)
    clock = _Clock()
    figures = {
        "update (hover, numpy q/tau)": median_us(
            lambda: est.update(clock(), q, tau), batches, calls
        ),
        "update (hover, list q/tau)": median_us(
            lambda: est.update(clock(), q_list, tau_list), batches, calls
        ),
        "update (moving base, v, a)": median_us(
            lambda: est.update(clock(), q, tau, v, a, base), batches, calls
        ),
    }
    lay = input_layout(arm.nq)
    sample = np.zeros(lay.size)
    sample[lay.q], sample[lay.tau], sample[lay.base] = q, tau, base.as_vector()
    fn, params, state = est.step_function, ca.DM(est.params), ca.DM(est.state)

    def raw_dm():
        sample[lay.t] = clock()
        fn(state, ca.DM(sample), params)

    figures["raw step, DM arguments"] = median_us(raw_dm, batches, calls)
    buffer, evaluate = fn.buffer()
    arrays = (est.state, sample, np.array(est.params), np.zeros(est.state.size))
    for i, array in enumerate(arrays[:3]):
        buffer.set_arg(i, memoryview(array))
    out = np.zeros(fn.size1_out(1))
    buffer.set_res(0, memoryview(arrays[3]))
    buffer.set_res(1, memoryview(out))
    figures["raw step, FunctionBuffer"] = median_us(evaluate, batches, calls)
    values = out.tolist()
    figures["PayloadEstimate from output"] = median_us(
        lambda: est._estimate(values, ()), batches, calls
    )
    figures["generated C step, from C"] = _c_step_us(est, sample, batches, calls)
    return figures


if __name__ == "__main__":
    print_table(__doc__, run)

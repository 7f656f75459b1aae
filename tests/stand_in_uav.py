"""A third-party-like UAV FMU for the co-simulation tests (built, not shipped)."""

from __future__ import annotations

from pathlib import Path

from cosim.fmu.variables import Variable

# A third-party-like UAV: a point mass of mass M held by a PD position
# controller with weight feed-forward for itself only, so the arm's weight
# (its `wrench` input, mount frame = world in hover) pulls it below the
# setpoint by m·g / (M kp). It reports positions only.
_MODEL_C = r"""
#include "fmu_model.h"
enum { FX, FY, FZ, MX, MY, MZ, SX, SY, SZ, MASS, KP, KD, PX, PY, PZ };
const size_t MODEL_STATE_SIZE = 6;
const size_t MODEL_WORK_SIZE = 1;
const size_t MODEL_IWORK_SIZE = 1;
int model_init(fmu_model *m, double start_time) {
    (void)start_time;
    for (int i = 0; i < 3; i++) {
        m->state[i] = m->vars[SX + i];
        m->state[3 + i] = 0.0;
        m->vars[PX + i] = m->state[i];
    }
    return FMU_OK;
}
int model_step(fmu_model *m, double t, double h) {
    (void)t;
    const int n = 10;
    const double dt = h / n, mass = m->vars[MASS];
    for (int k = 0; k < n; k++) {
        for (int i = 0; i < 3; i++) {
            double *p = &m->state[i], *v = &m->state[3 + i];
            double a = m->vars[KP] * (m->vars[SX + i] - *p) - m->vars[KD] * *v
                + m->vars[FX + i] / mass;
            *v += dt * a;  /* semi-implicit Euler */
            *p += dt * *v;
        }
    }
    for (int i = 0; i < 3; i++) m->vars[PX + i] = m->state[i];
    return FMU_OK;
}
"""

UAV_MASS, KP, KD = 1.5, 16.0, 8.0


def _variables() -> list[Variable]:
    out = [Variable(f"wrench[{i}]", "input", 0.0, "arm wrench") for i in range(1, 7)]
    out += [Variable(f"sp_{a}", "input", 0.0, "setpoint") for a in "xyz"]
    out += [
        Variable("mass", "parameter", UAV_MASS, "mass", "kg"),
        Variable("kp", "parameter", KP, "gain", "1/s2"),
        Variable("kd", "parameter", KD, "gain", "1/s"),
    ]
    out += [Variable(f"pos_{a}", "output", 0.0, "position", "m") for a in "xyz"]
    return out


def build_stand_in_uav(path: Path) -> Path:
    """The stand-in UAV as an FMI 2.0 FMU at ``path`` (2 ms step)."""
    from cosim.fmu.build import build_fmu

    return build_fmu(
        path,
        model_identifier="point_uav",
        model_name="point_uav",
        description="test stand-in: a PD-held point mass, positions only",
        variables=_variables(),
        model_sources=[],
        generated={"model_point_uav.c": _MODEL_C},
        step_size=0.002,
    )

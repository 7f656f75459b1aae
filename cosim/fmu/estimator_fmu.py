"""The online estimator as a standalone co-simulation FMU: :func:`export_fmu`.

The FMU's binary is the C that CasADi generates from the *same*
``skyscale_online_step`` that :class:`~estimator.OnlineEstimator` runs (plus
the arm's mount wrench and mass properties from its CasADi twin), wrapped by
``c/model_estimator.c`` and the FMI wrapper core. One ``doStep(t, h)`` is one
``OnlineEstimator.update(t, q, tau, v, a, base)`` with the inputs as set;
what the FMU adds to the step's outputs (values held where the step reports
NaN, the wrench) is said in ``c/model_estimator.c``.

Variables (``i`` over the joints, 1-based; value reference = order below):

* inputs: ``q[i]`` [rad], ``tau[i]`` [N·m] (datasheet-converted readings),
  ``v[i]`` [rad/s], ``a[i]`` [rad/s²], ``base_quat[1..4]`` (x, y, z, w),
  ``base_omega[1..3]`` [rad/s], ``base_domega[1..3]`` [rad/s²] (mount
  frame), ``base_acc[1..3]`` [m/s², world, gravity excluded];
* parameters: every entry of the step's ``params`` vector
  (:data:`estimator.online.layout.PARAM_BLOCKS`, named as there, ``[i]``
  per joint), fixed before initialisation;
* outputs: ``mass``, ``mass_std`` [kg], ``com[1..3]``, ``com_std[1..3]`` [m,
  tool frame], ``valid``, ``settled``, ``identifiable[1..4]``,
  ``mount_wrench[1..6]`` [N, N·m, mount frame], ``total_mass`` [kg],
  ``total_com[1..3]`` [m, mount frame], and ``events``, ``test_ratio``,
  ``n_accepted``, ``n_rejected``, ``n_flagged``, ``n_changes``.
"""

from __future__ import annotations

import tempfile
from importlib import metadata
from pathlib import Path

import casadi as ca
import numpy as np

from dynamics import ArmModel
from dynamics.base_motion import BASE_SIZE
from estimator import OnlineEstimator
from estimator.online.layout import (
    EVENT_NAMES,
    OUTPUT,
    PARAM_BLOCKS,
    input_layout,
    param_layout,
    state_layout,
)

from .build import build_fmu
from .variables import Variable, index, vector

MODEL_IDENTIFIER = "skyscale_estimator"
#: What a saturation limit of +inf (no check) becomes in the FMU, whose
#: parameters are finite numbers: the step flags |x| ≥ 1e300 as non-finite
#: already, so no reading can reach it.
NO_LIMIT = 1e300
#: com_std [m] that a component not yet determined reports.
UNKNOWN_COM_STD = 1.0

_PARAM_UNITS = {
    "offset": "N.m",
    "friction": "N.m",
    "coulomb": "N.m",
    "hold": "N.m",
    "stribeck": "N.m",
    "stribeck_speed": "rad/s",
    "noise_std": "N.m",
    "saturation": "N.m",
    "process_noise_mass": "kg/s0.5",
    "process_noise_moment": "kg.m/s0.5",
    "valid_std": "kg",
    "settled_std": "kg",
    "com_min_mass": "kg",
    "friction_decorrelation": "rad",
    "motion_threshold": "rad",
    "damping": "N.m.s/rad",
    "rest_speed": "rad/s",
    "shaking_acceleration": "m/s2",
    "shaking_rate": "rad/s",
    "known_com": "m",
}


def _parameters(nq: int, values: np.ndarray) -> list[Variable]:
    spans = param_layout(nq).spans
    out: list[Variable] = []
    for name, declared, doc in PARAM_BLOCKS:
        start, size = spans[name]
        unit = _PARAM_UNITS.get(name, "")
        if name in ("prior", "prior_std"):  # m [kg], then m·c [kg·m]
            for i in range(size):
                out.append(
                    Variable(
                        f"{name}[{i + 1}]",
                        "parameter",
                        values[start + i],
                        doc,
                        "kg" if i == 0 else "kg.m",
                    )
                )
            continue
        if declared == 1:  # a scalar; per-joint blocks are vectors for any nq
            out.append(Variable(name, "parameter", values[start], doc, unit))
        else:
            out += vector(name, "parameter", values[start : start + size], doc, unit)
    return out


def input_names(nq: int) -> list[str]:
    """The FMU's inputs in value-reference order: the step's input after t."""
    names = [f"{g}[{j + 1}]" for g in ("q", "tau", "v", "a") for j in range(nq)]
    names += [f"base_quat[{j}]" for j in range(1, 5)]
    return names + [
        f"base_{g}[{j}]" for g in ("omega", "domega", "acc") for j in (1, 2, 3)
    ]


def estimator_variables(arm: ArmModel, params: np.ndarray) -> list[Variable]:
    """The FMU's variable table for ``arm`` and the step's ``params`` vector."""
    nq = arm.nq
    joints = ", ".join(f"{i}: {n}" for i, n in enumerate(arm.joint_names, start=1))
    zeros = [0.0] * nq
    inputs = (
        vector("q", "input", zeros, f"joint angle {{i}} [rad] ({joints})", "rad")
        + vector(
            "tau",
            "input",
            zeros,
            "servo torque reading of joint {i}, datasheet-converted, servo "
            "sense, before calibration [N.m]",
            "N.m",
        )
        + vector("v", "input", zeros, "joint velocity {i} [rad/s]", "rad/s")
        + vector("a", "input", zeros, "joint acceleration {i} [rad/s2]", "rad/s2")
        + vector(
            "base_quat",
            "input",
            (0.0, 0.0, 0.0, 1.0),
            "UAV attitude quaternion, mount to world, order x, y, z, w: element {i}",
        )
        + vector(
            "base_omega",
            "input",
            [0.0] * 3,
            "UAV angular velocity, mount frame",
            "rad/s",
        )
        + vector(
            "base_domega",
            "input",
            [0.0] * 3,
            "UAV angular acceleration, mount frame",
            "rad/s2",
        )
        + vector(
            "base_acc",
            "input",
            [0.0] * 3,
            "UAV linear acceleration at the mount, world frame, gravity excluded",
            "m/s2",
        )
    )
    lay_p = param_layout(nq)
    mass0, std0 = float(params[lay_p.prior][0]), float(params[lay_p.prior_std][0])
    outputs = [
        Variable(
            "mass", "output", mass0, "payload mass (held where not determined)", "kg"
        ),
        Variable("mass_std", "output", std0, "standard deviation of mass", "kg"),
        *vector(
            "com",
            "output",
            [0.0] * 3,
            "payload centre of mass, tool frame, axis {i} (0: the grasp "
            "point, until determined)",
            "m",
        ),
        *vector(
            "com_std",
            "output",
            [UNKNOWN_COM_STD] * 3,
            "standard deviation of com[{i}]",
            "m",
        ),
        Variable("valid", "output", 0, "the estimate is valid", type="Boolean"),
        Variable(
            "settled",
            "output",
            0,
            "the estimate has settled since the last change",
            type="Boolean",
        ),
        *vector(
            "identifiable",
            "output",
            [0] * 4,
            "component {i} of (m, cx, cy, cz) is determined",
            type="Boolean",
        ),
        *(
            Variable(
                f"mount_wrench[{i + 1}]",
                "output",
                0.0,
                "wrench of arm and estimated payload on the UAV at the mount, "
                f"mount frame: {part} {'xyz'[i % 3]}",
                "N" if i < 3 else "N.m",
            )
            for i, part in enumerate(["force"] * 3 + ["torque"] * 3)
        ),
        Variable("total_mass", "output", 0.0, "mass of arm and payload", "kg"),
        *vector(
            "total_com",
            "output",
            [0.0] * 3,
            "centre of mass of arm and payload, mount frame",
            "m",
        ),
        Variable(
            "events",
            "output",
            0,
            "event bits of the last step: "
            + ", ".join(f"{bit} {name}" for bit, name in EVENT_NAMES.items()),
            type="Integer",
        ),
        Variable(
            "test_ratio", "output", 0.0, "NIS / gate of the last sample (0 if flagged)"
        ),
        Variable("n_accepted", "output", 0, "samples used", type="Integer"),
        Variable("n_rejected", "output", 0, "samples gated", type="Integer"),
        Variable(
            "n_flagged", "output", 0, "samples flagged as bad input", type="Integer"
        ),
        Variable("n_changes", "output", 0, "changes detected", type="Integer"),
    ]
    # the model reads the inputs as one block in the step's order
    assert [v.name for v in inputs] == input_names(nq)
    return inputs + _parameters(nq, params) + outputs


def _extras_function(arm: ArmModel) -> ca.Function:
    twin, nq = arm.casadi_twin(), arm.nq
    q, v, a = (ca.SX.sym(n, nq) for n in ("q", "v", "a"))
    base, pi = ca.SX.sym("base", BASE_SIZE), ca.SX.sym("pi", 10)
    _, wrench = twin.torques(q, v, a, base, pi)
    mass, com = twin.mass_properties(q, pi)
    return ca.Function(
        "skyscale_fmu_extras",
        [q, v, a, base, pi],
        [wrench, mass, com],
        ["q", "v", "a", "base", "pi"],
        ["wrench", "mass", "com"],
    )


def _generated_step(step: ca.Function, extras: ca.Function) -> dict[str, str]:
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(
            "skyscale_step.c", {"with_header": True, "with_export": False}
        )
        gen.add(step)
        gen.add(extras)
        gen.generate(tmp + "/")
        return {
            name: (Path(tmp) / name).read_text(encoding="utf-8")
            for name in ("skyscale_step.c", "skyscale_step.h")
        }


def _layout_header(arm, variables, step, extras) -> str:
    """``estimator_layout.h``: the sizes and offsets ``model_estimator.c`` uses.

    Every block of the step's state, params and output vectors (``ST_``,
    ``PAR_``, ``OUT_``: its start) and every output group's first value
    reference (``VR_``), derived from the layouts and the table.
    """
    nq = arm.nq
    vr = index(variables)
    defines = {
        "NQ": nq,
        "INPUT_SIZE": input_layout(nq).size,
        "STATE_SIZE": state_layout(nq).size,
        "OUTPUT_SIZE": OUTPUT.size,
        "SZ_W": max(step.sz_w(), extras.sz_w()),
        "SZ_IW": max(step.sz_iw(), extras.sz_iw()),
        "STEP_SZ_ARG": step.sz_arg(),
        "STEP_SZ_RES": step.sz_res(),
        "EXTRAS_SZ_ARG": extras.sz_arg(),
        "EXTRAS_SZ_RES": extras.sz_res(),
        "VR_INPUTS": vr["q[1]"],
        "VR_PARAMS": vr["gain[1]"],
    }
    for prefix, layout in (
        ("ST", state_layout(nq)),
        ("PAR", param_layout(nq)),
        ("OUT", OUTPUT),
    ):
        for name, (start, _) in layout.spans.items():
            defines[f"{prefix}_{name.upper()}"] = start
    for var in variables:
        if var.causality == "output":
            defines.setdefault("VR_" + var.name.split("[")[0].upper(), vr[var.name])
    lines = [
        "/* Generated by skyscale (cosim/fmu/estimator_fmu.py): do not edit. */",
        "#ifndef SKYSCALE_ESTIMATOR_LAYOUT_H",
        "#define SKYSCALE_ESTIMATOR_LAYOUT_H",
        *(f"#define ESTIMATOR_{k} {v}" for k, v in defines.items()),
        f"#define ESTIMATOR_UNKNOWN_COM_STD {UNKNOWN_COM_STD!r}",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def fmu_parameters(estimator: OnlineEstimator) -> np.ndarray:
    """The FMU's parameter start values: the estimator's ``params``, with
    +inf saturation limits as :data:`NO_LIMIT`."""
    params = np.array(estimator.params, dtype=float)
    params[np.isposinf(params)] = NO_LIMIT
    if not np.isfinite(params).all():
        bad = int(np.flatnonzero(~np.isfinite(params))[0])
        raise ValueError(f"online parameter {bad} is {params[bad]!r}, not finite")
    return params


def export_fmu(
    path: str | Path,
    arm: ArmModel | None = None,
    calibration=None,
    *,
    fmi_version: int = 2,
    **online_options,
) -> Path:
    """Export the online estimator as a co-simulation FMU; return its path.

    Args:
        path: The ``.fmu`` file to write (replaced only by a complete new
            file, once everything has been built).
        arm: The arm (default: the paper's, :meth:`ArmModel.from_urdf`).
        calibration: As for :class:`~estimator.OnlineEstimator` (joint name
            → :class:`ServoCalibration`, a :class:`CalibrationResult`, or
            None for identity): the parameters' start values.
        fmi_version: 2 (FMI 2.0) or 3 (FMI 3.0), co-simulation.
        **online_options: :class:`~estimator.OnlineEstimator` keywords
            (``noise_std``, ``saturation``, ``com`` for a known centre of
            mass [m, tool frame], and the :class:`OnlineTuning` fields).

    Raises:
        InvalidInput: A calibration or option the estimator refuses.
        FmuExportError, CompilerNotFound: The FMU cannot be built (nothing
            is written).
    """
    arm = ArmModel.from_urdf() if arm is None else arm
    estimator = OnlineEstimator(arm, calibration, **online_options)
    params = fmu_parameters(estimator)
    variables = estimator_variables(arm, params)
    step, extras = estimator.step_function, _extras_function(arm)
    generated = _generated_step(step, extras)
    generated["estimator_layout.h"] = _layout_header(arm, variables, step, extras)
    try:
        version = metadata.version("skyscale")
    except metadata.PackageNotFoundError:
        version = "0"
    return build_fmu(
        path,
        model_identifier=MODEL_IDENTIFIER,
        model_name="skyscale online payload estimator",
        description=(
            f"payload mass and centre of mass of the {arm.nq}-joint arm "
            f"({', '.join(arm.joint_names)}) from servo readings and UAV motion"
        ),
        variables=variables,
        model_sources=("model_estimator.c",),
        generated=generated,
        fmi_version=fmi_version,
        step_size=0.02,  # the paper's 50 Hz loop
        version=version,
    )

"""The UAV FMU's model: hector's quadrotor with a cascaded flight controller.

The C model (``c/model_uav.c``) is a 6-DOF rigid body with a quadrotor
mixer, per-rotor thrust limits and motor lag, and a cascaded position and
attitude controller; this module holds its parameters and writes its
variable table (``fmu_variables.c``) and the value references the C reads
(``uav_indices.h``) from one list, so that the three cannot disagree.

Frames: the world is z up (gravity 9.81 m/s² along −z); the body frame sits
at the vehicle's centre of mass, x forward, z along the rotor axes; the
mount frame is the body frame translated by ``mount_position``. Quaternions
are (x, y, z, w), body → world. Every motion output is the mount point's,
where the arm attaches.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from ..exceptions import FmuExportError
from .variables import TIME, Variable, c_table, check_table, vector

#: The FMU's model name (modelIdentifier).
MODEL_NAME = "skyscale_uav"
#: The model's C source, compiled with the wrapper and the generated table.
MODEL_SOURCE = Path(__file__).resolve().parent / "c" / "model_uav.c"
#: Gravity [m/s²], along −z of the world frame (the C model's G).
GRAVITY = 9.81


@dataclass(frozen=True)
class UavParameters:
    """The UAV FMU's parameters (FMI ``parameter``: fixed at initialisation).

    Body and propulsion defaults are hector_quadrotor's (TU Darmstadt): the
    body from example-robot-data ``hector_description/robots/
    quadrotor_base.urdf`` (also ``base_link`` of
    ``urdf/paper_arm_on_quadrotor.urdf``), the propulsion from
    ``hector_quadrotor_model`` (``param/robbe_2827-34_epp1045.yaml``: Roxxy
    2827-34 motor, 10 × 4.5 in propeller; ``matlab/
    parameter_QK_propulsion.m``). The controller gains are this model's own,
    tuned on its linearisation for the defaults (attitude poles at or above
    9.6 rad/s with damping 0.75 or more, vertical 0.86 rad/s, horizontal
    0.36 rad/s, with the motor lag).

    Attributes:
        mass: Vehicle mass without the arm [kg]. hector: 1.477.
        inertia_xx: Inertia about the centre of mass, body frame [kg·m²].
            hector: 0.01152.
        inertia_yy: [kg·m²]. hector: 0.01152.
        inertia_zz: [kg·m²]. hector: 0.0218.
        inertia_xy: Product of inertia [kg·m²] (URDF sign convention, the
            tensor's off-diagonal entry). hector: 0.
        inertia_xz: [kg·m²]. hector: 0.
        inertia_yz: [kg·m²]. hector: 0.
        mount_position: Mount origin in the body frame [m]: the origin of
            ``mount_joint`` (base_link → mount) in
            ``urdf/paper_arm_on_quadrotor.urdf``, (0, 0, −0.06).
        arm_length: Rotor axis to centre distance [m]. hector: l_m = 0.275.
        torque_thrust_ratio: Rotor reaction torque per thrust [m]. hector's
            reaction torque is k_t·F + k_m·ω (k_t = 0.015337 m, k_m =
            −7.0116e-5 N·m·s); at hover (F = m·g/4 = 3.622 N, ω = 485.3
            rad/s from F = CT0s·ω², CT0s = 1.5382e-5 N·s²) that is 0.02153
            N·m, a ratio of 0.005944 m, the one kept here.
        thrust_max: Upper limit of each rotor's thrust [N] (lower: 0).
            hector's motor model in steady state at its 14.8 V supply turns
            the propeller at 788.8 rad/s: 9.57 N (thrust/weight 2.64).
        motor_time_constant: First-order lag of each rotor's thrust [s]; 0
            for instant thrust. hector's motor model linearised at hover:
            its speed's time constant, 0.075 s, which thrust ∝ ω² shares.
        x_configuration: False for the "+" mixer (hector's: rotor 1 on +x,
            2 on +y, 3 on −x, 4 on −y), True for "×" (rotor 1 at +45°, then
            every 90° counter-clockwise seen from above). Rotors 1 and 3
            spin clockwise seen from above (reaction torque along +z).
        kp_xy: Position → velocity gain, horizontal [1/s].
        kp_z: Position → velocity gain, vertical [1/s].
        speed_max_xy: Limit of the horizontal desired speed [m/s].
        speed_max_z: Limit of the vertical desired speed [m/s].
        kv_xy: Velocity → acceleration gain, horizontal [1/s].
        kv_z: Velocity → acceleration gain, vertical [1/s].
        ki_xy: Velocity-error integral gain, horizontal [1/s²].
        ki_z: Velocity-error integral gain, vertical [1/s²].
        integral_limit: Anti-windup: the integral's acceleration per world
            axis stays within ± this [m/s²].
        max_tilt: Largest commanded tilt of the thrust axis [rad].
        ka_roll_pitch: Attitude error → body rate gain, roll and pitch
            [1/s].
        ka_yaw: Attitude error → body rate gain, yaw [1/s].
        kr_roll_pitch: Rate error → angular acceleration gain, roll and
            pitch [1/s].
        kr_yaw: Rate error → angular acceleration gain, yaw [1/s].
        kd_rate: Rate loop's derivative gain (on the measured rate) [-].
        rate_filter_time: Time constant of the first-order filter the
            rate derivative is taken through [s].
        initial_position: Mount point's initial position, world frame [m];
            also the setpoint's start value.
        initial_yaw: Initial yaw about world z [rad]; the controller holds
            it.
        substep: Largest RK4 substep [s]; doStep(h) takes ceil(h/substep)
            equal substeps.
    """

    mass: float = 1.477
    inertia_xx: float = 0.01152
    inertia_yy: float = 0.01152
    inertia_zz: float = 0.0218
    inertia_xy: float = 0.0
    inertia_xz: float = 0.0
    inertia_yz: float = 0.0
    mount_position: tuple[float, float, float] = (0.0, 0.0, -0.06)
    arm_length: float = 0.275
    torque_thrust_ratio: float = 0.005944
    thrust_max: float = 9.57
    motor_time_constant: float = 0.075
    x_configuration: bool = False
    kp_xy: float = 0.8
    kp_z: float = 1.2
    speed_max_xy: float = 2.0
    speed_max_z: float = 1.0
    kv_xy: float = 2.5
    kv_z: float = 5.0
    ki_xy: float = 1.0
    ki_z: float = 6.0
    integral_limit: float = 5.0
    max_tilt: float = 0.5236
    ka_roll_pitch: float = 5.0
    ka_yaw: float = 2.0
    kr_roll_pitch: float = 25.0
    kr_yaw: float = 10.0
    kd_rate: float = 1.0
    rate_filter_time: float = 0.01
    initial_position: tuple[float, float, float] = (0.0, 0.0, 1.0)
    initial_yaw: float = 0.0
    substep: float = 1e-3

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if isinstance(value, tuple) and len(values) != 3:
                raise FmuExportError(f"UavParameters.{f.name}: needs 3 values")
            if not all(math.isfinite(float(v)) for v in values):
                raise FmuExportError(
                    f"UavParameters.{f.name} = {value!r} is not finite"
                )
        for name in _POSITIVE:
            if getattr(self, name) <= 0:
                raise FmuExportError(f"UavParameters.{name} must be > 0")
        for name in _NON_NEGATIVE:
            if getattr(self, name) < 0:
                raise FmuExportError(f"UavParameters.{name} must be >= 0")
        if not 0 < self.max_tilt < math.pi / 2:
            raise FmuExportError("UavParameters.max_tilt must be in (0, π/2) rad")
        i = self.inertia_matrix()
        minors = (i[0][0], i[0][0] * i[1][1] - i[0][1] ** 2, _det3(i))
        if min(minors) <= 0:
            raise FmuExportError("UavParameters: the inertia is not positive definite")

    def inertia_matrix(self) -> tuple[tuple[float, float, float], ...]:
        """The inertia tensor about the centre of mass, body frame [kg·m²]."""
        return (
            (self.inertia_xx, self.inertia_xy, self.inertia_xz),
            (self.inertia_xy, self.inertia_yy, self.inertia_yz),
            (self.inertia_xz, self.inertia_yz, self.inertia_zz),
        )

    @classmethod
    def from_urdf(
        cls, path: str | Path, base_link: str, mount_joint: str, **overrides: object
    ) -> UavParameters:
        """Body mass, inertia and mount position from a URDF (rest default).

        Args:
            path: URDF file.
            base_link: The UAV body's link; its inertial origin must be the
                link origin with no rotation (the C model's body frame sits
                at the centre of mass).
            mount_joint: The fixed joint from ``base_link`` to the mount; its
                origin must carry no rotation (mount axes = body axes).
            overrides: Any other field.
        """
        from lxml import etree

        root = etree.parse(str(path)).getroot()
        link = root.find(f"link[@name='{base_link}']")
        joint = root.find(f"joint[@name='{mount_joint}']")
        if link is None or link.find("inertial") is None or joint is None:
            raise FmuExportError(
                f"{path}: no inertial link {base_link!r} or joint {mount_joint!r}"
            )
        inertial = link.find("inertial")
        for element, what in ((inertial, base_link), (joint, mount_joint)):
            origin = element.find("origin")
            xyz = _floats(origin, "xyz") if element is inertial else (0.0, 0.0, 0.0)
            if any(_floats(origin, "rpy")) or any(xyz):
                raise FmuExportError(
                    f"{path}: {what}'s origin is offset or rotated, which the "
                    "UAV model's frames do not allow"
                )
        inertia = inertial.find("inertia")
        values: dict[str, object] = {
            "mass": float(inertial.find("mass").get("value")),
            "mount_position": _floats(joint.find("origin"), "xyz"),
        }
        for axes in ("xx", "yy", "zz", "xy", "xz", "yz"):
            values[f"inertia_{axes}"] = float(inertia.get("i" + axes, "0"))
        values.update(overrides)
        return cls(**values)


#: Parameters that must be > 0, and >= 0 (the C model checks the same).
_POSITIVE = ("mass", "arm_length", "torque_thrust_ratio", "thrust_max")
_POSITIVE += ("rate_filter_time", "substep")
_NON_NEGATIVE = ("motor_time_constant", "kp_xy", "kp_z", "speed_max_xy")
_NON_NEGATIVE += ("speed_max_z", "kv_xy", "kv_z", "ki_xy", "ki_z", "integral_limit")
_NON_NEGATIVE += ("ka_roll_pitch", "ka_yaw", "kr_roll_pitch", "kr_yaw", "kd_rate")


def _det3(a) -> float:
    return (
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    )


def _floats(element, attribute: str) -> tuple[float, ...]:
    if element is None:
        return (0.0, 0.0, 0.0)
    return tuple(float(v) for v in element.get(attribute, "0 0 0").split())


def _hover_thrust(params: UavParameters) -> float:
    """A rotor's thrust in the trim the model starts in (no wrench) [N]."""
    return min(params.mass * GRAVITY / 4, params.thrust_max)


def _axes(
    name: str, causality: str, starts, text: str, unit: str = "", axes: str = "xyz"
) -> list[Variable]:
    """``name[1..n]``, ``{axis}`` in ``text`` naming each element's axis."""
    return [
        Variable(f"{name}[{i}]", causality, start, text.format(axis=axis), unit)
        for i, (axis, start) in enumerate(zip(axes, starts, strict=True), start=1)
    ]


def uav_variables(params: UavParameters | None = None) -> list[Variable]:
    """The UAV FMU's variables, in value-reference order.

    Inputs, then outputs, then parameters; each vector's elements are
    contiguous (``uav_indices.h`` names each vector's first reference).
    """
    p = params or UavParameters()
    zero = (0.0, 0.0, 0.0)
    mount = "of the mount point (body origin + mount_position)"
    at_end = "from the dynamics at the step's end"
    half_yaw = p.initial_yaw / 2
    return [
        *_axes(
            "wrench",
            "input",
            zero,
            "force {axis} the arm exerts on the UAV at the mount, mount frame "
            "(an arm hanging in hover: (0, 0, -m_arm g))",
            "N",
        ),
        *(
            replace(var, name=f"wrench[{k}]")
            for k, var in enumerate(
                _axes(
                    "torque",
                    "input",
                    zero,
                    "torque {axis} about the mount origin the arm exerts on the "
                    "UAV, mount frame",
                    "N.m",
                ),
                start=4,
            )
        ),
        Variable(
            "payload_mass",
            "input",
            0.0,
            "mass hanging at the mount the controller feeds forward (< 0: 0)",
            "kg",
        ),
        *_axes(
            "payload_com",
            "input",
            zero,
            "centre of mass {axis} of payload_mass, mount frame (feed-forward)",
            "m",
        ),
        *_axes(
            "setpoint",
            "input",
            p.initial_position,
            "desired position {axis} " + mount + ", world frame (z up)",
            "m",
        ),
        *_axes(
            "position",
            "output",
            p.initial_position,
            "position {axis} " + mount + ", world frame (z up)",
            "m",
        ),
        *_axes("velocity", "output", zero, "velocity {axis} " + mount, "m/s"),
        *_axes(
            "quat",
            "output",
            (0.0, 0.0, math.sin(half_yaw), math.cos(half_yaw)),
            "attitude quaternion (x, y, z, w), element {axis}, body (= mount) to world",
            axes="xyzw",
        ),
        *_axes(
            "omega",
            "output",
            zero,
            "angular velocity {axis} of the body (= mount), mount frame",
            "rad/s",
        ),
        *_axes(
            "acc",
            "output",
            zero,
            "acceleration {axis} " + mount + ", world frame, gravity excluded "
            "(d2p/dt2), " + at_end,
            "m/s2",
        ),
        *_axes(
            "domega",
            "output",
            zero,
            "angular acceleration {axis} of the body (= mount), mount frame, " + at_end,
            "rad/s2",
        ),
        *vector(
            "thrust",
            "output",
            (_hover_thrust(p),) * 4,
            "thrust of rotor {i} along body z, at the step's end",
            "N",
        ),
        Variable(
            "saturated",
            "output",
            float(p.mass * GRAVITY > 4 * p.thrust_max),
            "a rotor's command was clipped to [0, thrust_max] in the last step",
            type="Boolean",
        ),
        *_parameters(p),
    ]


def _parameters(p: UavParameters) -> list[Variable]:
    variables: list[Variable] = []
    for name, value in asdict(p).items():
        unit = next((u for k, u in _UNITS.items() if name.startswith(k)), "")
        text = _PARAMETER_TEXT[name]
        if isinstance(value, tuple):
            variables += _axes(name, "parameter", value, text, unit)
        elif isinstance(value, bool):
            variables.append(Variable(name, "parameter", value, text, "", "Boolean"))
        else:
            variables.append(Variable(name, "parameter", value, text, unit))
    return variables


#: Parameter units, by name prefix.
_UNITS = {
    "mass": "kg",
    "inertia": "kg.m2",
    "mount_position": "m",
    "arm_length": "m",
    "torque_thrust_ratio": "m",
    "thrust_max": "N",
    "motor_time_constant": "s",
    "kp": "1/s",
    "speed_max": "m/s",
    "kv": "1/s",
    "ki": "1/s2",
    "integral_limit": "m/s2",
    "max_tilt": "rad",
    "ka": "1/s",
    "kr": "1/s",
    "rate_filter_time": "s",
    "initial_position": "m",
    "initial_yaw": "rad",
    "substep": "s",
}

_PARAMETER_TEXT = {
    "mass": "vehicle mass without the arm",
    "inertia_xx": "inertia xx about the centre of mass, body frame",
    "inertia_yy": "inertia yy about the centre of mass, body frame",
    "inertia_zz": "inertia zz about the centre of mass, body frame",
    "inertia_xy": "inertia tensor entry xy, body frame",
    "inertia_xz": "inertia tensor entry xz, body frame",
    "inertia_yz": "inertia tensor entry yz, body frame",
    "mount_position": "mount origin {axis}, body frame (mount axes = body axes)",
    "arm_length": "rotor axis to centre distance",
    "torque_thrust_ratio": "rotor reaction torque per thrust",
    "thrust_max": "largest thrust of one rotor (smallest: 0)",
    "motor_time_constant": "first-order lag of each rotor's thrust (0: instant)",
    "x_configuration": "true: x mixer (rotor 1 at +45 deg); false: + (rotor 1 on +x)",
    "kp_xy": "position error to desired velocity gain, horizontal",
    "kp_z": "position error to desired velocity gain, vertical",
    "speed_max_xy": "limit of the desired horizontal speed",
    "speed_max_z": "limit of the desired vertical speed",
    "kv_xy": "velocity error to acceleration gain, horizontal",
    "kv_z": "velocity error to acceleration gain, vertical",
    "ki_xy": "velocity error integral gain, horizontal",
    "ki_z": "velocity error integral gain, vertical",
    "integral_limit": "bound of the velocity integral's acceleration, per axis",
    "max_tilt": "largest commanded tilt of the thrust axis",
    "ka_roll_pitch": "attitude error to body rate gain, roll and pitch",
    "ka_yaw": "attitude error to body rate gain, yaw",
    "kr_roll_pitch": "rate error to angular acceleration gain, roll and pitch",
    "kr_yaw": "rate error to angular acceleration gain, yaw",
    "kd_rate": "rate loop derivative gain, on the filtered measured rate",
    "rate_filter_time": "time constant of the rate derivative's filter",
    "initial_position": "initial position {axis} of the mount point, world frame",
    "initial_yaw": "initial yaw about world z, held by the controller",
    "substep": "largest RK4 substep of the internal integration",
}


def _c_name(name: str) -> str:
    return name.split("[")[0].upper()


def uav_indices_header(variables: list[Variable]) -> str:
    """``uav_indices.h``: each variable group's first value reference.

    A vector ``name[1..n]`` becomes ``VR_NAME`` (the reference of
    ``name[1]``) and ``N_NAME`` (n); a scalar becomes ``VR_NAME``.
    """
    check_table(variables)
    groups: dict[str, list[int]] = {}
    for k, var in enumerate(variables):
        groups.setdefault(var.name.split("[")[0], []).append(k)
    lines = [
        "/* Generated by skyscale (cosim/fmu/uav_fmu.py): do not edit. */",
        "#ifndef SKYSCALE_UAV_INDICES_H",
        "#define SKYSCALE_UAV_INDICES_H",
        "",
        f"#define UAV_N_VARIABLES {len(variables)}",
    ]
    for base, refs in groups.items():
        if refs != list(range(refs[0], refs[0] + len(refs))):
            raise FmuExportError(f"variables {base}[...] are not contiguous")
        lines.append(f"#define VR_{_c_name(base)} {refs[0]}")
        if "[" in variables[refs[0]].name:
            lines.append(f"#define N_{_c_name(base)} {len(refs)}")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def uav_token(variables: list[Variable]) -> str:
    """A GUID-shaped instantiation token that changes with the table."""
    text = repr([(v.name, v.causality, v.start, v.unit, v.type) for v in variables])
    digest = hashlib.sha256((MODEL_NAME + text).encode()).hexdigest()
    d = digest[:32]
    return "{" + f"{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}" + "}"


def uav_sources(
    params: UavParameters | None = None, token: str | None = None
) -> dict[str, str]:
    """The generated C files of the UAV FMU: file name → text.

    ``fmu_variables.c`` (the wrapper's variable table) and ``uav_indices.h``
    (included by ``model_uav.c``); compile them with :data:`MODEL_SOURCE`
    and the wrapper, with the folder holding ``uav_indices.h`` and
    ``fmu_model.h`` on the include path.

    Args:
        params: The parameters' start values (default: hector's).
        token: Instantiation token (GUID); default :func:`uav_token`.
    """
    variables = uav_variables(params)
    return {
        "fmu_variables.c": c_table(
            variables, MODEL_NAME, token or uav_token(variables)
        ),
        "uav_indices.h": uav_indices_header(variables),
    }


def export_uav_fmu(
    path: str | Path, params: UavParameters | None = None, *, fmi_version: int = 2
) -> Path:
    """Export the UAV model as a co-simulation FMU (FMI 2.0 or 3.0).

    Args:
        path: The ``.fmu`` to write (replaced only by a complete new file).
        params: The parameters' start values (default: hector's); each stays
            settable before initialisation.
        fmi_version: 2 or 3.

    Raises:
        FmuExportError, CompilerNotFound: As :func:`~cosim.fmu.build.build_fmu`.
    """
    from .build import build_fmu  # build imports nothing of this module

    variables = uav_variables(params)
    return build_fmu(
        path,
        model_identifier=MODEL_NAME,
        model_name="skyscale quadrotor UAV",
        description=(
            "6-DOF quadrotor (hector_quadrotor's body and propulsion) with a "
            "cascaded position and attitude controller; the arm's wrench and "
            "the payload feed-forward as inputs; the mount point's motion out"
        ),
        variables=variables,
        model_sources=(MODEL_SOURCE.name,),
        # the wrapper appends time (last): the C checks the whole count
        generated={"uav_indices.h": uav_indices_header([*variables, TIME])},
        fmi_version=fmi_version,
        step_size=0.002,
    )

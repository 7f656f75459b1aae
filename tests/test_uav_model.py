"""The UAV FMU's C model (``cosim/fmu/c/model_uav.c``), driven directly.

A small C driver (written here, compiled with the model and its generated
variable table into a shared library) plays the FMI wrapper: it holds the
variables, the state and a logger that keeps what the model says. The model
is checked against physics (hover, the arm's weight, feed-forward), against
its numpy twin ``uav_reference.py``, and for bad input and instance
independence.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pytest
from lxml import etree
from uav_reference import G, UavInputs, UavReference

from cosim.fmu.uav_fmu import MODEL_SOURCE, UavParameters, uav_sources, uav_variables
from cosim.fmu.variables import index
from dynamics import example_robot_data_urdf, urdf_path

OK, WARNING, DISCARD, ERROR = range(4)
VARIABLES = uav_variables()
REF = index(VARIABLES)
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
# the same arithmetic as numpy's, operation by operation (no fused multiply-add)
CFLAGS += ["-ffp-contract=off", "-fPIC"]

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmu_model.h"

typedef struct {
    fmu_model m;
    char log[16384];
} instance;

static void keep(void *wrapper, int status, const char *category,
                 const char *message) {
    instance *inst = wrapper;
    size_t n = strlen(inst->log);
    snprintf(inst->log + n, sizeof inst->log - n, "%d %s %s\n", status,
             category, message);
}

instance *drv_new(void) {
    instance *inst = calloc(1, sizeof *inst);
    inst->m.vars = malloc(FMU_N_VARIABLES * sizeof(double));
    memcpy(inst->m.vars, FMU_START, FMU_N_VARIABLES * sizeof(double));
    inst->m.state = calloc(MODEL_STATE_SIZE, sizeof(double));
    inst->m.work = calloc(MODEL_WORK_SIZE, sizeof(double));
    inst->m.iwork = calloc(MODEL_IWORK_SIZE, sizeof(long long));
    inst->m.log = keep;
    inst->m.wrapper = inst;
    return inst;
}

void drv_free(instance *inst) {
    free(inst->m.vars);
    free(inst->m.state);
    free(inst->m.work);
    free(inst->m.iwork);
    free(inst);
}

double *drv_vars(instance *inst) { return inst->m.vars; }
double *drv_state(instance *inst) { return inst->m.state; }
const char *drv_log(instance *inst) { return inst->log; }
void drv_clear_log(instance *inst) { inst->log[0] = 0; }
size_t drv_n_vars(void) { return FMU_N_VARIABLES; }
size_t drv_state_size(void) { return MODEL_STATE_SIZE; }
int drv_init(instance *inst, double t) { return model_init(&inst->m, t); }
int drv_step(instance *inst, double t, double h) {
    return model_step(&inst->m, t, h);
}
"""


def _compiler() -> str:
    for cc in ("cc", "gcc", "clang"):
        if shutil.which(cc):
            return cc
    pytest.skip("no C compiler")


@pytest.fixture(scope="session")
def build(tmp_path_factory):
    """The model, its table and the driver, built once: (library, folder)."""
    folder = tmp_path_factory.mktemp("uav_model")
    for name, text in uav_sources().items():
        (folder / name).write_text(text)
    (folder / "driver.c").write_text(DRIVER)
    include = ["-I", str(folder), "-I", str(MODEL_SOURCE.parent)]
    cc = _compiler()
    subprocess.run(
        [cc, *CFLAGS, *include, "-c", str(MODEL_SOURCE), "-o", "model_uav.o"],
        cwd=folder,
        check=True,
    )
    library = folder / "libuav.so"
    subprocess.run(
        [cc, *CFLAGS, *include, "-shared", "-o", str(library), "model_uav.o"]
        + ["fmu_variables.c", "driver.c", "-lm"],
        cwd=folder,
        check=True,
    )
    lib = ctypes.CDLL(str(library))
    lib.drv_new.restype = ctypes.c_void_p
    lib.drv_free.argtypes = [ctypes.c_void_p]
    for name in ("drv_vars", "drv_state"):
        getattr(lib, name).restype = ctypes.POINTER(ctypes.c_double)
        getattr(lib, name).argtypes = [ctypes.c_void_p]
    lib.drv_log.restype = ctypes.c_char_p
    lib.drv_log.argtypes = [ctypes.c_void_p]
    lib.drv_clear_log.argtypes = [ctypes.c_void_p]
    lib.drv_n_vars.restype = ctypes.c_size_t
    lib.drv_state_size.restype = ctypes.c_size_t
    lib.drv_init.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.drv_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double]
    return lib, folder


class Uav:
    """One model instance, as the wrapper would hold it."""

    def __init__(self, lib, params: UavParameters | None = None) -> None:
        self.lib = lib
        self.handle = lib.drv_new()
        n = lib.drv_n_vars()
        self.vars = np.ctypeslib.as_array(lib.drv_vars(self.handle), (n,))
        self.state = np.ctypeslib.as_array(
            lib.drv_state(self.handle), (lib.drv_state_size(),)
        )
        self.t = 0.0
        if params is not None:
            for var in uav_variables(params):
                if var.causality == "parameter":
                    self.vars[REF[var.name]] = var.start

    def __del__(self) -> None:
        self.lib.drv_free(self.handle)

    def set(self, name: str, values) -> None:
        values = np.atleast_1d(np.asarray(values, dtype=float))
        first = REF[name if len(values) == 1 and name in REF else f"{name}[1]"]
        self.vars[first : first + len(values)] = values

    def get(self, name: str) -> np.ndarray | float:
        if name in REF:
            return float(self.vars[REF[name]])
        refs = [k for n, k in REF.items() if n.startswith(name + "[")]
        return self.vars[refs].copy()

    def inputs(self, u: UavInputs) -> None:
        self.set("wrench", u.wrench)
        self.set("payload_mass", u.payload_mass)
        self.set("payload_com", u.payload_com)
        self.set("setpoint", u.setpoint)

    def init(self) -> int:
        return self.lib.drv_init(self.handle, 0.0)

    def step(self, h: float) -> int:
        status = self.lib.drv_step(self.handle, self.t, h)
        self.t += h
        return status

    @property
    def log(self) -> str:
        return self.lib.drv_log(self.handle).decode()


OUTPUTS = ("position", "velocity", "quat", "omega", "acc", "domega", "thrust")


def _run(uav: Uav, seconds: float, h: float = 0.01) -> dict[str, np.ndarray]:
    """Steps for ``seconds``; every output's trajectory, one row a step."""
    rows: dict[str, list] = {name: [] for name in OUTPUTS}
    for _ in range(round(seconds / h)):
        assert uav.step(h) == OK, uav.log
        for name in OUTPUTS:
            rows[name].append(uav.get(name))
    return {name: np.array(rows[name]) for name in OUTPUTS}


def _hanging_arm(mass: float) -> UavInputs:
    return UavInputs(wrench=(0.0, 0.0, -mass * G, 0.0, 0.0, 0.0))


def test_defaults_are_hectors_and_the_urdfs():
    """Body from hector's URDF, mount from paper_arm_on_quadrotor.urdf."""
    ours = UavParameters.from_urdf(
        urdf_path("paper_arm_on_quadrotor.urdf"), "base_link", "mount_joint"
    )
    assert ours == UavParameters()
    hector = example_robot_data_urdf("hector_description/robots/quadrotor_base.urdf")
    inertial = etree.parse(str(hector)).getroot().find("link[@name='base_link']")
    inertial = inertial.find("inertial")
    assert float(inertial.find("mass").get("value")) == ours.mass
    inertia = inertial.find("inertia")
    for axes in ("xx", "yy", "zz", "xy", "xz", "yz"):
        assert float(inertia.get("i" + axes)) == getattr(ours, "inertia_" + axes)


def test_indices_header_names_each_group_first_reference(build):
    _, folder = build
    header = (folder / "uav_indices.h").read_text()
    defines = dict(re.findall(r"#define (VR_\w+) (\d+)", header))
    for name, ref in REF.items():
        base, _, element = name.partition("[")
        if element in ("", "1]"):
            assert int(defines["VR_" + base.upper()]) == ref
    assert f"#define UAV_N_VARIABLES {len(VARIABLES)}" in header


def test_model_object_needs_only_libc_libm_and_holds_no_mutable_data(build):
    _, folder = build
    if not shutil.which("nm"):
        pytest.skip("no nm")
    listing = subprocess.run(
        ["nm", str(folder / "model_uav.o")], capture_output=True, text=True, check=True
    ).stdout
    undefined = set(re.findall(r"^\s+U (\w+)$", listing, re.M))
    table = {"FMU_NAMES", "FMU_N_VARIABLES", "FMU_START", "_GLOBAL_OFFSET_TABLE_"}
    libm = {"sqrt", "hypot", "fmax", "fmin", "tan", "sin", "cos", "sincos", "ceil"}
    libc = {"snprintf", "memcpy", "memset", "__stack_chk_fail"}
    assert undefined <= table | libm | libc, undefined - table - libm - libc
    writable = re.findall(r"^\S+ [DdBbCG] (\S+)$", listing, re.M)
    assert writable == [], f"writable globals: {writable}"


def test_hover_stays_put_at_the_weight(build):
    lib, _ = build
    uav = Uav(lib)
    assert uav.init() == OK, uav.log
    start = uav.get("position")
    assert start == pytest.approx([0.0, 0.0, 1.0], abs=1e-15)
    run = _run(uav, 10.0)
    assert np.abs(run["position"] - start).max() < 1e-12
    assert np.abs(run["velocity"]).max() < 1e-12
    assert np.abs(run["acc"]).max() < 1e-12
    assert np.abs(run["omega"]).max() < 1e-12
    weight = UavParameters().mass * G
    assert run["thrust"].sum(axis=1) == pytest.approx(weight, rel=1e-13)
    assert uav.get("saturated") == 0


def _sag(lib, feed_forward: bool, params: UavParameters, arm_mass: float = 0.3):
    """Hover, then the arm's weight at t = 1 s: (lowest z, final z) [m]."""
    uav = Uav(lib, params)
    assert uav.init() == OK
    _run(uav, 1.0)
    uav.inputs(_hanging_arm(arm_mass))
    if feed_forward:
        uav.set("payload_mass", arm_mass)
    run = _run(uav, 15.0)
    z = run["position"][:, 2]
    return z.min(), z[-1], run


def test_arm_weight_sags_and_the_integral_brings_it_back(build):
    lib, _ = build
    lowest, final, run = _sag(lib, False, UavParameters())
    assert 1.0 - lowest > 0.1  # a 0.3 kg step on a 1.48 kg vehicle: 0.16 m
    assert abs(final - 1.0) < 1e-4
    # back in hover, the rotors carry vehicle and arm
    weight = (UavParameters().mass + 0.3) * G
    assert run["thrust"][-1].sum() == pytest.approx(weight, rel=1e-4)


@pytest.mark.parametrize("lag", [0.075, 0.0], ids=["motor_lag", "instant"])
def test_feed_forward_of_the_payload_mass_shrinks_the_sag(build, lag):
    lib, _ = build
    params = UavParameters(motor_time_constant=lag)
    lowest, _, _ = _sag(lib, False, params)
    lowest_ff, final_ff, _ = _sag(lib, True, params)
    if lag:  # only while the rotors catch up with the step: 0.02 m of 0.16
        assert 1.0 - lowest_ff < 0.2 * (1.0 - lowest)
    else:
        assert 1.0 - lowest_ff < 1e-12
    assert abs(final_ff - 1.0) < 1e-4


@pytest.mark.parametrize("lag", [0.075, 0.0], ids=["motor_lag", "instant"])
def test_feed_forward_of_the_payload_com_cancels_its_moment(build, lag):
    """An arm hanging off-centre: with its CoM fed forward it barely moves."""
    lib, _ = build
    mass, com = 0.3, np.array([0.05, -0.02, -0.1])
    force = np.array([0.0, 0.0, -mass * G])
    tilts, drifts = [], []
    for feed in (False, True):
        uav = Uav(lib, UavParameters(motor_time_constant=lag))
        assert uav.init() == OK
        uav.set("wrench", np.r_[force, np.cross(com, force)])
        if feed:
            uav.set("payload_mass", mass)
            uav.set("payload_com", com)
        run = _run(uav, 3.0)
        tilts.append(np.abs(run["quat"][:, :2]).max())
        drifts.append(np.abs(run["position"][:, :2]).max())
    assert tilts[0] > 0.02 and drifts[0] > 0.3  # 0.05 rad/2 and 0.44 m
    if lag:
        assert tilts[1] < 0.5 * tilts[0] and drifts[1] < 0.15 * drifts[0]
    else:
        assert tilts[1] < 1e-12 and drifts[1] < 1e-12


LIMITED = UavParameters(
    thrust_max=5.0, speed_max_xy=0.8, integral_limit=0.3, max_tilt=0.2
)


@pytest.mark.parametrize(
    "params",
    [
        UavParameters(initial_yaw=0.4),
        UavParameters(x_configuration=True, motor_time_constant=0.0, substep=2e-3),
        LIMITED,
    ],
    ids=["plus_lag", "x_instant", "limits"],
)
@pytest.mark.slow
def test_c_model_equals_numpy_reference(build, params):
    """3 s after a setpoint step, with the arm's wrench and feed-forward."""
    lib, _ = build
    far = params is LIMITED  # rotors, speed, tilt and integral at their limits
    u = UavInputs(
        wrench=(0.3, -0.2, -2.5, 0.02, -0.01, 0.005),
        payload_mass=0.2,
        payload_com=(0.01, 0.02, -0.1),
        setpoint=(3.0, -2.0, 2.5) if far else (1.0, -0.5, 1.6),
    )
    uav = Uav(lib, params)
    reference = UavReference(params)
    start = UavInputs(setpoint=params.initial_position)
    uav.inputs(start)
    assert uav.init() == OK
    expected = reference.init(start)
    for name in OUTPUTS:
        np.testing.assert_allclose(uav.get(name), expected[name], atol=1e-12)
    uav.inputs(u)
    rows: dict[str, list] = {name: [] for name in OUTPUTS}
    saturated = []
    for _ in range(300):
        assert uav.step(0.01) == OK
        expected = reference.step(0.01, u)
        for name in OUTPUTS:
            rows[name].append((uav.get(name), expected[name]))
        saturated.append((uav.get("saturated"), expected["saturated"]))
    for name in OUTPUTS:
        got, want = (np.array(side) for side in zip(*rows[name], strict=True))
        scale = np.abs(want).max()
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale, err_msg=name)
    assert [a for a, _ in saturated] == [b for _, b in saturated]
    assert (sum(a for a, _ in saturated) > 50) == far
    assert (np.abs(uav.state[13:16]) == params.integral_limit).any() == far


def test_acc_and_domega_are_the_derivatives_of_velocity_and_omega(build):
    lib, _ = build
    uav = Uav(lib)
    assert uav.init() == OK
    uav.inputs(UavInputs(wrench=(0.2, 0, -2, 0.01, 0, 0), setpoint=(0.5, 0.3, 1.2)))
    _run(uav, 0.5)
    h = 1e-4
    rows = _run(uav, 4 * h, h)
    for value, rate in (("velocity", "acc"), ("omega", "domega")):
        central = (rows[value][2] - rows[value][0]) / (2 * h)
        np.testing.assert_allclose(central, rows[rate][1], rtol=1e-5, atol=1e-6)


def test_nan_input_warns_names_it_and_keeps_its_last_value(build):
    lib, _ = build
    held, broken = Uav(lib), Uav(lib)
    for uav in (held, broken):
        assert uav.init() == OK
        uav.inputs(_hanging_arm(0.2))
        _run(uav, 0.5)
    broken.set("wrench[3]", math.nan)
    broken.set("setpoint[1]", math.inf)
    for _ in range(20):
        assert broken.step(0.01) == WARNING
        assert held.step(0.01) == OK
    assert "wrench[3]" in broken.log and "setpoint[1]" in broken.log
    assert "logStatusWarning" in broken.log
    for name in OUTPUTS:
        assert np.all(np.isfinite(broken.get(name)))
        np.testing.assert_array_equal(broken.get(name), held.get(name))


def test_nan_input_at_initialisation_takes_its_start_value(build):
    lib, _ = build
    uav = Uav(lib)
    uav.set("payload_mass", math.nan)
    assert uav.init() == WARNING
    assert "payload_mass" in uav.log
    assert np.all(np.isfinite(uav.get("thrust")))


def test_bad_parameter_is_an_error_naming_it(build):
    lib, _ = build
    uav = Uav(lib)
    uav.set("mass", 0.0)
    assert uav.init() == ERROR
    assert "mass" in uav.log
    uav = Uav(lib)
    uav.set("inertia_xy", 0.02)  # |ixy| > ixx: not positive definite
    assert uav.init() == ERROR
    assert "inertia" in uav.log


def test_thrust_limits_hold_and_saturation_is_reported(build):
    lib, _ = build
    uav = Uav(lib)
    assert uav.init() == OK
    # more than the four rotors can lift: all run at their limit
    uav.inputs(_hanging_arm(3.0))
    run = _run(uav, 2.0)
    assert uav.get("saturated") == 1
    limit = UavParameters().thrust_max
    assert run["thrust"].max() <= limit and run["thrust"].min() >= 0
    assert run["thrust"][-1] == pytest.approx([limit] * 4, rel=1e-9)


def test_instances_do_not_interfere(build):
    lib, _ = build
    inputs = (_hanging_arm(0.25), UavInputs(setpoint=(0.4, -0.3, 1.5)))

    def alone(u):
        uav = Uav(lib)
        uav.init()
        uav.inputs(u)
        return _run(uav, 1.0)

    expected = [alone(u) for u in inputs]
    pair = [Uav(lib), Uav(lib)]
    for uav, u in zip(pair, inputs, strict=True):
        uav.init()
        uav.inputs(u)
    rows = [{name: [] for name in OUTPUTS} for _ in pair]
    for _ in range(100):
        for uav, row in zip(pair, rows, strict=True):
            assert uav.step(0.01) == OK
            for name in OUTPUTS:
                row[name].append(uav.get(name))
    for row, want in zip(rows, expected, strict=True):
        for name in OUTPUTS:
            np.testing.assert_array_equal(np.array(row[name]), want[name])


def test_restored_state_and_variables_replay_the_same_steps(build):
    """All an instance needs is m->state and m->vars (what FMI state saves)."""
    lib, _ = build
    uav = Uav(lib)
    uav.init()
    uav.inputs(UavInputs(setpoint=(0.3, 0.2, 1.4)))
    _run(uav, 0.5)
    saved = uav.state.copy(), uav.vars.copy()
    first = _run(uav, 0.5)
    uav.state[:], uav.vars[:] = saved
    again = _run(uav, 0.5)
    for name in OUTPUTS:
        np.testing.assert_array_equal(again[name], first[name])


def test_step_size_is_split_into_equal_substeps(build):
    """doStep(h) with h not a multiple of the substep, and h = 0, behave."""
    lib, _ = build
    uav = Uav(lib)
    uav.init()
    uav.inputs(UavInputs(setpoint=(0.0, 0.0, 1.5)))
    assert uav.step(0.0105) == OK
    assert uav.step(0.0) == OK
    assert uav.step(-1.0) == ERROR
    reference = UavReference(UavParameters())
    reference.init(UavInputs())
    want = reference.step(0.0105, UavInputs(setpoint=(0.0, 0.0, 1.5)))
    np.testing.assert_allclose(uav.get("position"), want["position"], atol=1e-13)


def test_parameters_are_checked_before_export():
    with pytest.raises(ValueError, match="mass"):
        UavParameters(mass=0.0)
    with pytest.raises(ValueError, match="inertia"):
        UavParameters(inertia_xy=0.02)
    with pytest.raises(ValueError, match="max_tilt"):
        UavParameters(max_tilt=2.0)
    assert replace(UavParameters(), mass=2.0).mass == 2.0


def test_a_diverging_step_is_an_error_and_leaves_the_state(build):
    lib, _ = build
    uav = Uav(lib)
    uav.init()
    _run(uav, 0.1)
    before = uav.state.copy(), uav.get("position")
    uav.set("wrench[1]", 1e300)  # finite, but no vehicle survives it
    assert uav.step(0.01) == ERROR
    assert "diverged" in uav.log
    np.testing.assert_array_equal(uav.state, before[0])
    np.testing.assert_array_equal(uav.get("position"), before[1])

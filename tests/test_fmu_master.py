"""The co-simulation master's pieces: FmuSlave, UavCoupling, MountMotion, a run."""

from __future__ import annotations

import numpy as np
import pytest
from stand_in_uav import KP, UAV_MASS, build_stand_in_uav

from cosim.exceptions import ScenarioError
from cosim.fmu.fmu_slave import FmuSlave, FmuVariableError
from cosim.fmu.uav_coupling import MountMotion, UavCoupling


@pytest.fixture(scope="module")
def stand_in_uav(tmp_path_factory):
    return build_stand_in_uav(tmp_path_factory.mktemp("uav") / "point_uav.fmu")


@pytest.fixture(scope="module", params=[2, 3])
def estimator_fmu(request, tmp_path_factory):
    from cosim.fmu import export_fmu

    path = tmp_path_factory.mktemp(f"est{request.param}") / "estimator.fmu"
    return export_fmu(path, fmi_version=request.param), request.param


def test_slave_runs_the_estimator_fmu_like_the_python_estimator(estimator_fmu):
    from dynamics import ArmModel, Payload
    from estimator import OnlineEstimator

    path, version = estimator_fmu
    arm = ArmModel.from_urdf()
    q = np.radians([45.0, 45.0])
    tau = arm.joint_torques(q, payload=Payload(0.273))
    python = OnlineEstimator(arm)
    names = ["q[1]", "q[2]", "tau[1]", "tau[2]", "base_quat[4]"]
    with FmuSlave(path, "est", {"gate": 5.0}) as slave:
        assert slave.fmi_version == version
        assert slave.get("gate")[0] == 5.0  # a parameter set by name
        for k in range(20):
            slave.set(names, [*q, *tau, 1.0])
            slave.step(k * 0.02, 0.02)
            expected = python.update(k * 0.02, q, tau)
        mass, valid = slave.get(["mass", "valid"])
        assert mass == pytest.approx(expected.mass, rel=1e-9)
        assert valid == float(expected.valid)  # a Boolean, read as 0/1
        assert slave.get("events")[0] == float(int(slave.get("events")[0]))


def test_slave_names_the_fmu_and_close_variables(estimator_fmu):
    path, _ = estimator_fmu
    with FmuSlave(path) as slave:
        with pytest.raises(FmuVariableError) as err:
            slave.get(["mass", "mas_std"])
        assert err.value.name == "mas_std"
        assert "mass_std" in err.value.close
        assert str(path) in str(err.value)
        with pytest.raises(FmuVariableError, match="is an output, not an input"):
            slave.check(["mass"], causality="input")
    with pytest.raises(FmuVariableError, match="'gaet'"):
        FmuSlave(path, start_values={"gaet": 1.0})


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"fmu": ""}, "uav.fmu"),
        ({"motion": {"pos": ["x", "y", "z"]}}, "uav.motion.pos"),
        ({"motion": {"position": ["x", "y"]}}, "uav.motion.position"),
        ({"motion": {"quat": "q"}}, "uav.motion.quat"),
        ({"inputs": {"wrench": ["f"] * 5}}, "uav.inputs.wrench"),
        ({"constants": {"sp": "high"}}, "uav.constants.sp"),
        ({"tables": {"sp": [[1, 0], [0, 1]]}}, "uav.tables.sp"),
        ({"tables": {"sp": [[0, 1, 2]]}}, "uav.tables.sp[0]"),
        ({"step": 0.003}, "uav.step"),
        ({"constants": {"a": 1}, "tables": {"a": [[0, 1]]}}, "uav.tables"),
    ],
)
def test_coupling_errors_name_the_field(kw, field):
    with pytest.raises(ScenarioError) as err:
        UavCoupling(**{"fmu": "uav.fmu", **kw})
    assert err.value.field == field


def test_coupling_from_dict_and_tables():
    with pytest.raises(ScenarioError, match=r"uav\.motoin"):
        UavCoupling.from_dict({"fmu": "u.fmu", "motoin": {}})
    c = UavCoupling.from_dict(
        {
            "fmu": "u.fmu",
            "motion": {"position": ["x", "y", "z"]},
            "constants": {"a": 1},
            "tables": {"b": [[0, 1.0], [2, 3.0]]},
            "step": 0.004,
        }
    )
    assert c.steps_per_coupling == 2
    assert UavCoupling.from_dict(c.to_dict()) == c
    assert hash(c) == hash(UavCoupling.from_dict(c.to_dict()))
    assert c.input_values(-1.0) == {"a": 1.0, "b": 1.0}  # before: the first row
    assert c.input_values(1.999)["b"] == 1.0  # held, not interpolated
    assert c.input_values(2.0)["b"] == 3.0


def _motion_of(coupling, p, n, h, t0=0.0):
    motion = MountMotion(coupling)
    return [motion.update(p(t0 + k * h)) for k in range(n)]


def test_differentiated_acceleration_meets_its_truncation_error():
    h, w, amp = 0.002, 2 * np.pi * 1.5, 0.05  # 1.5 Hz, 5 cm
    coupling = UavCoupling("u.fmu", {"position": ["x", "y", "z"]}, step=h)

    def p(t):
        return amp * np.array([np.sin(w * t), 0.0, np.cos(w * t)])

    samples = _motion_of(coupling, p, 400, h, t0=0.1)
    t = 0.1 + np.arange(400) * h
    acc = np.array([s.base[10:13] for s in samples])[4:]
    vel = np.array([s.velocity for s in samples])[4:]
    exact_a = -(w**2) * np.array([p(x) for x in t[4:]])
    exact_v = (
        amp * w * np.column_stack([np.cos(w * t[4:]), 0 * t[4:], -np.sin(w * t[4:])])
    )
    # |â − a| ≤ 11/12 h² max|p''''| = 11/12 h² A w⁴ (+ O(h³)); v̂: h²/3 A w³
    assert np.abs(acc - exact_a).max() <= 1.05 * 11 / 12 * h**2 * amp * w**4
    assert np.abs(vel - exact_v).max() <= 1.05 * h**2 / 3 * amp * w**3
    # the bound is tight (the method is what the docs say, not better by luck)
    assert np.abs(acc - exact_a).max() > 0.8 * 11 / 12 * h**2 * amp * w**4
    # a cubic is differentiated exactly once the history is full
    cubic = UavCoupling("u.fmu", {"position": ["x", "y", "z"]}, step=0.01)
    s = _motion_of(cubic, lambda t: np.array([t**3, t**2, 1.0]), 6, 0.01)[-1]
    assert s.base[10:13] == pytest.approx([6 * 0.05, 2.0, 0.0], abs=1e-9)
    assert s.base[:4].tolist() == [0.0, 0.0, 0.0, 1.0]  # hover without quat


def test_omega_from_a_turning_quaternion():
    h, rate = 0.002, 0.7  # yaw rate [rad/s]
    coupling = UavCoupling("u.fmu", {"quat": ["a", "b", "c", "d"]}, step=h)

    def quat(t):
        return np.array([0.0, 0.0, np.sin(rate * t / 2), np.cos(rate * t / 2)])

    s = _motion_of(coupling, quat, 10, h)[-1]
    # ω = 2 q̄ q̇, q̇ off by h²/3 |q⁽³⁾| with |q⁽³⁾| = (rate/2)³
    bound = 1.05 * 2 * h**2 / 3 * (rate / 2) ** 3
    assert s.base[4:7] == pytest.approx([0.0, 0.0, rate], abs=bound)
    assert s.base[7:10] == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["python", "fmu"])
def test_hover_the_arm_weight_pulls_a_position_only_uav_down(stand_in_uav, estimator):
    from cosim import Scenario, Stage, paper_servos
    from cosim.fmu.master import run_cosimulation
    from dynamics import ArmModel

    coupling = UavCoupling(
        str(stand_in_uav),
        motion={"position": ["pos_x", "pos_y", "pos_z"]},
        inputs={"wrench": [f"wrench[{i}]" for i in range(1, 7)]},
        constants={"sp_x": 0.0, "sp_y": 0.0},
        tables={"sp_z": [[-2.0, 1.0]]},
        parameters={"sp_z": 1.0},  # the start value: the UAV starts there
    )
    payload = 0.273
    scenario = Scenario(
        "hover", (Stage("hold", 3.0, (45.0, 45.0), payload),), uav=coupling
    )
    arm = ArmModel.from_urdf()
    exact = {
        name: servo.exact_calibration()
        for name, servo in zip(arm.joint_names, paper_servos(), strict=True)
    }
    # one pose: the mass is told from the CoM only with the CoM's prior held
    # at the grasp point (the evaluation's CENTRED_TUNING)
    result = run_cosimulation(
        scenario,
        arm=arm,
        estimator=estimator,
        calibration=exact,
        estimator_options={"prior_std": (0.5, 1e-4, 1e-4, 1e-4)},
    )
    weight = arm.composite_inertia(np.radians([45, 45])).mass + payload
    z = result.uav["position"][:, 2]
    sag = weight * 9.81 / (UAV_MASS * KP)  # PD without integral: static offset
    assert z[0] == 1.0
    assert z[-1] == pytest.approx(1.0 - sag, rel=0.02)
    # the wrench the UAV felt is the arm's weight on average over the last
    # second (each 2 ms it also carries the servos' dithering torques)
    fz = result.uav["wrench"][-500:, 2]
    assert fz.mean() == pytest.approx(-weight * 9.81, rel=0.01)
    rec = result.recording
    assert len(rec) == 150
    # the mount's motion reached the servo bus's base rows and the estimator
    assert np.abs(rec.base[:, 12]).max() > 0.1
    # rejected reads (the gate, at the UAV's jitter) report NaN
    late = result.estimates["mass"][-50:]
    assert np.isfinite(late).sum() >= 10
    assert np.nanmedian(late) == pytest.approx(payload, abs=0.03)
    if estimator == "python":  # in the loop, read by read, as over the recording
        from estimator import OnlineEstimator

        after = OnlineEstimator(arm, exact, prior_std=(0.5, 1e-4, 1e-4, 1e-4))
        masses = [e.mass for e in after.run(rec)]
        np.testing.assert_array_equal(result.estimates["mass"], masses)


@pytest.fixture(scope="module")
def skyscale_uav(tmp_path_factory):
    from cosim.fmu import export_uav_fmu

    return export_uav_fmu(tmp_path_factory.mktemp("uav") / "uav.fmu")


def _full_coupling(path, **kw) -> UavCoupling:
    """skyscale's own UAV FMU, every motion output mapped, the wrench fed."""

    def names(group, n):
        return [f"{group}[{i}]" for i in range(1, n + 1)]

    motion = {
        "position": names("position", 3),
        "velocity": names("velocity", 3),
        "acceleration": names("acc", 3),
        "quat": names("quat", 4),
        "omega": names("omega", 3),
        "domega": names("domega", 3),
    }
    return UavCoupling(str(path), motion, {"wrench": names("wrench", 6)}, **kw)


@pytest.mark.slow
def test_skyscale_uav_carries_the_arm_through_its_lift_and_a_grasp(skyscale_uav):
    from cosim import Scenario, Stage
    from cosim.exceptions import FmuError
    from cosim.fmu.master import run_cosimulation
    from dynamics import ArmModel, BaseMotion

    stages = (Stage("empty", 1.0, (45, 45)), Stage("300 g", 2.0, (45, 45), 0.3))
    scenario = Scenario("lift and grasp", stages)
    result = run_cosimulation(scenario, _full_coupling(skyscale_uav), estimator=None)
    arm = ArmModel.from_urdf()
    mass = arm.composite_inertia(np.radians([45, 45])).mass + 0.3  # [kg]
    # held still, the arm pulls on the mount with its mass times the UAV's
    # specific force (a − g, mount frame): the UAV is still sinking and
    # tilted after the grasp, so compare sample by sample, as means over the
    # last half second (each step also carries the servos' dither)
    last = slice(-250, None)
    motions = [BaseMotion.from_vector(b) for b in result.uav["base"][last]]
    specific = [m.rotation.T @ (m.linear_acceleration + (0, 0, 9.81)) for m in motions]
    expected = -mass * np.mean(specific, axis=0)
    np.testing.assert_allclose(
        result.uav["wrench"][last, :3].mean(axis=0),
        expected,
        rtol=0,
        atol=0.02 * mass * 9.81,
    )
    # exchanged a step late, unfiltered, the arm's inertia is a loop of gain
    # about I_c / M_UAV and the run blows up while the servos lift the arm
    with pytest.raises(FmuError, match="diverged"), np.errstate(over="ignore"):
        run_cosimulation(
            scenario, _full_coupling(skyscale_uav, inertia_filter=0), estimator=None
        )


@pytest.mark.slow
def test_skyscale_simulate_runs_a_scenario_file_with_a_uav_section(
    skyscale_uav, tmp_path, capsys
):
    import shutil

    import yaml

    from cosim.cli import main
    from estimator import Recording

    shutil.copy(skyscale_uav, tmp_path / "uav.fmu")
    coupling = _full_coupling("uav.fmu").to_dict()  # relative: the file's folder
    scenario = {
        "name": "hover under the UAV FMU",
        "settle": 1.0,
        "stages": [{"name": "held", "duration": 1.0, "pose_deg": [45, 45]}],
        "uav": coupling,
    }
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(scenario))
    out = tmp_path / "run.npz"
    assert main(["simulate", str(path), "-o", str(out)]) == 0
    assert "with its UAV FMU" in capsys.readouterr().out
    rec = Recording.load(out)
    assert len(rec) == 50
    # the mount's attitude is the UAV FMU's: the arm's swing-up tilted it
    assert np.abs(rec.base[:, :3]).max() > 1e-4
    assert main(["simulate", str(path), "-o", str(path)]) == 2  # its input
    assert path.read_text().startswith("name:")

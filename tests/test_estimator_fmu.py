"""The exported estimator FMU (FMI 2.0 and 3.0) against the Python estimator.

The FMU's doStep runs the C that CasADi generates from the same step function
as OnlineEstimator, so their numbers agree to round-off of the compiled
arithmetic (1e-9 here; they are in fact bit-equal on this machine). What the
FMU adds (outputs held where the step reports NaN) is checked on its own.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from cosim import Scenario, Stage, series_b, simulate
from cosim.exceptions import CompilerNotFound, FmuError, FmuExportError
from cosim.fmu import export_fmu
from cosim.fmu.fmu_slave import FmuSlave
from dynamics import ArmModel, BaseMotion, InvalidInput, ServoCalibration

pytestmark = pytest.mark.slow  # each module-scoped FMU compiles in ~3 s

NOISE = 0.004  # [N·m] the readings' σ in these runs
FLOATS = ["mass", "mass_std", *(f"com[{i}]" for i in (1, 2, 3))]
FLOATS += [f"com_std[{i}]" for i in (1, 2, 3)]
FLAGS = ["valid", "settled", *(f"identifiable[{i}]" for i in (1, 2, 3, 4))]
COUNTS = ["events", "n_accepted", "n_rejected", "n_flagged", "n_changes"]
SIGMA = {"noise_std[1]": NOISE, "noise_std[2]": NOISE}  # the FMU's parameters


@pytest.fixture(scope="module", params=[2, 3])
def fmu_path(request, tmp_path_factory, paper_arm):
    path = tmp_path_factory.mktemp(f"fmi{request.param}") / "estimator.fmu"
    return export_fmu(path, paper_arm, fmi_version=request.param, noise_std=NOISE)


@pytest.fixture(scope="module")
def grasp_and_release():
    """A simulated run: empty, grasp 0.2 kg, release, at POS(45, 45)."""
    stages = (
        Stage("empty", 3.0, (45, 45)),
        Stage("200 g", 4.0, (45, 45), payload_mass=0.2),
        Stage("released", 3.0, (45, 45)),
    )
    return simulate(Scenario("grasp and release", stages), seed=3)


def _inputs(rec, k, nq):
    """The FMU's input values of sample k of a recording."""
    base = rec.base_vectors()[k]
    values = {}
    for name, row in (("q", rec.q), ("tau", rec.tau)):
        values.update({f"{name}[{i + 1}]": row[k, i] for i in range(nq)})
    for name, arr in (("v", rec.v), ("a", rec.a)):
        row = np.zeros(nq) if arr is None else arr[k]
        values.update({f"{name}[{i + 1}]": row[i] for i in range(nq)})
    blocks = (("base_quat", 0, 4), ("base_omega", 4, 3), ("base_domega", 7, 3))
    for name, start, size in (*blocks, ("base_acc", 10, 3)):
        values.update({f"{name}[{i + 1}]": base[start + i] for i in range(size)})
    return values


def _compare(fmu: FmuSlave, arm, rec):
    """Step both over ``rec``; assert agreement; return the FMU's rows."""
    from estimator import OnlineEstimator

    python = OnlineEstimator(arm, noise_std=NOISE)
    rows = []
    for k in range(len(rec)):
        fmu.set(_inputs(rec, k, arm.nq))
        status = fmu.step(rec.t[k], 1.0 / 50)
        expect = python.update(
            rec.t[k],
            rec.q[k],
            rec.tau[k],
            rec.velocity(k),
            rec.acceleration(k),
            rec.base_motion(k),
        )
        got = fmu.get(FLOATS + FLAGS + COUNTS)
        want = np.concatenate(
            [
                [expect.mass, expect.mass_std],
                expect.com,
                expect.com_std,
                [expect.valid, expect.settled],
                expect.identifiable,
            ]
        )
        n = len(FLOATS)
        finite = np.isfinite(want[:n])
        np.testing.assert_allclose(
            got[:n][finite], want[:n][finite], rtol=1e-9, atol=1e-12
        )
        np.testing.assert_array_equal(got[n : n + len(FLAGS)], want[n:])
        counts = got[n + len(FLAGS) :]
        assert counts[1] == expect.n_samples
        assert counts[2] + counts[3] == expect.n_rejected
        assert counts[4] == expect.extras["n_changes"]
        assert not np.isnan(got).any()  # the FMU holds what the step reports NaN
        assert status == (1 if int(counts[0]) & 15 else 0)
        rows.append(got)
    return np.array(rows)


def test_fmpy_validation_reports_nothing(fmu_path):
    assert validate_fmu(str(fmu_path)) == []


def test_the_fmu_steps_as_the_python_estimator(fmu_path, paper_arm, grasp_and_release):
    fmu = FmuSlave(fmu_path, start_values=SIGMA)
    rows = _compare(fmu, paper_arm, grasp_and_release)
    fmu.close()
    changes = rows[:, len(FLOATS) + len(FLAGS) + 4]
    assert changes[-1] >= 2  # the grasp and the release were both seen


def test_the_fmu_steps_as_the_python_estimator_under_series_b(fmu_path, paper_arm):
    rec = simulate(series_b(stage_duration=3.0, frequencies=(2.0,)), seed=1)
    fmu = FmuSlave(fmu_path, start_values=SIGMA)
    _compare(fmu, paper_arm, rec)
    fmu.close()


def test_state_get_set_serialise_and_reset_reproduce_a_run(
    fmu_path, paper_arm, grasp_and_release
):
    rec = grasp_and_release.select(slice(0, 250))
    fmu = FmuSlave(fmu_path)
    first = []
    for k in range(len(rec)):
        fmu.set(_inputs(rec, k, 2))
        fmu.step(rec.t[k], 0.02)
        if k == 149:
            saved = (
                fmu.fmu.getFMUState() if fmu.fmi_version == 3 else fmu.fmu.getFMUstate()
            )
        first.append(fmu.get(FLOATS + COUNTS))
    if fmu.fmi_version == 2:
        blob = fmu.fmu.serializeFMUstate(saved)
        fmu.fmu.setFMUstate(fmu.fmu.deSerializeFMUstate(blob))
    else:
        blob = fmu.fmu.serializeFMUState(saved)
        fmu.fmu.setFMUState(fmu.fmu.deserializeFMUState(blob))
    again = []
    for k in range(150, len(rec)):
        fmu.set(_inputs(rec, k, 2))
        fmu.step(rec.t[k], 0.02)
        again.append(fmu.get(FLOATS + COUNTS))
    np.testing.assert_array_equal(np.array(again), np.array(first[150:]))
    fmu.reset()
    fmu.initialize()
    for k in range(len(rec)):
        fmu.set(_inputs(rec, k, 2))
        fmu.step(rec.t[k], 0.02)
    np.testing.assert_array_equal(fmu.get(FLOATS + COUNTS), first[-1])
    fmu.close()


def test_two_instances_do_not_interfere(fmu_path, grasp_and_release):
    rec = grasp_and_release.select(slice(0, 300))
    alone = FmuSlave(fmu_path, "alone")
    for k in range(len(rec)):
        alone.set(_inputs(rec, k, 2))
        alone.step(rec.t[k], 0.02)
    expected = alone.get(FLOATS + COUNTS)
    alone.close()
    a, b = (
        FmuSlave(fmu_path, "a", initialize=False),
        FmuSlave(fmu_path, "b", initialize=False),
    )
    a.initialize()
    b.initialize({"gain[1]": 2.0})  # a different estimator beside it
    for k in range(len(rec)):
        for inst in (a, b):
            inst.set(_inputs(rec, k, 2))
            inst.step(rec.t[k], 0.02)
    np.testing.assert_array_equal(a.get(FLOATS + COUNTS), expected)
    assert b.get(["mass"])[0] != expected[0]
    a.close()
    b.close()


def test_a_nan_input_is_a_warning_naming_it_and_keeps_the_estimate(
    fmu_path, grasp_and_release
):
    rec = grasp_and_release
    # the servos' sense (Present Load reports the load against the motor):
    # read the other way, the mass comes out below zero, never valid
    sense = {"direction[1]": -1.0, "direction[2]": -1.0}
    fmu = FmuSlave(fmu_path, start_values={**SIGMA, **sense})
    for k in range(len(rec)):  # until the estimate has been valid a while
        fmu.set(_inputs(rec, k, 2))
        assert fmu.step(rec.t[k], 0.02) == 0
        if k > 100 and fmu.get(["valid"])[0]:
            break
    k_bad = k + 1
    before = fmu.get(FLOATS + ["valid"])
    assert before[-1] == 1.0
    for name in ("tau[2]", "base_acc[3]"):
        values = _inputs(rec, k_bad, 2)
        values[name] = float("nan") if name == "tau[2]" else float("inf")
        fmu.set(values)
        assert fmu.step(rec.t[k_bad], 0.02) == 1  # Warning, stepping goes on
        warnings = [m for m in fmu.messages if m[0] == 1]
        assert name in warnings[-1][2]
        np.testing.assert_array_equal(fmu.get(FLOATS + ["valid"]), before)
        k_bad += 1
    fmu.set(_inputs(rec, k_bad, 2))
    assert fmu.step(rec.t[k_bad], 0.02) == 0
    fmu.close()


def test_calls_out_of_order_are_errors_not_crashes(fmu_path):
    fmu = FmuSlave(fmu_path, initialize=False)
    with pytest.raises(FmuError):
        fmu.step(0.0, 0.02)  # before initialisation
    fmu.initialize()
    with pytest.raises(FmuError):
        fmu.set({"gain[1]": 1.5})  # a fixed parameter after initialisation
    with pytest.raises(FmuError):
        fmu.set({"mass": 1.0})  # an output
    with pytest.raises(FmuError):
        fmu.step(0.0, -0.02)
    errors = [m[2] for m in fmu.messages if m[0] == 3]
    assert any("doStep is not allowed" in e for e in errors)
    assert any("gain[1] cannot be set" in e for e in errors)
    assert any("mass cannot be set" in e for e in errors)
    assert fmu.step(0.0, 0.02) == 0  # still usable
    fmu.close()


def test_another_arm_and_a_known_centre_of_mass(tmp_path):
    from dynamics import example_robot_data_urdf

    arm = ArmModel.from_urdf(
        example_robot_data_urdf("borinot_description/urdf/borinot_flying_arm_2.urdf"),
        mount_frame="borinot__base_link",
        tool_frame="flying_arm_2__ee",
    )
    path = export_fmu(tmp_path / "borinot.fmu", arm, noise_std=NOISE, com=(0, 0, 0.01))
    assert validate_fmu(str(path)) == []
    fmu = FmuSlave(path)
    from dynamics import Payload
    from estimator import OnlineEstimator

    python = OnlineEstimator(arm, noise_std=NOISE, com=(0, 0, 0.01))
    rng = np.random.default_rng(0)
    payload = Payload(0.15, com=(0, 0, 0.01))
    for k in range(200):
        q = np.radians([30, 40]) + (k // 50) * np.radians([10, -15])
        tau = arm.joint_torques(q, payload=payload) + rng.normal(scale=NOISE, size=2)
        fmu.set({"q[1]": q[0], "q[2]": q[1], "tau[1]": tau[0], "tau[2]": tau[1]})
        fmu.step(k * 0.02, 0.02)
        expect = python.update(k * 0.02, q, tau)
    got = fmu.get(["mass", "com[3]", "com_std[3]", "identifiable[2]"])
    np.testing.assert_allclose(got[0], expect.mass, rtol=1e-9)
    assert got[1] == 0.01 and got[2] == 0.0 and got[3] == 1.0
    assert abs(got[0] - 0.15) < 0.01
    # the mount wrench and mass properties: the arm's model with the estimate
    est = Payload(got[0], com=(0, 0, 0.01))
    wrench = fmu.get([f"mount_wrench[{i}]" for i in range(1, 7)])
    np.testing.assert_allclose(wrench, arm.mount_wrench(q, payload=est), atol=1e-9)
    total = arm.composite_inertia(q, est)
    np.testing.assert_allclose(fmu.get(["total_mass"])[0], total.mass, rtol=1e-12)
    total_com = fmu.get([f"total_com[{i}]" for i in (1, 2, 3)])
    np.testing.assert_allclose(total_com, total.com, atol=1e-12)
    fmu.close()


def test_the_binary_needs_only_the_c_runtime_and_libm(fmu_path):
    with zipfile.ZipFile(fmu_path) as archive:
        binary = next(n for n in archive.namelist() if n.startswith("binaries/"))
        data = archive.read(binary)
        names = archive.namelist()
    assert "sources/model_estimator.c" in names and "sources/skyscale_step.c" in names
    if binary.endswith(".so"):
        lib = fmu_path.parent / "lib.so"
        lib.write_bytes(data)
        out = subprocess.run(
            ["readelf", "-d", str(lib)], capture_output=True, text=True, check=True
        ).stdout
        needed = {
            line.split("[")[1].split("]")[0]
            for line in out.splitlines()
            if "NEEDED" in line
        }
        assert needed <= {"libc.so.6", "libm.so.6"}, needed
        symbols = subprocess.run(
            ["nm", "-D", "--defined-only", str(lib)],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
        exported = {s for s in symbols if s.startswith(("fmi", "skyscale", "model_"))}
        assert exported and all(s.startswith("fmi") for s in exported), exported


def test_fmpy_compile_rebuilds_the_binary_from_sources(fmu_path, tmp_path):
    copy = tmp_path / "copy.fmu"
    copy.write_bytes(fmu_path.read_bytes())
    with zipfile.ZipFile(copy) as archive:
        before = {n: archive.read(n) for n in archive.namelist() if "binaries/" in n}
    command = [sys.executable, "-m", "fmpy.cli", "compile", str(copy)]
    subprocess.run(command, check=True, capture_output=True)  # cmake + cc
    with zipfile.ZipFile(copy) as archive:
        after = {n: archive.read(n) for n in archive.namelist() if "binaries/" in n}
    binary = next(n for n in before if before[n])
    assert after[binary] != before[binary]  # rebuilt, not the one we shipped
    assert validate_fmu(str(copy)) == []
    fmu = FmuSlave(copy)
    fmu.set({"q[1]": 0.7, "q[2]": 0.7, "tau[1]": 0.3, "tau[2]": 0.2})
    assert fmu.step(0.0, 0.02) == 0
    fmu.close()


def test_export_errors_come_before_anything_is_written(
    tmp_path, paper_arm, monkeypatch
):
    path = tmp_path / "out.fmu"
    path.write_bytes(b"an older FMU")
    with pytest.raises(InvalidInput, match="elbow"):  # no such joint
        export_fmu(path, paper_arm, {"elbow": ServoCalibration()})
    with pytest.raises(InvalidInput):
        export_fmu(path, paper_arm, noise_std=-1.0)
    with pytest.raises(FmuExportError, match="2 or 3"):
        export_fmu(path, paper_arm, fmi_version=4)
    monkeypatch.setenv("CC", "/no/such/compiler")
    with pytest.raises(CompilerNotFound, match="compiler"):
        export_fmu(path, paper_arm)
    monkeypatch.setenv("CC", "false")  # a compiler that fails
    with pytest.raises(FmuExportError, match="compiler failed"):
        export_fmu(path, paper_arm)
    assert path.read_bytes() == b"an older FMU"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.fmu"]


def test_hover_inputs_start_at_rest(fmu_path):
    fmu = FmuSlave(fmu_path, initialize=False)
    quat = fmu.get([f"base_quat[{i}]" for i in (1, 2, 3, 4)])
    np.testing.assert_array_equal(quat, BaseMotion.hover().as_vector()[:4])
    fmu.close()


def test_export_fmu_from_the_shell(tmp_path, capsys):
    from cosim.cli import main

    out = tmp_path / "est.fmu"
    assert main(["export-fmu", str(out), "--fmi-version", "3", "--com", "0,0,0"]) == 0
    assert validate_fmu(str(out)) == []
    fmu = FmuSlave(out, initialize=False)
    assert fmu.get(["com_known"])[0] == 1.0
    fmu.close()
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    assert main(["export-fmu", str(notes)]) == 2
    assert "not an FMU" in capsys.readouterr().err and notes.read_text() == "mine"
    with pytest.raises(SystemExit):  # argparse: --com needs X,Y,Z
        main(["export-fmu", str(out), "--com", "0,0"])


def test_instances_come_and_go_and_still_log(fmu_path, capsys):
    # fmpy's FMI 2 logger proxy forwards to one process-wide function: an
    # instance's logger that died with it crashed the next FMU to log (a
    # segfault, not a failure); FmuSlave's one router must outlive them all
    for name in ("first", "second"):
        with FmuSlave(fmu_path, name) as fmu:
            fmu.set({"q[1]": float("nan")})
            assert fmu.step(0.0, 0.02) == 1
            assert "q[1] = nan" in fmu.messages[-1][2]
    with pytest.raises(FmuError, match="gain\\[1\\] cannot be set"):
        with FmuSlave(fmu_path, "late") as fmu:
            fmu.set({"gain[1]": 2.0})  # refused after initialisation: logged
    if fmu.fmi_version == 2:  # fmpy's own default callbacks still print
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu_path))
        folder = extract(str(fmu_path))
        plain = FMU2Slave(
            guid=md.guid,
            unzipDirectory=folder,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="plain",
        )
        plain.instantiate()
        with pytest.raises(Exception, match="status 3"):
            plain.terminate()  # not allowed before initialisation: logged
        plain.freeInstance()
        assert "terminate is not allowed" in capsys.readouterr().out

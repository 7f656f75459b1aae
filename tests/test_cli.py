"""The ``skyscale`` command line."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from estimator_data import static_recording

from cosim.cli import main
from dynamics import AX18A, MX28, ArmModel, Payload, example_robot_data_urdf
from estimator import CalibrationResult, Recording


def test_model_prints_the_paper_table(capsys, paper_arm):
    assert main(["model"]) == 0
    out = capsys.readouterr().out
    for pose in [(0, 90), (45, 45), (90, 0)]:
        row = next(line for line in out.splitlines() if line.startswith(f"POS{pose}"))
        numbers = [float(x) for x in row.split(")")[1].split()]
        q = np.radians(pose)
        empty = paper_arm.joint_torques(q)
        loaded = paper_arm.joint_torques(q, payload=Payload(0.273))
        expected = [empty[0], loaded[0], empty[1], loaded[1]]
        np.testing.assert_allclose(numbers, expected, atol=5e-5)  # printed to 1e-4
    assert "joint1" in out and "0.273 kg" in out


def test_model_on_another_urdf_and_pose(capsys):
    path = example_robot_data_urdf("borinot_description/urdf/borinot_flying_arm_2.urdf")
    code = main(
        [
            "model",
            "--urdf",
            str(path),
            "--mount",
            "borinot__base_link",
            "--tool",
            "flying_arm_2__ee",
            "--pose",
            "10,20",
        ]
    )
    assert code == 0
    assert "POS(10, 20)" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv,message",
    [
        (["model", "--urdf", "missing.urdf"], "missing.urdf"),
        (["model", "--tool", "hand"], "'hand'"),
        (["model", "--pose", "10,20,30"], "has 3 angles"),
    ],
)
def test_errors_exit_2_with_a_message(capsys, argv, message):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


@pytest.mark.slow
def test_console_script_runs():
    result = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "model"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "Static joint torques" in result.stdout


def test_calibrate_then_fit_from_files(tmp_path, capsys, paper_arm):
    poses = [(0, 90), (45, 45), (90, 0)]
    for i, mass in enumerate((0.0, 0.273)):
        static_recording(paper_arm, poses, Payload(mass)).save(tmp_path / f"cal{i}.npz")
    cal = tmp_path / "cal.json"
    assert (
        main(
            [
                "calibrate",
                str(tmp_path / "cal0.npz"),
                str(tmp_path / "cal1.npz"),
                "-o",
                str(cal),
            ]
        )
        == 0
    )
    assert "gain 1.0000" in capsys.readouterr().out  # the data were exact
    static_recording(paper_arm, [(45, 45), (30, 60)], Payload(0.2)).save(
        tmp_path / "run.npz"
    )
    assert main(["fit", str(tmp_path / "run.npz"), "--calibration", str(cal)]) == 0
    out = capsys.readouterr().out
    mass_row = next(line for line in out.splitlines() if line.startswith("mass"))
    assert float(mass_row.split()[2]) == pytest.approx(0.2, rel=1e-6)
    assert "cy [m, tool frame]" in out and "not identifiable" in out


def test_calibrate_with_servos_writes_their_back_emf(tmp_path, capsys, paper_arm):
    poses = [(0, 90), (45, 45), (90, 0)]
    paths = []
    for i, mass in enumerate((0.0, 0.273)):
        paths.append(str(tmp_path / f"cal{i}.npz"))
        static_recording(paper_arm, poses, Payload(mass)).save(paths[-1])
    cal = tmp_path / "cal.json"
    assert main(["calibrate", *paths, "-o", str(cal), "--servos", "MX-28, AX-18A"]) == 0
    assert f"damping {MX28.back_emf:.4f} N·m·s/rad" in capsys.readouterr().out
    loaded = CalibrationResult.load(cal)
    assert loaded["joint2"].damping == pytest.approx(AX18A.back_emf, rel=1e-9)
    assert main(["calibrate", *paths, "-o", str(cal), "--servos", "MX-28"]) == 2
    assert "servos" in capsys.readouterr().err


def test_fit_of_a_missing_file_exits_2(capsys, tmp_path):
    assert main(["fit", str(tmp_path / "none.npz")]) == 2
    assert "none.npz" in capsys.readouterr().err


def test_calibrate_takes_the_masses_and_a_window(tmp_path, capsys, paper_arm):
    # recordings without truth: the masses given on the command line
    poses = [(0, 90), (45, 45), (90, 0)]
    paths = []
    for i, mass in enumerate((0.0, 0.273)):
        rec = static_recording(paper_arm, poses, Payload(mass))
        bare = Recording(t=rec.t, q=rec.q, tau=rec.tau)
        bare.save(tmp_path / f"bare{i}.npz")
        paths.append(str(tmp_path / f"bare{i}.npz"))
    cal = tmp_path / "cal.json"
    argv = ["calibrate", *paths, "-o", str(cal), "--masses", "0,0.273"]
    assert main([*argv, "--window", f"0:{rec.t[-1] + 1}"]) == 0
    assert "gain 1.0000" in capsys.readouterr().out
    assert main(argv[:-1] + ["0"]) == 2  # one mass for two recordings
    assert "--masses: 1 masses for 2 recordings" in capsys.readouterr().err
    with pytest.raises(SystemExit) as err:  # argparse's own usage error
        main([*argv, "--window", "5:1"])
    assert err.value.code == 2
    assert "STOP must be after START" in capsys.readouterr().err


def test_fit_prints_json_or_csv_takes_a_window_and_exits_1_when_invalid(
    tmp_path, capsys, paper_arm
):
    import json

    rec = static_recording(paper_arm, [(45, 45), (30, 60), (90, 0)], Payload(0.2))
    rec.save(tmp_path / "run.npz")
    path = str(tmp_path / "run.npz")
    assert main(["fit", path, "--json", "--noise-std", "0.001"]) == 0
    fields = json.loads(capsys.readouterr().out)
    assert fields["mass_kg"] == pytest.approx(0.2, rel=1e-6)
    assert fields["valid"] is True and fields["com_y_m"] is None  # not identifiable
    assert main(["fit", path, "--csv", "--noise-std", "0.001"]) == 0
    header, row = capsys.readouterr().out.splitlines()
    assert header.startswith("mass_kg,mass_std_kg,com_x_m")
    assert float(row.split(",")[0]) == pytest.approx(0.2, rel=1e-6)
    # a load change inside the recording: no valid single estimate, status 1
    heavier = static_recording(paper_arm, [(45, 45), (30, 60), (90, 0)], Payload(0.35))
    half = len(rec) // 2
    tau = np.r_[rec.tau[:half], heavier.tau[half:]]
    Recording(t=rec.t, q=rec.q, tau=tau).save(tmp_path / "changed.npz")
    assert main(["fit", str(tmp_path / "changed.npz"), "--noise-std", "0.001"]) == 1
    capsys.readouterr()
    assert main(["fit", path, "--start", "1e9"]) == 2
    assert "no samples" in capsys.readouterr().err


def test_version():
    with pytest.raises(SystemExit) as err:
        main(["--version"])
    assert err.value.code == 0


@pytest.mark.slow  # a simulated grasp and a figure
def test_skyscale_online_runs_the_estimator_over_a_recording(tmp_path, capsys):
    from cosim import Scenario, Stage, simulate
    from cosim.evaluation import fit_calibration

    stages = (Stage("empty", 3.0, (45, 45)), Stage("grasp", 3.0, (45, 45), 0.2))
    simulate(Scenario("grasp", stages), seed=2).save(tmp_path / "run.npz")
    fit_calibration(ArmModel.from_urdf()).save(tmp_path / "cal.json")  # demo's
    table, figure = tmp_path / "online.csv", tmp_path / "online.png"
    argv = ["online", str(tmp_path / "run.npz"), "--com", "0,0,0"]
    argv += ["--calibration", str(tmp_path / "cal.json")]
    assert main([*argv, "--csv", str(table), "--plot", str(figure)]) == 0  # valid
    out = capsys.readouterr().out
    # the one load change, the grasp at 3 s, seen within a read or two
    assert "1 load changes detected" in out
    (change,) = [line for line in out.splitlines() if "grasp" in line]
    assert 3.0 <= float(change.split()[0]) <= 3.1
    lines = table.read_text().splitlines()
    assert lines[0].startswith("t_s,mass_kg") and len(lines) == 1 + 300
    assert figure.read_bytes()[:4] == b"\x89PNG"
    # the recording is never overwritten by an output
    assert main([*argv, "--csv", str(tmp_path / "run.npz")]) == 2


def test_skyscale_simulate_says_each_stage_and_records_as_simulate(tmp_path, capsys):
    from cosim import Scenario, Stage, save_scenario, simulate

    scenario = Scenario(
        "two holds", (Stage("empty", 1.0, (45, 45)), Stage("held", 1.0, (45, 45), 0.1))
    )
    save_scenario(scenario, tmp_path / "s.yaml")
    out = tmp_path / "r.npz"
    argv = ["simulate", str(tmp_path / "s.yaml"), "-o", str(out), "--seed", "4"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "[1/2] 'empty' from 0.0 s" in err and "[2/2] 'held' from 1.0 s" in err
    saved, direct = Recording.load(out), simulate(scenario, seed=4)
    np.testing.assert_array_equal(saved.tau, direct.tau)
    np.testing.assert_array_equal(saved.q, direct.q)

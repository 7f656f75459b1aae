"""No data loss and one clear line for every broken file (issue 14, first part).

A command never writes over one of its inputs or over a file of another kind;
every write replaces a file only by the complete new one; a file that is not
a recording (empty, truncated, text, pickled, unknown or missing arrays) is
refused with one line naming it and exit code 2.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from estimator_data import static_recording

from cosim.cli import main
from dynamics import Payload
from dynamics.atomic_file import atomic_write
from dynamics.servo.calibration import load_calibration
from estimator import Recording, RecordingFileError

POSES = [(0, 90), (45, 45), (90, 0)]


@pytest.fixture
def runs(tmp_path, paper_arm):
    """Two calibration recordings on disk, and their bytes as written."""
    paths = []
    for i, mass in enumerate((0.0, 0.273)):
        path = tmp_path / f"run{i}.npz"
        static_recording(paper_arm, POSES, Payload(mass)).save(path)
        paths.append(path)
    return paths, [p.read_bytes() for p in paths]


def test_calibrate_without_output_refuses_and_keeps_every_recording(
    runs, capsys, tmp_path
):
    paths, before = runs
    # the old call, output forgotten: argparse refuses (exit 2), nothing written
    with pytest.raises(SystemExit) as exit_info:
        main(["calibrate", *map(str, paths)])
    assert exit_info.value.code == 2
    assert "--output" in capsys.readouterr().err
    assert [p.read_bytes() for p in paths] == before
    assert sorted(tmp_path.iterdir()) == sorted(paths)


@pytest.mark.parametrize("target", [0, 1])
def test_calibrate_never_writes_over_an_input(runs, capsys, target):
    paths, before = runs
    code = main(["calibrate", *map(str, paths), "-o", str(paths[target])])
    assert code == 2
    err = capsys.readouterr().err
    assert str(paths[target]) in err and "input" in err
    assert [p.read_bytes() for p in paths] == before


def test_calibrate_never_writes_over_a_file_of_another_kind(runs, capsys, tmp_path):
    paths, _ = runs
    other = tmp_path / "notes.json"
    other.write_text('{"my": "notes"}')
    assert main(["calibrate", *map(str, paths), "-o", str(other)]) == 2
    assert "not a servo calibration" in capsys.readouterr().err
    assert other.read_text() == '{"my": "notes"}'


def test_calibrate_replaces_an_old_calibration(runs, capsys, tmp_path):
    paths, _ = runs
    out = tmp_path / "cal.json"
    assert main(["calibrate", *map(str, paths), "-o", str(out)]) == 0
    first = out.read_text()
    assert main(["calibrate", *map(str, paths), "-o", str(out)]) == 0
    assert out.read_text() == first  # same data, same calibration, rewritten
    assert set(load_calibration(out)) == {"joint1", "joint2"}
    # no temporary file is left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "cal.json",
        *(p.name for p in paths),
    ]


def test_a_failed_write_leaves_the_old_file_whole(tmp_path):
    path = tmp_path / "keep.txt"
    path.write_text("old contents")
    with pytest.raises(RuntimeError), atomic_write(path) as f:
        f.write("new, half")
        raise RuntimeError("disk full, say")
    assert path.read_text() == "old contents"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


def test_a_recording_that_cannot_be_written_leaves_the_old_one(tmp_path, paper_arm):
    rec = static_recording(paper_arm, POSES, Payload(0.1))
    path = tmp_path / "rec.npz"
    rec.save(path)
    before = path.read_bytes()
    bad = Recording(
        rec.t, rec.q, rec.tau, raw={"objects": np.array([object()] * len(rec))}
    )
    with pytest.raises(ValueError, match="objects"):
        bad.save(path)
    assert path.read_bytes() == before


def _write(path, data: bytes):
    path.write_bytes(data)
    return path


def _broken_files(tmp_path, good: bytes):
    """Name → (path, words the one-line error must contain)."""
    n = 5
    arrays = {"t": np.arange(n) / 50.0, "q": np.zeros((n, 2)), "tau": np.zeros((n, 2))}
    no_tau = tmp_path / "no_tau.npz"
    np.savez(no_tau, t=arrays["t"], q=arrays["q"])
    unknown = tmp_path / "unknown.npz"
    np.savez(unknown, **arrays, speeds=np.zeros(n))
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, **arrays, raw_x=np.array([{"a": 1}] * n, dtype=object))
    wrong_format = tmp_path / "format.npz"
    np.savez(wrong_format, **arrays, format=np.array("something-else"))
    bad_shape = tmp_path / "shape.npz"
    np.savez(bad_shape, t=arrays["t"], q=arrays["q"], tau=np.zeros((n, 3)))
    return {
        "empty": (_write(tmp_path / "empty.npz", b""), "empty"),
        "truncated": (
            _write(tmp_path / "truncated.npz", good[: len(good) // 2]),
            "truncated or corrupt",
        ),
        "yaml": (
            _write(tmp_path / "scenario.yaml", b"name: x\nstages: []\n"),
            "a text file",
        ),
        "json": (_write(tmp_path / "cal.json", b'{"format": 1}'), "a JSON file"),
        "binary": (_write(tmp_path / "noise.bin", bytes(range(256))), "not a .npz"),
        "no tau": (no_tau, "no 'tau' array"),
        "unknown key": (unknown, "unknown array 'speeds'"),
        "pickled": (pickled, "Python objects"),
        "format": (wrong_format, "something-else"),
        "shape": (bad_shape, "tau: shape (5, 3)"),
    }


@pytest.mark.parametrize(
    "case",
    [
        "empty",
        "truncated",
        "yaml",
        "json",
        "binary",
        "no tau",
        "unknown key",
        "pickled",
        "format",
        "shape",
    ],
)
def test_a_broken_recording_gives_one_line_naming_it(case, tmp_path, paper_arm, capsys):
    good = tmp_path / "good.npz"
    static_recording(paper_arm, POSES, Payload(0.1)).save(good)
    path, words = _broken_files(tmp_path, good.read_bytes())[case]
    with pytest.raises(RecordingFileError) as info:
        Recording.load(path)
    assert str(path) in str(info.value) and words in str(info.value)
    assert "allow_pickle" not in str(info.value)
    assert main(["fit", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("skyscale: ")
    assert str(path) in err and "Traceback" not in err
    # --debug shows where it came from instead
    with pytest.raises(RecordingFileError):
        main(["--debug", "fit", str(path)])


def test_plain_arrays_saved_by_hand_are_a_recording(tmp_path, paper_arm):
    rec = static_recording(paper_arm, POSES, Payload(0.2))
    path = tmp_path / "by_hand.npz"
    np.savez(path, t=rec.t, q=rec.q, tau=rec.tau, truth_mass=rec.truth["mass"])
    loaded = Recording.load(path)
    np.testing.assert_array_equal(loaded.tau, rec.tau)
    np.testing.assert_array_equal(loaded.truth["mass"], rec.truth["mass"])
    assert not loaded.saturated.any()


def test_save_writes_the_name_it_is_given(tmp_path, paper_arm):
    rec = static_recording(paper_arm, POSES, Payload(0.2))
    rec.save(tmp_path / "run")
    assert [p.name for p in tmp_path.iterdir()] == ["run"]
    np.testing.assert_array_equal(Recording.load(tmp_path / "run").q, rec.q)


def test_a_binary_file_as_a_calibration_names_the_file(runs, capsys):
    paths, _ = runs
    code = main(["fit", str(paths[0]), "--calibration", str(paths[1])])
    assert code == 2
    err = capsys.readouterr().err
    assert str(paths[1]) in err and "not a text file" in err


def test_a_calibration_file_keeps_its_json(tmp_path, runs):
    paths, _ = runs
    out = tmp_path / "cal.json"
    assert main(["calibrate", *map(str, paths), "-o", str(out)]) == 0
    assert json.loads(out.read_text())["format"] == "skyscale-servo-calibration"

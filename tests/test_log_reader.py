"""Servo logs through estimator.read_log: formats, units, derived motion, bad input.

Synthetic logs check the conversions against their definitions; two real
logs of the BAM authors' XL330 bench (tests/data/bam-xl330, Apache-2.0)
check the reader on what a real servo writes: two's complement PWM words,
and a derivative of the logged angle that agrees with the servo's own speed.
"""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from dynamics.servo import MX28, XL330
from estimator import LogError, read_log
from estimator.log_reader import derivative

BAM = Path(__file__).parent / "data" / "bam-xl330"
BAM_COLUMNS = {
    "t": "timestamp",
    "q": "position",
    "v": "speed",
    "pwm": "load",
    "voltage": "input_volts",
}


def _write_csv(path, columns: dict) -> Path:
    names = list(columns)
    with path.open("w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(names)
        writer.writerows(zip(*(columns[n] for n in names), strict=True))
    return path


def _sine_log(n=500, rate=100.0):
    t = np.arange(n) / rate
    q1 = 0.5 * np.sin(2 * np.pi * 0.5 * t)
    q2 = 0.3 * np.cos(2 * np.pi * 0.4 * t)
    return t, q1, q2


def test_a_csv_log_in_degrees_and_milliamps(tmp_path):
    t, q1, q2 = _sine_log()
    path = _write_csv(
        tmp_path / "run.csv",
        {
            "time_ms": t * 1000,
            "j1": np.degrees(q1),
            "j2": np.degrees(q2),
            "i1": np.full_like(t, 150.0),
            "i2": np.full_like(t, -50.0),
        },
    )
    rec = read_log(
        path,
        ["XM430-W350", "xm430"],
        {"t": "time_ms", "q": ["j1", "j2"], "current": ["i1", "i2"]},
        units={"t": "ms", "q": "deg", "current": "mA"},
    )
    np.testing.assert_allclose(rec.t, t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.q, np.c_[q1, q2], atol=1e-12)
    kt = 4.1 / 2.3
    np.testing.assert_allclose(rec.tau[0], [0.15 * kt, -0.05 * kt])
    # derived speed: the sine's own, but for the filter's edge effects and its
    # small gain at 0.5 Hz (−6 dB at 10 Hz: |H| ≥ 0.999 at 0.5 Hz)
    inner = slice(50, -50)
    v_true = 0.5 * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t)
    assert np.abs(rec.v[inner, 0] - v_true[inner]).max() < 0.005 * np.abs(v_true).max()


def test_a_json_log_of_columns_and_one_of_records(tmp_path):
    t, q1, _ = _sine_log(200)
    ticks = np.rint(np.degrees(q1) / MX28.deg_per_tick) + 2048
    columns = {"t": t.tolist(), "pos": ticks.tolist(), "load": [0.1] * 200}
    (tmp_path / "cols.json").write_text(json.dumps(columns))
    records = {
        "meta": "x",
        "samples": [
            dict(zip(columns, r, strict=True))
            for r in zip(*columns.values(), strict=True)
        ],
    }
    (tmp_path / "records.json").write_text(json.dumps(records))
    spec = {"t": "t", "q": "pos", "load": "load"}
    a = read_log(tmp_path / "cols.json", ["MX-28"], spec, units={"q": "ticks"})
    b = read_log(tmp_path / "records.json", ["MX-28"], spec, units={"q": "ticks"})
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_allclose(a.q[:, 0], q1, atol=np.radians(MX28.deg_per_tick))
    assert a.tau[0, 0] == pytest.approx(0.1 * 2.5)  # stall torque at 12 V


def test_a_real_xl330_log_reads_with_its_pwm_words():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the bench's 7.3 V is above the rating
        rec = read_log(BAM / "sin_sin_kp100.json", ["XL330"], BAM_COLUMNS)
    raw = rec.raw["pwm"][:, 0]
    assert len(rec) == 1124
    negative = raw > 32767  # two's complement words: negative duties
    assert negative.any()
    duty = np.where(negative, raw - 65536, raw) / 885
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        expected = XL330.duty_to_torque(duty, rec.v[:, 0], rec.raw["voltage"])
    np.testing.assert_allclose(rec.tau[:, 0], expected)
    # the zero-phase derivative of the logged angle against the servo's own
    # speed: they differ by the speed's quantisation (0.229 rpm = 0.024
    # rad/s) and the two sensors' noise, not by a delay
    derived = derivative(rec.t, rec.q)[:, 0]
    logged = rec.v[:, 0]
    rms = np.sqrt(np.mean((derived - logged) ** 2))
    assert rms < 0.15 * np.sqrt(np.mean(logged**2))
    lag = np.argmax(
        np.correlate(derived - derived.mean(), logged - logged.mean(), "full")
    )
    assert abs(lag - (len(logged) - 1)) <= 1  # within a sample of no delay


def test_the_supply_beyond_the_rating_is_said():
    with pytest.warns(UserWarning, match="outside its operating range"):
        read_log(BAM / "lift_and_drop_kp100.json", ["XL330"], BAM_COLUMNS)


@pytest.mark.parametrize(
    ("change", "column", "message"),
    [
        ({"q": "angle"}, "angle", "no such column"),
        ({"v": "speed", "a": "acc"}, "acc", "no such column"),
        ({"pwm": None, "current": "load"}, "load", "MX-28 reports load, not current"),
        ({"bogus": "x"}, "bogus", "unknown field"),
        ({"pwm": None}, "columns", "exactly one torque reading"),
    ],
)
def test_bad_column_maps_name_the_column(change, column, message):
    columns = dict(BAM_COLUMNS)
    for key, value in change.items():
        if value is None:
            columns.pop(key)
        else:
            columns[key] = value
    servo = "MX-28" if "current" in columns else "XL330"
    with pytest.raises(LogError, match=message) as err, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        read_log(BAM / "sin_sin_kp100.json", [servo], columns)
    assert err.value.column == column
    assert "sin_sin_kp100.json" in str(err.value)


def _one_joint(tmp_path, t, q, pwm, name="run.csv"):
    return _write_csv(
        tmp_path / name, {"t": t, "q": q, "pwm": pwm, "v": np.zeros(len(t))}
    )


@pytest.mark.parametrize(
    ("t", "pwm", "message"),
    [
        ([0.0, 0.01, 0.01, 0.03], [0, 0, 0, 0], "sample 2: time 0.01 s repeats"),
        ([0.0, 0.02, 0.01, 0.03], [0, 0, 0, 0], "sample 2: time 0.01 s goes back"),
        ([0.0, 0.01, 0.02, 0.03], [0, 0, 900, 0], "sample 2: .*Present PWM"),
    ],
)
def test_bad_values_name_the_sample(tmp_path, t, pwm, message):
    path = _one_joint(tmp_path, t, [0.0] * 4, pwm)
    with pytest.raises(LogError, match=message):
        read_log(
            path,
            ["XL330"],
            {"t": "t", "q": "q", "v": "v", "pwm": "pwm"},
            units={"pwm": "raw"},
            derive=False,
        )


def test_bad_files_units_and_servos(tmp_path):
    path = _one_joint(tmp_path, [0.0, 0.01], [0.0, 0.0], [0, 0])
    cols = {"t": "t", "q": "q", "v": "v", "pwm": "pwm"}
    with pytest.raises(LogError, match="unknown unit 'furlongs'"):
        read_log(path, ["XL330"], cols, units={"q": "furlongs"})
    with pytest.raises(LogError, match="unknown; known"):
        read_log(path, ["XL331"], cols)
    with pytest.raises(LogError, match="does not exist"):
        read_log(tmp_path / "missing.csv", ["XL330"], cols)
    (tmp_path / "broken.json").write_text('{"t": [0, 1], "q": [0')
    with pytest.raises(LogError, match="cannot be read"):
        read_log(tmp_path / "broken.json", ["XL330"], cols)
    short = _write_csv(tmp_path / "short.csv", {"t": [0.0, 0.1], "q": [0.0, 0.1]})
    with open(short, "a") as file:
        file.write("0.2\n")  # a row with a missing value
    with pytest.raises(LogError):
        read_log(short, ["XL330"], {"t": "t", "q": "q", "pwm": "q"}, derive=False)

"""Tests of dynamics.servo: register conversions, stall torque, calibration."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from dynamics import AX18A, MX28, InvalidInput, ServoCalibration, ServoRangeError
from dynamics.servo import SERVOS, load_calibration, save_calibration

BOTH = pytest.mark.parametrize("servo", [MX28, AX18A], ids=lambda s: s.name)


def test_servos_table():
    assert SERVOS["MX-28"] is MX28 and SERVOS["AX-18A"] is AX18A
    assert (MX28.ticks_max, MX28.centre_tick) == (4095, 2048)
    assert (AX18A.ticks_max, AX18A.centre_tick) == (1023, 512)


# --- position ------------------------------------------------------------------


@BOTH
def test_ticks_round_trip_every_tick(servo):
    ticks = np.arange(servo.ticks_max + 1)
    angles = servo.ticks_to_rad(ticks)
    assert isinstance(angles, np.ndarray) and angles.shape == ticks.shape
    assert np.all(np.diff(angles) > 0)
    back = servo.rad_to_ticks(angles)
    assert back.dtype == np.int64
    np.testing.assert_array_equal(back, ticks)


@BOTH
def test_centre_tick_is_zero(servo):
    angle = servo.ticks_to_rad(servo.centre_tick)
    assert isinstance(angle, float) and angle == 0.0
    tick = servo.rad_to_ticks(0.0)
    assert isinstance(tick, np.int64) and tick == servo.centre_tick


def test_mx28_quarter_turn_is_exact():
    assert MX28.ticks_to_rad(3072) == math.pi / 2
    assert MX28.ticks_to_rad(1024) == -math.pi / 2


def test_ax18a_tick_zero_is_minus_150_deg():
    assert AX18A.ticks_to_rad(0) == pytest.approx(math.radians(-150.0), abs=1e-15)
    assert AX18A.ticks_to_rad(0.0) == AX18A.ticks_to_rad(0)  # integral float


def test_rad_to_ticks_rounds_to_nearest():
    step = math.radians(MX28.deg_per_tick)
    assert MX28.rad_to_ticks(0.4 * step) == 2048
    assert MX28.rad_to_ticks(0.6 * step) == 2049
    assert MX28.rad_to_ticks(-0.6 * step) == 2047


# --- Present Load --------------------------------------------------------------


def test_load_register_edges():
    assert MX28.load_register_to_fraction(0) == 0.0
    assert MX28.load_register_to_fraction(1023) == 1023 / 1024
    zero = MX28.load_register_to_fraction(1024)
    assert zero == 0.0 and math.copysign(1.0, zero) == -1.0
    assert MX28.load_register_to_fraction(2047) == -1023 / 1024
    assert MX28.load_register_to_fraction(1536) == -0.5


@BOTH
def test_load_register_round_trip_every_value(servo):
    raw = np.arange(2048)
    fraction = servo.load_register_to_fraction(raw)
    back = servo.fraction_to_load_register(fraction)
    assert back.dtype == np.int64
    expected = raw.copy()
    expected[1024] = 0  # -0.0 is zero, and zero encodes canonically as 0
    np.testing.assert_array_equal(back, expected)
    assert fraction[1024] == 0.0
    assert servo.fraction_to_load_register(fraction[1024]) == 0
    assert servo.fraction_to_load_register(-0.0) == 0
    assert servo.fraction_to_load_register(0) == 0


def test_fraction_to_load_register_rounds():
    assert MX28.fraction_to_load_register(0.3 / 1024) == 0
    assert MX28.fraction_to_load_register(-0.3 / 1024) == 0
    assert MX28.fraction_to_load_register(-1.7 / 1024) == 1024 + 2
    assert MX28.fraction_to_load_register(0.5) == 512


def test_ros_load_round_trip():
    loads = np.arange(-1023, 1024) / 1024
    fractions = MX28.ros_load_to_fraction(loads)
    np.testing.assert_array_equal(fractions, loads)
    np.testing.assert_array_equal(MX28.fraction_to_ros_load(fractions), loads)
    assert MX28.ros_load_to_fraction(-0.25) == -0.25
    # The driver's values come from the register, so they are 1/1024 steps.
    assert MX28.fraction_to_ros_load(0.1) == round(0.1 * 1024) / 1024


def test_ros_load_matches_register_decoding():
    raw = np.arange(2048)
    ros = np.where(raw & 0x400, -1.0, 1.0) * (raw & 0x3FF) / 1024
    np.testing.assert_array_equal(AX18A.load_register_to_fraction(raw), ros)


# --- stall torque and torque -----------------------------------------------------


def test_stall_torque_datasheet_points():
    assert MX28.stall_torque(11.1) == pytest.approx(2.3, abs=1e-12)
    assert MX28.stall_torque() == pytest.approx(2.5, abs=1e-12)
    assert MX28.stall_torque(14.8) == pytest.approx(3.1, abs=1e-12)
    assert AX18A.stall_torque(12.0) == pytest.approx(1.8, abs=1e-12)


def test_stall_torque_interpolates_and_extends():
    assert MX28.stall_torque((12.0 + 14.8) / 2) == pytest.approx(2.8, abs=1e-12)
    assert MX28.stall_torque((11.1 + 12.0) / 2) == pytest.approx(2.4, abs=1e-12)
    slope = (2.5 - 2.3) / (12.0 - 11.1)
    assert MX28.stall_torque(10.0) == pytest.approx(2.3 - 1.1 * slope, abs=1e-12)
    volts = np.array([11.1, 12.0, 14.8])
    np.testing.assert_allclose(MX28.stall_torque(volts), [2.3, 2.5, 3.1])


def test_ax18a_stall_torque_is_proportional():
    assert AX18A.stall_torque(11.1) == pytest.approx(1.8 * 11.1 / 12, abs=1e-12)
    assert AX18A.stall_torque(9.0) == pytest.approx(1.8 * 9 / 12, abs=1e-12)


def test_fraction_torque_round_trip():
    assert MX28.fraction_to_torque(0.5) == pytest.approx(1.25, abs=1e-12)
    assert AX18A.fraction_to_torque(-0.5, voltage=11.1) == pytest.approx(
        -0.5 * 1.8 * 11.1 / 12, abs=1e-12
    )
    fractions = np.linspace(-1, 1, 7)
    torques = MX28.fraction_to_torque(fractions, voltage=14.8)
    np.testing.assert_allclose(torques, fractions * 3.1)
    np.testing.assert_allclose(MX28.torque_to_fraction(torques, 14.8), fractions)
    per_voltage = MX28.fraction_to_torque(0.5, voltage=np.array([11.1, 14.8]))
    np.testing.assert_allclose(per_voltage, [1.15, 1.55])


# --- bad inputs ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("servo", "ticks", "shown"),
    [(MX28, -1, "-1"), (MX28, 4096, "4096"), (AX18A, 1024, "1024")],
)
def test_ticks_out_of_range(servo, ticks, shown):
    with pytest.raises(ServoRangeError, match=re.escape(shown)) as info:
        servo.ticks_to_rad(ticks)
    assert info.value.value == ticks
    assert (info.value.lower, info.value.upper) == (0, servo.ticks_max)
    assert info.value.servo == servo.name


@pytest.mark.parametrize(("ticks", "shown"), [(12.5, "12.5"), (math.nan, "nan")])
def test_ticks_not_integer(ticks, shown):
    with pytest.raises(InvalidInput, match=re.escape(shown)) as info:
        MX28.ticks_to_rad(ticks)
    assert info.value.argument == "ticks"


@pytest.mark.parametrize("raw", [-1, 2048, 3000])
def test_raw_load_out_of_range(raw):
    with pytest.raises(ServoRangeError, match=str(raw)) as info:
        MX28.load_register_to_fraction(raw)
    assert info.value.value == raw


def test_ros_load_bad():
    with pytest.raises(ServoRangeError, match=re.escape("1.5")):
        MX28.ros_load_to_fraction(1.5)
    with pytest.raises(InvalidInput, match="nan"):
        MX28.ros_load_to_fraction(math.nan)
    with pytest.raises(ServoRangeError, match=re.escape("-1.0")):
        MX28.fraction_to_load_register(-1.0)


def test_voltage_out_of_range():
    with pytest.raises(InvalidInput, match="20") as info:
        MX28.stall_torque(20.0)
    assert info.value.argument == "voltage"
    with pytest.raises(InvalidInput, match=re.escape("12.5")):
        AX18A.fraction_to_torque(0.1, voltage=12.5)


def test_angle_out_of_range():
    with pytest.raises(ServoRangeError, match=re.escape("3.5")):
        MX28.rad_to_ticks(3.5)
    with pytest.raises(InvalidInput, match="inf"):
        MX28.rad_to_ticks(math.inf)


def test_array_error_names_the_bad_element():
    with pytest.raises(ServoRangeError, match="4100") as info:
        MX28.ticks_to_rad(np.array([0, 2048, 4100, 5000]))
    assert info.value.value == 4100 and "5000" not in str(info.value)
    with pytest.raises(InvalidInput, match=re.escape("7.25")) as info:
        AX18A.ticks_to_rad(np.array([[1.0, 2.0], [7.25, 8.5]]))
    assert info.value.value == 7.25
    with pytest.raises(ServoRangeError, match="2500") as info:
        MX28.load_register_to_fraction([0, 1024, 2500])
    assert info.value.value == 2500
    with pytest.raises(InvalidInput, match=re.escape("9.5")) as info:
        MX28.stall_torque(np.array([12.0, 9.5, 20.0]))
    assert info.value.value == 9.5


def test_non_numeric_input_rejected():
    with pytest.raises(InvalidInput):
        MX28.ticks_to_rad(True)
    with pytest.raises(InvalidInput):
        MX28.load_register_to_fraction("12")


@pytest.mark.parametrize(
    ("kwargs", "field", "shown"),
    [
        ({"gain": 0}, "gain", "0"),
        ({"gain": math.inf}, "gain", "inf"),
        ({"offset": math.nan}, "offset", "nan"),
        ({"friction": -0.1}, "friction", "-0.1"),
        ({"direction": 0}, "direction", "0"),
        ({"direction": 2}, "direction", "2"),
    ],
)
def test_bad_calibration(kwargs, field, shown):
    with pytest.raises(InvalidInput, match=re.escape(shown)) as info:
        ServoCalibration(**kwargs)
    assert info.value.argument == field


def test_from_dict_unknown_key():
    with pytest.raises(InvalidInput, match="scale") as info:
        ServoCalibration.from_dict({"gain": 2.0, "scale": 3.0})
    assert info.value.value == "scale"


# --- calibration -------------------------------------------------------------------


def test_calibration_apply_invert():
    cal = ServoCalibration(gain=2.4, offset=0.05, friction=0.03, direction=-1)
    assert cal.apply(1.0) == pytest.approx(-2.4 + 0.05, abs=1e-12)
    readings = np.linspace(-2.0, 2.0, 9)
    joint = cal.apply(readings)
    np.testing.assert_allclose(joint, -2.4 * readings + 0.05)
    np.testing.assert_allclose(cal.invert(joint), readings, atol=1e-12)
    assert isinstance(cal.invert(0.5), float)
    assert ServoCalibration().apply(0.7) == 0.7


def test_calibration_dict_round_trip():
    cal = ServoCalibration(gain=1.65, offset=-0.01, friction=0.02, direction=-1)
    d = cal.to_dict()
    assert d == {
        "gain": 1.65,
        "offset": -0.01,
        "friction": 0.02,
        "direction": -1,
        "coulomb": 0.0,
        "damping": 0.0,
        "load_friction": 0.0,
        "stribeck": 0.0,
        "stribeck_speed": 0.2,
        "stribeck_exponent": 2.0,
    }
    assert ServoCalibration.from_dict(d) == cal
    assert ServoCalibration.from_dict({}) == ServoCalibration()
    # files written before the coulomb and damping terms existed still load
    del d["coulomb"], d["damping"]
    assert ServoCalibration.from_dict(d) == cal


def test_load_torque_follows_the_last_motion():
    cal = ServoCalibration(gain=2.0, offset=0.1, coulomb=0.03, direction=-1)
    reading = np.array([-0.2, -0.2, -0.2])
    np.testing.assert_allclose(cal.load_torque(reading, [1, 0, -1]), [0.47, 0.5, 0.53])
    with pytest.raises(InvalidInput, match="coulomb"):
        ServoCalibration(coulomb=-0.01)


def test_load_torque_takes_out_the_back_emf():
    # a joint turning at v delivers damping·v less than its duty says
    cal = ServoCalibration(gain=2.0, offset=0.1, damping=0.3, direction=-1)
    reading = np.array([-0.2, -0.2, -0.2])
    torque = cal.load_torque(reading, [0, 0, 0], [0.1, 0.0, -0.1])
    np.testing.assert_allclose(torque, [0.47, 0.5, 0.53], atol=1e-12)
    with pytest.raises(InvalidInput, match="damping"):
        ServoCalibration(damping=-0.1)
    with pytest.raises(InvalidInput, match="velocity"):
        cal.load_torque(0.1, 0, np.nan)


def test_load_torque_inverts_the_load_dependent_friction():
    # forward: the motor supplies τ + d·(coulomb + L·|τ|), for loads of
    # either sign and motions either way; load_torque must give τ back
    cal = ServoCalibration(gain=1.5, offset=0.02, coulomb=0.01, load_friction=0.3)
    tau = np.array([0.4, 0.4, -0.4, -0.4, 0.0, 0.25])
    side = np.array([1, -1, 1, -1, 1, 0])
    motor = tau + side * (cal.coulomb + cal.load_friction * np.abs(tau))
    reading = (motor - cal.offset) / cal.gain
    np.testing.assert_allclose(cal.load_torque(reading, side), tau, atol=1e-12)
    # lifting reads more than the load, lowering less: by the factor 1 ± L
    assert motor[0] == pytest.approx(1.3 * 0.4 + 0.01)
    assert motor[1] == pytest.approx(0.7 * 0.4 - 0.01)
    for bad in (1.0, -0.1, np.nan):
        with pytest.raises(InvalidInput, match="load_friction"):
            ServoCalibration(load_friction=bad)
    with pytest.raises(InvalidInput, match="gain_std"):
        ServoCalibration(gain_std=-0.01)


def test_back_emf_is_stall_torque_over_no_load_speed():
    # MX-28: 2.5 N·m stall and 55 rpm at 12 V; AX-18A: 1.8 N·m and 97 rpm
    assert MX28.back_emf == pytest.approx(2.5 / (55 * np.pi / 30), rel=1e-12)
    assert AX18A.back_emf == pytest.approx(1.8 / (97 * np.pi / 30), rel=1e-12)


def test_save_load_round_trip(tmp_path):
    cals = {
        "joint1": ServoCalibration(gain=2.4, friction=0.05),
        "joint2": ServoCalibration(
            gain=1.65,
            offset=0.01,
            direction=-1,
            noise_std=0.004,
            load_friction=0.2,
            gain_std=0.05,
        ),
    }
    path = tmp_path / "cal.json"
    save_calibration(path, cals)
    document = json.loads(path.read_text())
    assert document["format"] == "skyscale-servo-calibration"
    assert document["version"] == 4
    # the noise and gain error the calibration measured travel with it;
    # unknown, they are left out
    assert document["joints"]["joint2"]["noise_std"] == 0.004
    assert document["joints"]["joint2"]["gain_std"] == 0.05
    assert document["joints"]["joint2"]["load_friction"] == 0.2
    assert "noise_std" not in document["joints"]["joint1"]
    assert "gain_std" not in document["joints"]["joint1"]
    assert load_calibration(path) == cals
    assert load_calibration(str(path)) == cals


def test_version_one_files_still_load(tmp_path):
    # written before the Coulomb and damping terms: they default to 0
    joint = {"gain": 2.4, "offset": 0.0, "friction": 0.05, "direction": -1}
    document = {
        "format": "skyscale-servo-calibration",
        "version": 1,
        "joints": {"joint1": joint},
    }
    loaded = load_calibration(_write(tmp_path / "v1.json", document))
    assert loaded == {"joint1": ServoCalibration(**joint)}
    assert loaded["joint1"].damping == loaded["joint1"].coulomb == 0.0


def _write(path, document):
    path.write_text(json.dumps(document))
    return path


def test_load_rejects_bad_files(tmp_path):
    good = {"format": "skyscale-servo-calibration", "version": 1, "joints": {}}
    with pytest.raises(InvalidInput, match=r"version.*4") as info:
        load_calibration(_write(tmp_path / "v5.json", {**good, "version": 5}))
    assert info.value.value == 5
    with pytest.raises(InvalidInput, match="other-format"):
        load_calibration(
            _write(tmp_path / "f.json", {**good, "format": "other-format"})
        )
    with pytest.raises(InvalidInput, match="comment"):
        load_calibration(_write(tmp_path / "k.json", {**good, "comment": "x"}))
    joints = {"joint1": {"gain": 2.0, "bias": 0.1}}
    with pytest.raises(InvalidInput, match=r"joint1.*bias"):
        load_calibration(_write(tmp_path / "j.json", {**good, "joints": joints}))
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(InvalidInput):
        load_calibration(tmp_path / "bad.json")


def test_load_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_calibration(tmp_path / "missing.json")


@pytest.mark.parametrize("servo", [MX28, AX18A])
def test_present_speed_round_trip_and_sign(servo):
    unit = servo.rpm_per_speed_unit * np.pi / 30  # [rad/s per unit]
    assert servo.speed_register_to_rad_s(0) == 0.0
    assert servo.speed_register_to_rad_s(100) == pytest.approx(100 * unit)
    # bit 10 is CW: against the growing position count
    assert servo.speed_register_to_rad_s(1024 + 100) == pytest.approx(-100 * unit)
    raw = np.arange(2048)
    back = servo.rad_s_to_speed_register(servo.speed_register_to_rad_s(raw))
    np.testing.assert_array_equal(back[raw != 1024], raw[raw != 1024])
    assert servo.rad_s_to_speed_register(1e3) == 1023  # clipped, as the servo does
    with pytest.raises(ServoRangeError, match="2048"):
        servo.speed_register_to_rad_s(2048)

"""The servo catalogue (dynamics.servo.catalogue) and its three torque readings.

The figures are the e-manuals'; the tests hold the conversions to the
registers' definitions (two's complement, 885 PWM counts = 100 %, the
protocol 1.0 current offset) and the readings to their physics (k_t · I; the
DC motor's k_t (d V − k_t ω) / R, zero torque at the no-load speed).
"""

from __future__ import annotations

import numpy as np
import pytest

from dynamics import InvalidInput, ServoRangeError
from dynamics.servo import (
    MX28,
    MX64,
    MX106_2,
    SERVOS,
    XL330,
    XM430,
    servo_spec,
)
from estimator import Recording


def test_every_model_is_in_the_catalogue_with_its_readings():
    assert set(SERVOS) == {
        "MX-28",
        "AX-18A",
        "MX-64(1.0)",
        "MX-106(1.0)",
        "MX-64(2.0)",
        "MX-106(2.0)",
        "XL330-M288",
        "XM430-W350",
    }
    for spec in SERVOS.values():
        assert spec.reading == spec.readings[0]
        assert spec.torque_constant > 0 and spec.resistance > 0
        # the stall figures again: k_t I_stall = τ_stall at the rated voltage
        stall = spec.stall_torque(spec.rated_voltage)
        assert spec.torque_constant * spec.stall_current == pytest.approx(stall)
    assert MX28.reading == "load" and XL330.reading == "current"
    assert "pwm" in XM430.readings and "current" in MX64.readings


@pytest.mark.parametrize(
    ("name", "spec"),
    [
        ("mx-28", MX28),
        ("MX106(2.0)", MX106_2),
        ("mx-106 2.0", MX106_2),
        ("MX-106", MX106_2),  # the firmware ROBOTIS ships
        ("MX-64(1.0)", MX64),
        ("xl330-m288-t", XL330),
        ("XM430-W350", XM430),
    ],
)
def test_names_are_found_whatever_their_case_and_punctuation(name, spec):
    assert servo_spec(name) is spec


def test_an_unknown_name_lists_the_known_ones():
    with pytest.raises(InvalidInput, match="MX-12") as err:
        servo_spec("MX-12")
    assert "XL330-M288" in str(err.value) and "MX-28" in str(err.value)


def test_protocol_2_registers_are_twos_complement():
    # 65535 is −1 as the bus carries it; both spellings give one value
    assert XL330.pwm_register_to_duty(65535) == XL330.pwm_register_to_duty(-1)
    assert XL330.pwm_register_to_duty(885) == 1.0
    assert XL330.pwm_register_to_duty(-885) == -1.0
    with pytest.raises(ServoRangeError, match="886"):
        XL330.pwm_register_to_duty(886)
    assert XM430.current_register_to_amps(2**16 - 100) == pytest.approx(-0.269)
    assert XL330.speed_register_to_rad_s(2**32 - 10) == pytest.approx(
        -10 * 0.229 * np.pi / 30
    )
    with pytest.raises(ServoRangeError):
        XM430.current_register_to_amps(1194)  # beyond the current limit


def test_protocol_1_current_is_offset_by_2048():
    assert MX64.current_register_to_amps(2048) == 0.0
    assert MX64.current_register_to_amps(2148) == pytest.approx(0.45)
    assert MX64.current_register_to_amps(1948) == pytest.approx(-0.45)


def test_a_reading_the_servo_does_not_have_is_refused_by_name():
    with pytest.raises(InvalidInput, match="reports current, pwm, not load"):
        XL330.load_register_to_fraction(100)
    with pytest.raises(InvalidInput, match="MX-28 reports load, not pwm"):
        MX28.pwm_register_to_duty(100)


def test_current_and_pwm_torques_follow_the_motor_model():
    kt, r = XL330.torque_constant, XL330.resistance
    assert XL330.current_to_torque(0.5) == pytest.approx(0.5 * kt)
    # at full duty and rest: the stall torque; at the no-load speed: none
    stall = XL330.duty_to_torque(1.0, 0.0, XL330.rated_voltage)
    assert stall == pytest.approx(XL330.rated_voltage * kt**2 / r * 1 / kt)
    free = XL330.rated_voltage / kt  # where the back-EMF cancels the supply
    assert XL330.duty_to_torque(1.0, free, XL330.rated_voltage) == pytest.approx(0.0)
    tau = XL330.duty_to_torque(0.3, 1.2, 5.0)
    assert XL330.torque_to_duty(tau, 1.2, 5.0) == pytest.approx(0.3)
    with pytest.warns(UserWarning, match="7.4 V is outside"):
        XL330.duty_to_torque(0.3, 0.0, 7.4)  # a bench beyond the rating: said
    with pytest.raises(InvalidInput, match="voltage"):
        XL330.duty_to_torque(0.3, 0.0, 0.0)


def test_from_raw_takes_names_and_each_reading():
    t = np.array([0.0, 0.02, 0.04])
    ticks = np.array([[2048], [2100], [2200]])
    rec = Recording.from_raw(t, ["xl330"], ticks, current_register=[[100], [-100], [0]])
    assert rec.tau[:, 0] == pytest.approx(
        [0.1 * XL330.torque_constant, -0.1 * XL330.torque_constant, 0.0]
    )
    assert rec.raw["current"][:, 0] == pytest.approx([0.1, -0.1, 0.0])
    speed = np.array([[0], [50], [2**32 - 50]])  # the last is −50 (32 bits)
    rec = Recording.from_raw(
        t,
        [XL330],
        ticks,
        pwm_register=[[885], [400], [-200]],
        speed_register=speed,
        voltage=5.0,
    )
    w = rec.v[:, 0]
    assert w[2] == pytest.approx(-w[1])
    expected = XL330.duty_to_torque(np.array([1.0, 400 / 885, -200 / 885]), w, 5.0)
    np.testing.assert_allclose(rec.tau[:, 0], expected)
    assert rec.saturated[:, 0].tolist() == [True, False, False]  # 100 % duty
    rec = Recording.from_raw(
        t, ["MX-28", "AX-18A"], np.c_[ticks, [512, 512, 512]], load=np.zeros((3, 2))
    )
    assert rec.nq == 2


def test_from_raw_refuses_a_reading_the_servo_lacks_and_two_readings():
    t, ticks = np.array([0.0, 0.02]), np.array([[2048], [2048]])
    with pytest.raises(Exception, match="reports load, not current"):
        Recording.from_raw(t, ["MX-28"], ticks, current=[[0.1], [0.1]])
    with pytest.raises(ValueError, match="exactly one torque reading"):
        Recording.from_raw(
            t, ["MX-28"], ticks, load=[[0.1], [0.1]], current=[[0.1], [0.1]]
        )
    with pytest.raises(Exception, match="needs the speed"):
        Recording.from_raw(t, ["XL330"], ticks, pwm_register=[[10], [10]])


def test_the_arm_generator_takes_servo_names_in_any_case():
    from dynamics.arm_generator import ArmSpec

    spec = ArmSpec(joint1_servo="mx-28", joint2_servo="ax18a")
    assert (spec.joint1_servo, spec.joint2_servo) == ("MX-28", "AX-18A")
    with pytest.raises(InvalidInput, match="known: MX-28"):
        ArmSpec(joint1_servo="MX-12")

"""The simulator's protocol 2.0 servos (XL330, MX-64 and MX-106 on firmware
2.0) with the BAM authors' friction (cosim.servo_model, dynamics.servo.bam).

Each reading (Present Current, Present PWM) decodes through the catalogue's
DC motor; with frictionless gears the exact calibration must give the torque
the servo applies, a held joint must sag by what the P gain's PWM per tick
says, and the load-dependent friction must hold more than the plain one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim import Scenario, ScenarioError, Stage, mx64, mx106, simulate, xl330
from cosim.servo_model import ServoModel
from dynamics import ArmModel, Payload
from dynamics.servo import XL330, bam_model

URDF = Path(__file__).parent / "data" / "pendulum.urdf"


@pytest.fixture(scope="module")
def pendulum():
    return ArmModel.from_urdf(URDF, "mount", "tip")


def _hold(arm, servo, mass=0.2, angle=60.0, seed=0):
    stages = (Stage("hold", 2.0, (angle,), mass),)
    return simulate(Scenario("hold", stages), arm, [servo], seed=seed)


def test_the_bam_servos_carry_the_bam_parameters():
    for make, name in ((xl330, "XL330"), (mx64, "MX-64(2.0)"), (mx106, "MX-106(2.0)")):
        servo, bam = make(), bam_model(name)
        assert servo.spec.protocol == 2 and servo.reading == "current"
        assert servo.coulomb == bam.coulomb and servo.viscous == bam.viscous
        assert servo.load_friction == bam.load_friction > 0
        assert servo.rotor_inertia == bam.armature
        assert servo.torque_limit == 885  # the PWM limit: full duty
    # the prior in calibration terms: the load-dependent term about twice BAM's
    prior = bam_model("xl330").calibration()
    assert prior.load_friction == pytest.approx(2 * bam_model("xl330").load_friction)


@pytest.mark.parametrize("reading", ["current", "pwm"])
def test_a_frictionless_servo_reads_the_torque_it_applies(pendulum, reading):
    servo = xl330(reading=reading, load_noise=0.0).without_friction()
    rec = _hold(pendulum, servo)
    applied = servo.exact_calibration().load_torque(rec.tau[:, 0], 0.0)
    # half a count of the register (1 mA · k_t, or a PWM count of the stall
    # torque); a PWM duty's back-EMF is decoded from Present Velocity, read
    # after the step and quantised (0.229 rpm), the motor's was before it
    count = XL330.current_unit * XL330.torque_constant
    tolerance = 0.51 * count
    if reading == "pwm":
        emf = XL330.torque_constant**2 / XL330.resistance  # [N·m·s/rad]
        unit = 0.229 * 2 * np.pi / 60  # [rad/s]
        step = np.abs(np.diff(rec.truth["q"][:, 0])).max()  # bound on |Δv|·dt
        tolerance = 0.51 * servo.stall_torque / 885 + emf * (unit / 2 + step / 0.002)
    np.testing.assert_allclose(applied, rec.truth["tau"][:, 0], atol=tolerance)


def test_a_held_joint_sags_by_what_its_p_gain_pushes_per_tick(pendulum):
    # frictionless, still: the duty the P term makes of the error carries the
    # load, P/256 PWM counts per tick of error (measured on the BAM XL330
    # logs), the error in whole ticks
    servo = xl330(load_noise=0.0).without_friction()
    rec = _hold(pendulum, servo, mass=0.2, angle=60.0)
    end = rec.select(rec.t > 1.5)
    needed = pendulum.joint_torques(end.truth["q"][-1], payload=Payload(0.2))[0]
    per_tick = servo.p_gain / 256  # [PWM counts]
    ticks = needed / (servo.torque_per_duty * per_tick)
    sag = np.radians(60.0) - end.truth["q"][-1, 0]
    # within a tick, and the duty's rounding to whole counts
    tolerance = 1.0 + 0.5 / per_tick
    assert sag / np.radians(XL330.deg_per_tick) == pytest.approx(ticks, abs=tolerance)


def test_load_dependent_friction_holds_more(pendulum):
    # held at a pose reached from below, a stuck gear holds what the motor
    # and the load leave: with BAM's M3 up to coulomb + L·|τ_ext − τ_m|
    plain = xl330(load_noise=0.0, load_friction=0.0)
    loaded = xl330(load_noise=0.0)
    held = []
    for servo in (plain, loaded):
        rec = _hold(pendulum, servo, mass=0.3, angle=70.0)
        motor = servo.exact_calibration().load_torque(rec.tau[:, 0], 0.0)
        end = rec.truth["stuck"][:, 0] > 0.5
        held.append(np.abs(motor - rec.truth["tau"][:, 0])[end])
    assert held[0].max() <= plain.stiction + 1e-9
    assert held[1].max() > plain.stiction
    bound = loaded.stiction + loaded.load_friction * 2.2 * np.abs(motor[end]).max()
    assert held[1].max() <= bound


def test_servo_settings_that_do_not_exist_are_refused(pendulum):
    with pytest.raises(ScenarioError, match=r"servo\.reading"):
        xl330(reading="load")  # no Present Load on protocol 2.0
    with pytest.raises(ScenarioError, match=r"servo\.controller"):
        ServoModel(spec=XL330, controller="compliance", voltage=5.0)
    with pytest.raises(ScenarioError, match="torque_limit"):
        xl330(torque_limit=1023)  # above the PWM limit
    with pytest.raises(ScenarioError, match=r"servo\.voltage"):
        xl330(voltage=7.4)  # the BAM bench's, above the rating
    two = ArmModel.from_urdf()  # the paper's arm, two joints
    stages = (Stage("hold", 1.0, (0.0, 90.0), 0.1),)
    with pytest.raises(ScenarioError, match=r"servo\.reading"):
        simulate(Scenario("x", stages), two, [mx64(), mx106(reading="pwm")])

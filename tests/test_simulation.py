"""The simulated arm and servos: physics, sensors and bad scenarios."""

from __future__ import annotations

import numpy as np
import pytest

from cosim import (
    BaseOscillation,
    Scenario,
    ScenarioError,
    Stage,
    ax18a,
    mx28,
    series_a,
    simulate,
)
from cosim.evaluation import measurement_noise, settled
from cosim.friction import friction_step
from dynamics import AX18A, MX28, Payload


@pytest.fixture(scope="module")
def held(paper_arm):
    """Three poses held 3 s each with loads, no sensor noise."""
    quiet = (mx28(load_noise=0.0), ax18a(load_noise=0.0))
    stages = (
        Stage("a", 3.0, (45, 45), 0.0),
        Stage("b", 3.0, (45, 45), 0.273),
        Stage("c", 3.0, (30, 60), 0.2, (0.0, 0.0, -0.01)),
    )
    scenario = Scenario("held", stages)
    return scenario, simulate(scenario, paper_arm, quiet, seed=3), quiet


def test_plant_at_rest_matches_the_model_within_the_friction_band(paper_arm, held):
    scenario, rec, servos = held
    # at rest: stuck by friction (an AX-18A with little load may hunt instead)
    at_rest = settled(scenario, rec, 1.5) & rec.truth["stuck"].all(axis=1)
    assert at_rest.sum() > 50
    stiction = np.array([s.stiction for s in servos])
    for k in np.flatnonzero(at_rest):
        stage = scenario.stages[int(rec.truth["stage"][k])]
        payload = Payload(stage.payload_mass, stage.payload_com)
        model = paper_arm.joint_torques(rec.truth["q"][k], payload=payload)
        # at rest Drake's applied torque is exactly the static load: the same
        # rigid-body statics in float64, so round-off of O(1 N·m) torques only
        np.testing.assert_allclose(rec.truth["tau"][k], model, rtol=0, atol=1e-12)
    # ... and the motor's share of it lies within the stiction band, seen
    # through the load register: it holds the nearest integer to duty +
    # load_offset (round to nearest), so the duty read back is within half a
    # unit of the motor's
    torque_per_duty = np.array([s.torque_per_duty for s in servos])
    offset = np.array([s.load_offset for s in servos])
    duty = -(rec.raw["load_fraction"][at_rest] * 1024) - offset  # motor sense
    motor = duty * torque_per_duty
    model = rec.truth["tau"][at_rest]
    assert (np.abs(motor - model) <= stiction + 0.5 * torque_per_duty).all()


def test_quantisation_is_exact(held):
    _, rec, _ = held
    ticks = rec.raw["position_ticks"]
    assert np.array_equal(ticks, np.round(ticks))
    np.testing.assert_array_equal(rec.q[:, 0], MX28.ticks_to_rad(ticks[:, 0]))
    np.testing.assert_array_equal(rec.q[:, 1], AX18A.ticks_to_rad(ticks[:, 1]))
    # the true angle is within half a tick of what the encoder reports
    half_tick = np.radians([MX28.deg_per_tick, AX18A.deg_per_tick]) / 2
    assert (np.abs(rec.q - rec.truth["q"]) <= half_tick + 1e-12).all()
    register = rec.raw["load_register"]
    fraction = np.where(register >= 1024, -(register - 1024), register) / 1024
    np.testing.assert_array_equal(rec.raw["load_fraction"], fraction)
    np.testing.assert_allclose(rec.tau, fraction * [2.5, 1.8], rtol=0, atol=1e-15)
    speed = rec.raw["speed_register"]
    for j, servo in enumerate((MX28, AX18A)):
        np.testing.assert_array_equal(
            rec.v[:, j], servo.speed_register_to_rad_s(speed[:, j])
        )
    # a joint held by friction reads zero speed
    stuck = rec.truth["stuck"].astype(bool)
    assert (rec.v[stuck] == 0.0).all()


def test_read_rate_and_timeline(held):
    scenario, rec, _ = held
    np.testing.assert_allclose(np.diff(rec.t), 1 / scenario.rate, atol=1e-12)
    assert len(rec) == round(scenario.duration * scenario.rate)
    # each read belongs to the stage running at its time
    stage = np.searchsorted(scenario.starts, rec.t, side="right") - 1
    np.testing.assert_array_equal(rec.truth["stage"], stage)
    np.testing.assert_array_equal(
        rec.truth["mass"], [scenario.stages[k].payload_mass for k in stage]
    )


def test_base_motion_is_recorded(paper_arm):
    shake = Stage(
        "shake", 2.0, (45, 45), 0.1, base=BaseOscillation("vertical", 0.05, 2.0)
    )
    rec = simulate(Scenario("shake", (shake,), settle=0.5), paper_arm, seed=1)
    a_z = rec.base[:, 12]  # linear acceleration, world z [m/s²]
    w = 2 * np.pi * 2.0
    np.testing.assert_allclose(a_z, -0.05 * w**2 * np.sin(w * rec.t), atol=1e-9)


def test_stiction_holds_and_breaks():
    mass = np.diag([0.01, 0.02])
    at_rest = np.zeros(2)
    # a push below break-away on joint 0: friction cancels it exactly
    f, v, held = friction_step(
        mass, np.array([0.03, 0.0]), at_rest, 1e-3, np.full(2, 0.04), np.full(2, 0.05)
    )
    np.testing.assert_allclose(f, [-0.03, 0.0])
    np.testing.assert_array_equal(v, 0.0)
    assert held.all()
    # above break-away it slides, with Coulomb friction against the motion
    f, v, held = friction_step(
        mass, np.array([0.08, 0.0]), at_rest, 1e-3, np.full(2, 0.04), np.full(2, 0.05)
    )
    assert f[0] == pytest.approx(-0.04) and v[0] == pytest.approx(1e-3 * 0.04 / 0.01)
    np.testing.assert_array_equal(held, [False, True])


def test_friction_that_stops_a_joint_is_what_stopping_took():
    mass = np.diag([0.01, 0.02])
    coulomb, stiction = np.full(2, 0.04), np.full(2, 0.05)
    # joint 0 slides slowly: a whole step of Coulomb friction would reverse
    # it, so it stops, and the friction reported is the torque that stopping
    # took (M Δv / dt), below Coulomb: the momentum balance holds
    v = np.array([1e-3, 0.0])
    f, v_next, _ = friction_step(mass, np.zeros(2), v, 1e-3, coulomb, stiction)
    assert v_next[0] == 0.0
    np.testing.assert_allclose(mass @ (v_next - v) / 1e-3, f, atol=1e-15)
    assert f[0] == pytest.approx(-0.01) and abs(f[0]) < coulomb[0]


def test_the_true_torque_of_a_hunting_servo_averages_to_the_load(paper_arm):
    # at POS(90, 0) with 360 g both servos hunt in a limit cycle, their
    # velocity crossing zero every few steps; the torque they apply (truth
    # "tau") averages to what the load and the arm weigh at the true angles.
    # It read 11 and 9 mN·m high when a stop was booked as a whole step of
    # Coulomb friction.
    scenario = series_a((90, 0), (0.36,), stage_duration=10.0)
    rec = simulate(scenario, paper_arm, seed=2)
    part = rec.select(settled(scenario, rec, 2.0, 1))
    assert not part.truth["stuck"].any()  # hunting throughout
    applied = np.asarray(part.truth["tau"])
    weight = np.array(
        [paper_arm.joint_torques(q, payload=Payload(0.36)) for q in part.truth["q"]]
    )
    gap = applied - weight
    # reads meet the cycle at random phases: the mean's std is std/√n
    tolerance = 4 * gap.std(axis=0) / np.sqrt(len(gap))
    assert np.all(np.abs(gap.mean(axis=0)) < tolerance), (gap.mean(axis=0), tolerance)


def test_a_held_servo_reads_its_duty_step_not_the_load(paper_arm):
    # a stuck MX-28 reads the duty of its tick error (4 units, 24.7 mN·m per
    # tick at P = 32) and a stuck AX-18A its own: loads within one step and
    # the friction band end at the same ticks with the same readings, bit for
    # bit (issue 4's accuracy floor at POS(0, 90))
    parts = []
    for mass in (0.134, 0.146):
        scenario = series_a((0, 90), (mass,), stage_duration=3.0)
        rec = simulate(scenario, paper_arm, seed=0)
        parts.append(rec.select(settled(scenario, rec, 2.0, 1)))
    a, b = parts
    assert a.truth["stuck"].all() and b.truth["stuck"].all()
    np.testing.assert_array_equal(a.raw["position_ticks"], b.raw["position_ticks"])
    np.testing.assert_array_equal(a.raw["load_register"], b.raw["load_register"])
    # while the joints carry what the 12 g more weighs (stuck: the torque the
    # servos apply is gravity's; the true angles differ within a tick)
    carried = b.truth["tau"].mean(axis=0) - a.truth["tau"].mean(axis=0)
    q = a.truth["q"].mean(axis=0)
    weighs = paper_arm.joint_torques(q, payload=Payload(0.146)) - (
        paper_arm.joint_torques(q, payload=Payload(0.134))
    )
    # 1 %: a tick (1.5 mrad) of the true angles is 0.15 % of the torque here
    np.testing.assert_allclose(carried, weighs, rtol=0.01)
    assert np.all(weighs > 0.010)


def test_measurement_noise_is_one_register_unit():
    servos = (mx28(), ax18a())
    noise = measurement_noise(servos)
    expected = [s.torque_per_duty * np.sqrt(1 + 1 / 12) for s in servos]
    np.testing.assert_allclose(noise, expected)


@pytest.mark.parametrize(
    ("servo", "volts"),
    [(mx28, 11.1), (mx28, 12.0), (mx28, 14.8), (ax18a, 9.6), (ax18a, 12.0)],
)
def test_simulated_back_emf_is_the_datasheets_at_any_supply(servo, volts):
    # stall torque and no-load speed both scale with the supply, so the
    # estimators' gain · back_emf is the motor's loss per speed: to 1 %, how
    # far the datasheet's stall torques are from proportional (MX-28: 2.3,
    # 2.5, 3.1 N·m at 11.1, 12, 14.8 V), and 1023 vs 1024 steps full scale
    model = servo(voltage=volts)
    assert model.no_load_speed == pytest.approx(
        model.spec.no_load_speed * volts / 12, rel=1e-12
    )
    exact = model.exact_calibration()
    expected = exact.gain * model.spec.back_emf * 1023 / 1024
    assert exact.damping == pytest.approx(expected, rel=0.01)
    if volts == 12.0:
        assert exact.damping == pytest.approx(expected, rel=1e-12)


def test_bad_supply_is_refused_naming_it():
    with pytest.raises(ScenarioError) as err:
        mx28(voltage=float("nan"))
    assert err.value.field == "servo.voltage"


def test_bad_servo_value_is_refused_naming_the_field():
    # (the scenario's own fields: test_scenarios.py)
    with pytest.raises(ScenarioError) as err:
        mx28(coulomb=-0.01)
    assert err.value.field == "servo.coulomb"
    for field in ("stiction", "load_offset", "read_jitter"):
        with pytest.raises(ScenarioError) as err:
            mx28(**{field: float("nan")})
        assert err.value.field == f"servo.{field}"


def test_pose_outside_the_limits_is_refused_before_simulating(paper_arm):
    scenario = Scenario("x", (Stage("up", 1.0, (120, 0)),))
    with pytest.raises(ScenarioError, match=r"stages\[0\]\.pose_deg\[0\]") as err:
        simulate(scenario, paper_arm)
    assert "'up'" in str(err.value)


def test_pose_with_the_wrong_angle_count_is_refused_naming_it(paper_arm):
    scenario = Scenario("x", (Stage("three", 1.0, (0, 0, 0)),))
    with pytest.raises(ScenarioError, match=r"needs 2 angles") as err:
        simulate(scenario, paper_arm)
    assert err.value.field == "stages[0].pose_deg"
    assert "'three'" in str(err.value)


def test_servos_on_different_supplies_are_refused(paper_arm):
    # one bus, one supply: the readings are decoded at it
    scenario = Scenario("x", (Stage("a", 1.0, (45, 45)),))
    with pytest.raises(ScenarioError) as err:
        simulate(scenario, paper_arm, servo=(mx28(voltage=12.0), ax18a(voltage=11.1)))
    assert err.value.field == "servo.voltage"


def test_servo_count_must_match_the_arm(paper_arm):
    scenario = Scenario("x", (Stage("a", 1.0, (45, 45)),))
    with pytest.raises(ScenarioError, match="servo"):
        simulate(scenario, paper_arm, servo=(mx28(),))


def test_each_servo_reads_with_its_own_latency(paper_arm):
    # the MX-28's readings a read (20 ms at 50 Hz) late, the AX-18A's on time
    # (reads locked to the control loop, so that a read late is the read before)
    scenario = Scenario("move", (Stage("a", 0.5, (0, 90)), Stage("b", 0.5, (20, 70))))
    quiet = dict(load_noise=0.0, read_jitter=0.0)
    on_time = simulate(scenario, paper_arm, (mx28(**quiet), ax18a(**quiet)), seed=1)
    late = simulate(
        scenario, paper_arm, (mx28(latency=0.02, **quiet), ax18a(**quiet)), seed=1
    )
    for key in ("position_ticks", "load_register", "speed_register"):
        np.testing.assert_array_equal(late.raw[key][1:, 0], on_time.raw[key][:-1, 0])
        np.testing.assert_array_equal(late.raw[key][:, 1], on_time.raw[key][:, 1])
    assert (np.diff(on_time.raw["position_ticks"][:, 0]) != 0).any()  # it moves


def test_reads_meet_the_control_loop_at_random_phases(paper_arm):
    # An AX-18A holding 360 g at POS(45, 45) chatters across a tick edge at
    # the loop's rate, its duty a punch (32 units) apart on alternate steps.
    # Reads locked to the loop (20 ms = 10 steps) see one of the two levels
    # only, and a still encoder; reads at random phases see both.
    scenario = Scenario("hold", (Stage("a", 4.0, (45, 45), 0.36),))
    upper = []
    for jitter in (0.0, 0.004):
        servos = (mx28(read_jitter=jitter), ax18a(read_jitter=jitter))
        rec = simulate(scenario, paper_arm, servos, seed=0)
        load = rec.raw["load_register"][rec.t >= 2.0, 1]
        # the levels are 32 units apart, the noise a unit
        upper.append(np.mean(load > load.min() + 16))
    assert upper[0] == 0.0  # locked: one level (the reads' minimum is in it)
    # random phases over two loop steps: each level half the time, to the
    # binomial spread of the 100 reads (0.05): 4 of it
    assert abs(upper[1] - 0.5) < 0.2


def test_read_jitter_must_stay_within_a_read_period(paper_arm):
    scenario = Scenario("x", (Stage("a", 0.2, (45, 45)),), rate=100.0)
    servos = (mx28(read_jitter=0.01), ax18a())
    with pytest.raises(ScenarioError) as err:
        simulate(scenario, paper_arm, servos)
    assert err.value.field == "servo.read_jitter"


def test_each_reads_truth_is_from_the_step_it_sampled(paper_arm, held):
    # with jitter (the default) each joint is sampled at its own step; the
    # truth beside a reading is that step's: the encoder reads its true angle
    _, rec, _ = held
    assert rec.raw["position_ticks"].shape == rec.truth["q"].shape
    for j, spec in enumerate((MX28, AX18A)):
        np.testing.assert_array_equal(
            rec.raw["position_ticks"][:, j], spec.rad_to_ticks(rec.truth["q"][:, j])
        )


def test_a_gain_fitted_with_an_unknown_load_owns_up_to_its_trade_off(paper_arm):
    # one unknown 0.2 kg at four poses: the arm's own torque varies with the
    # poses almost as the payload's does, so gain and mass trade off, and
    # the servos' held friction (the band given) leaves them unresolved. The
    # fit must say so: σ wide enough to cover the truth, no valid estimate.
    # Regressing sample by sample on the hunting readings once shrank both
    # gains to their box (0.05) and reported m = 0 ± 3.5 g.
    from dataclasses import replace

    from cosim import paper_servos
    from estimator import BatchEstimator

    start = {
        name: replace(servo.exact_calibration(), friction=0.02)
        for name, servo in zip(paper_arm.joint_names, paper_servos(), strict=True)
    }
    poses = ((45, 45), (30, 60), (60, 10), (0, 90))
    scenario = Scenario("one load", tuple(Stage(f"{p}", 4.0, p, 0.2) for p in poses))
    rec = simulate(scenario, paper_arm, seed=0)
    fit = BatchEstimator(
        paper_arm, start, fit_calibration=True, com_bounds=((0.0, 0.0),) * 3
    ).fit(rec.select(settled(scenario, rec, 2.0)))
    # the gains and offsets off their box (m = 0 is an answer, not a bound hit)
    assert len(fit.extras["at_bounds"]) == 0
    assert abs(fit.mass - 0.2) < 3 * fit.mass_std
    assert not fit.valid

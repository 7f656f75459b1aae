"""The active weighing manoeuvre (estimator.weighing, cosim Stage.weighing).

The plan must stay within its bounds and come back to the pose at rest;
the simulator must follow it one second into the stage and return; a
scenario file says ``weighing: true``; and the batch fit must use the
motion: at POS(45, 45), where the held servos hunt and the fit misses by
14–23 g, the manoeuvre brings it within a few grams (centre of mass at the
grasp point, the paper's assumption).
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim import (
    Scenario,
    ScenarioError,
    Stage,
    load_scenario,
    save_scenario,
    series_a,
    simulate,
)
from cosim.evaluation import fit_calibration, settled
from cosim.scenario import WEIGHING_START
from dynamics import InvalidInput
from estimator import BatchEstimator, WeighingPlan, plan_weighing


@pytest.fixture(scope="module")
def plan(paper_arm) -> WeighingPlan:
    return plan_weighing(
        paper_arm, np.radians([45.0, 45.0]), servos=["MX-28", "AX-18A"]
    )


def test_the_plan_keeps_its_bounds_and_comes_back_at_rest(paper_arm, plan):
    q0 = np.radians([45.0, 45.0])
    assert plan.duration == pytest.approx(2.0)
    np.testing.assert_allclose(plan.q_goal[0], q0, atol=1e-12)
    np.testing.assert_allclose(plan.q_goal[-1], q0, atol=1e-12)
    assert (np.abs(plan.q_goal - q0) <= 0.2 + 1e-12).all()  # max_amplitude
    assert (plan.q_goal >= paper_arm.lower_limits).all()
    assert (plan.q_goal <= paper_arm.upper_limits).all()
    assert (plan.max_speed <= 2.0).all()  # max_speed
    # at rest at both ends: the first and last steps barely move
    step = np.abs(np.diff(plan.q_goal, axis=0))
    assert step[0].max() < 1e-3 and step[-1].max() < 1e-3
    # friction from both sides: every joint that moves reverses
    v = np.diff(plan.q_goal, axis=0)
    for j in np.flatnonzero(plan.amplitude > 0):
        assert (v[:, j] > 1e-6).any() and (v[:, j] < -1e-6).any()
    assert plan.determined[0] and np.isfinite(plan.information)
    np.testing.assert_allclose(plan.goal(-1.0), q0)
    mid = int(np.argmin(np.abs(plan.t - 0.5 * plan.duration)))
    np.testing.assert_allclose(plan.goal(plan.t[mid]), plan.q_goal[mid], atol=1e-12)


def test_bad_plans_are_refused(paper_arm):
    with pytest.raises(InvalidInput, match="q0"):
        plan_weighing(paper_arm, np.radians([170.0, 0.0]))
    with pytest.raises(InvalidInput, match="duration"):
        plan_weighing(paper_arm, np.radians([45.0, 45.0]), duration=0.0)
    with pytest.raises(InvalidInput, match="max_speed"):
        plan_weighing(paper_arm, np.radians([45.0, 45.0]), max_speed=1e-3)


def test_the_simulator_runs_it_and_returns(paper_arm, plan, tmp_path):
    stages = (Stage("weighed", 5.0, (45.0, 45.0), 0.138, weighing=True),)
    scenario = Scenario("weigh", stages)
    rec = simulate(scenario, paper_arm, seed=0)
    q = np.asarray(rec.truth["q"])
    during = (rec.t > WEIGHING_START + 0.2) & (rec.t < WEIGHING_START + 1.8)
    before = (rec.t > 0.5) & (rec.t < WEIGHING_START)
    after = rec.t > WEIGHING_START + plan.duration + 1.0
    # it moves by the plan's amplitude, and holds the pose again after,
    # where it held it before but for the friction each gear holds there
    # (the MX-28's ±27 mN·m over its P gain's 25 mN·m per tick: a tick or
    # two, 1.5 mrad each; the AX-18A's 5 mrad ticks)
    assert np.ptp(q[during], axis=0).max() > 0.2
    shift = np.abs(q[after].mean(axis=0) - q[before].mean(axis=0))
    assert (shift < [3 * 0.0015, 3 * 0.005]).all(), shift
    # the file says so, and reads back
    path = tmp_path / "weigh.yaml"
    save_scenario(scenario, path)
    assert "weighing: true" in path.read_text()
    assert load_scenario(path) == scenario
    with pytest.raises(ScenarioError, match="duration"):
        Stage("short", 3.0, (45.0, 45.0), weighing=True)  # no room for it
    with pytest.raises(ScenarioError, match="weighing"):
        Stage("odd", 5.0, (45.0, 45.0), weighing="yes")


@pytest.mark.slow  # series A at one pose, twice
def test_the_batch_fit_uses_the_motion(paper_arm):
    calibration = fit_calibration(paper_arm)
    held, moved = series_a((45, 45)), series_a((45, 45), weighing=True)
    errors = []
    for scenario in (held, moved):
        rec = simulate(scenario, paper_arm, seed=0)
        fit = BatchEstimator(paper_arm, calibration, com=(0, 0, 0))
        part = rec.select(settled(scenario, rec, 1.0, 2))  # 273 g
        errors.append(abs(fit.fit(part).mass - 0.273))
    # held, the hunting servos' friction leaves 14 g; moved, a few
    assert errors[1] < errors[0] / 3


def test_a_joint_at_its_limit_moves_to_one_side(paper_arm):
    # POS(90, 0): joint 1 at its upper limit has no room about the pose;
    # the plan moves it below instead (s = −1), within the limits
    q0 = np.radians([90.0, 0.0])
    assert q0[0] == pytest.approx(paper_arm.upper_limits[0])
    plan = plan_weighing(paper_arm, q0, servos=["MX-28", "AX-18A"])
    assert plan.amplitude[0] > 0 and plan.centre[0] == -1.0
    assert (plan.q_goal[:, 0] <= paper_arm.upper_limits[0] + 1e-12).all()
    assert np.ptp(plan.q_goal[:, 0]) > 0.1
    np.testing.assert_allclose(plan.q_goal[[0, -1]], [q0, q0], atol=1e-12)


def test_a_manoeuvre_the_servos_cannot_fly_names_its_stage(paper_arm, monkeypatch):
    # 5 kg to hold: no candidate within the servos' torque; the simulator
    # says which stage, before simulating anything
    import estimator.weighing as weighing

    original = weighing.plan_weighing
    monkeypatch.setattr(
        weighing, "plan_weighing", lambda *a, **k: original(*a, **k, max_mass=5.0)
    )
    stages = (
        Stage("ok", 5.0, (45.0, 45.0)),
        Stage("lift", 5.0, (45.0, 45.0), 0.1, weighing=True),
    )
    with pytest.raises(ScenarioError, match=r"stages\[1\]\.weighing"):
        simulate(Scenario("heavy", stages), paper_arm, seed=0)

"""The simulator's edge cases (issue 14): what cannot be simulated is refused
before any work with the field named; what saturates the servos is said,
with the stage."""

from __future__ import annotations

import pytest

from cosim import BaseOscillation, Scenario, ScenarioError, Stage, simulate
from cosim.cli import main


def _two(second: Stage) -> Scenario:
    return Scenario("edge", (Stage("hold", 1.0, (45.0, 45.0)), second), settle=0.2)


def test_an_oscillation_the_bus_cannot_follow_is_refused_by_field():
    with pytest.raises(ScenarioError, match=r"stages\[1\]\.base\.frequency") as err:
        _two(Stage("shake", 1.0, (45.0, 45.0), base=BaseOscillation(frequency=100.0)))
    assert "half the read rate" in str(err.value)
    with pytest.raises(ScenarioError, match="5 g"):
        _two(
            Stage(
                "shake",
                1.0,
                (45, 45),
                base=BaseOscillation(amplitude=5.0, frequency=2.0),
            )
        )


def test_a_pose_out_of_limits_names_its_stage_by_index(paper_arm):
    scenario = Scenario(
        "limits",
        (
            Stage("a", 1.0, (45, 45)),
            Stage("b", 1.0, (45, 45)),
            Stage("c", 1.0, (170, 0)),
        ),
    )
    with pytest.raises(ScenarioError, match=r"stages\[2\]\.pose_deg\[0\]"):
        simulate(scenario, paper_arm)


@pytest.mark.slow  # a simulated run
def test_a_payload_that_saturates_the_servos_is_said_with_its_stage(paper_arm):
    scenario = _two(Stage("50 kg", 1.0, (45.0, 45.0), payload_mass=50.0))
    with pytest.warns(
        UserWarning, match=r"saturated in \d+ of 100 reads \(stages\[1\] '50 kg'"
    ):
        rec = simulate(scenario, paper_arm)
    assert rec.saturated[rec.t >= 1.0].any() and not rec.saturated[rec.t < 0.5].any()


def test_a_negative_seed_is_refused_before_any_work(tmp_path, capsys):
    for command in (["simulate", "x.yaml", "-o", str(tmp_path / "r.npz")], ["demo"]):
        with pytest.raises(SystemExit) as err:
            main([*command, "--seed", "-1"])
        assert err.value.code == 2
        assert "--seed" in capsys.readouterr().err

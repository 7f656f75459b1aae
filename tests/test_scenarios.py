"""The paper's series A, B, C and YAML user scenarios (cosim.scenarios)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from cosim import (
    PAPER_SERIES,
    BaseOscillation,
    BaseTilt,
    Scenario,
    ScenarioError,
    Stage,
    load_scenario,
    paper_series,
    save_scenario,
    series_a,
    series_b,
    series_c,
)
from cosim.scenario_file import scenario_from_dict, scenario_to_dict

EXAMPLE = """\
name: my run
rate: 50          # Hz
settle: 1.0       # s
stages:
  - name: empty
    duration: 5     # s
    pose_deg: [45, 45]
    payload_mass: 0.0
  - name: shaking
    duration: 10
    pose_deg: [45, 45]
    payload_mass: 0.273
    payload_com: [0, 0, -0.01]
    base: {oscillation: {direction: vertical, amplitude: 0.05, frequency: 2.0}}
  - name: tilted
    duration: 5
    pose_deg: [45, 45]
    base: {tilt: {roll: 0.0, pitch: 0.1}}
"""

EXPECTED = Scenario(
    "my run",
    (
        Stage("empty", 5.0, (45.0, 45.0), 0.0),
        Stage(
            "shaking",
            10.0,
            (45.0, 45.0),
            0.273,
            (0.0, 0.0, -0.01),
            BaseOscillation("vertical", 0.05, 2.0),
        ),
        Stage("tilted", 5.0, (45.0, 45.0), base=BaseTilt(0.0, 0.1)),
    ),
    rate=50.0,
    settle=1.0,
)


ANY = object()  # an error value the test does not pin (NaN never equals itself)


def example() -> dict:
    # a fresh copy each time: the error tests mutate it
    return yaml.safe_load(EXAMPLE)


def assert_error(call, field: str, value=ANY) -> ScenarioError:
    """Run ``call``; it must raise a ScenarioError naming ``field`` (and ``value``)."""
    with pytest.raises(ScenarioError) as info:
        call()
    assert info.value.field == field, str(info.value)
    if value is not ANY:
        assert info.value.value == value, str(info.value)
    return info.value


@pytest.mark.parametrize("pose", [(0, 90), (45, 45), (90, 0)])
def test_series_a_timeline(pose):
    sc = series_a(pose)
    assert sc.name == f"series A POS({pose[0]}, {pose[1]})"
    assert [s.name for s in sc.stages] == ["no load", "138 g", "273 g", "360 g"]
    assert [s.payload_mass for s in sc.stages] == [0.0, 0.138, 0.273, 0.360]
    assert all(s.pose_deg == tuple(map(float, pose)) for s in sc.stages)
    assert all(s.base is None and s.duration == 10.0 for s in sc.stages)
    assert sc.duration == 40.0 and sc.rate == 50.0
    np.testing.assert_array_equal(sc.starts, [0, 10, 20, 30])


@pytest.mark.parametrize(
    ("direction", "vector"), [("horizontal", (1, 0, 0)), ("vertical", (0, 0, 1))]
)
def test_series_b_timeline(direction, vector):
    sc = series_b(direction)
    assert direction in sc.name
    assert [s.name for s in sc.stages] == ["settle", "0.5 Hz", "2 Hz"]
    assert all(s.payload_mass == 0.273 for s in sc.stages)
    assert all(s.pose_deg == (45.0, 45.0) for s in sc.stages)
    assert sc.stages[0].base is None
    for stage, freq in zip(sc.stages[1:], (0.5, 2.0), strict=True):
        assert isinstance(stage.base, BaseOscillation)
        assert stage.base.amplitude == 0.05 and stage.base.frequency == freq
        np.testing.assert_array_equal(stage.base.direction, vector)
    assert sc.duration == 30.0
    np.testing.assert_array_equal(sc.starts, [0, 10, 20])


def test_series_c_timeline():
    sc = series_c()
    assert [s.name for s in sc.stages] == ["no load", "36.3 g"]
    assert [s.payload_mass for s in sc.stages] == [0.0, 0.0363]
    assert all(s.pose_deg == (45.0, 45.0) and s.base is None for s in sc.stages)
    assert sc.duration == 30.0
    np.testing.assert_array_equal(sc.starts, [0, 15])


def test_paper_series_has_the_six_runs():
    assert len(PAPER_SERIES) == 6
    poses = {sc.stages[0].pose_deg for k, sc in PAPER_SERIES.items() if "A" in k}
    assert poses == {(0.0, 90.0), (45.0, 45.0), (90.0, 0.0)}
    assert PAPER_SERIES["B-vertical"] == series_b("vertical")
    assert PAPER_SERIES["C"] == series_c()
    assert all(sc.rate == 100.0 for sc in paper_series(100.0).values())
    with pytest.raises(TypeError):
        PAPER_SERIES["mine"] = series_c()  # read-only: shared by every caller


def test_custom_pose_and_masses():
    sc = series_a((10, 20, 30), masses=(0.05, 0.5), stage_duration=2.5, rate=100)
    assert [s.payload_mass for s in sc.stages] == [0.0, 0.05, 0.5]
    assert sc.stages[0].pose_deg == (10.0, 20.0, 30.0)
    assert sc.duration == 7.5 and sc.rate == 100.0
    assert series_c(mass=0.1).stages[1].name == "100 g"


@pytest.mark.parametrize(
    ("call", "field", "value"),
    [
        (lambda: series_a(masses=(0.1, -0.2)), "masses[1]", -0.2),
        (lambda: series_a(masses=(0.1, float("nan"))), "masses[1]", ANY),
        (lambda: series_a(rate=0), "rate", 0),
        (lambda: series_a(stage_duration=-1), "stage_duration", -1),
        (lambda: series_b(frequencies=(0.5, 0.0)), "frequencies[1]", 0.0),
        (lambda: series_b(amplitude=-0.05), "amplitude", -0.05),
        (lambda: series_b(direction="sideways"), "direction", "sideways"),
        (lambda: series_b(mass=-1.0), "mass", -1.0),
        (lambda: series_b(rate=-50), "rate", -50),
        (lambda: series_c(mass=-0.01), "mass", -0.01),
        (lambda: series_c(pose=(45, "x")), "pose[1]", "x"),
    ],
)
def test_series_errors_name_the_field(call, field, value):
    assert_error(call, field, value)


@pytest.mark.parametrize(
    ("call", "field", "value"),
    [
        (lambda: Stage("s", 1.0, (0, 0), payload_mass=-0.1), "payload_mass", -0.1),
        (lambda: Stage("s", 0.0, (0, 0)), "duration", 0.0),
        (lambda: BaseOscillation("vertical", 0.05, 0.0), "base.frequency", 0.0),
        (lambda: BaseOscillation("vertical", 0.05, -2.0), "base.frequency", -2.0),
        (lambda: Scenario("s", (Stage("s", 1.0, (0, 0)),), rate=0.0), "rate", 0.0),
        (lambda: Scenario("s", (Stage("s", 1.0, (0, 0)),), rate=-5), "rate", -5),
        # a string, a bool or a NaN is no number, wherever it stands
        (lambda: Stage("s", 1.0, (0, 0), payload_mass="heavy"), "payload_mass", ANY),
        (lambda: Stage("s", 1.0, (0, 0), payload_mass=True), "payload_mass", True),
        (lambda: Stage("s", 1.0, (0, True)), "pose_deg[1]", True),
        (lambda: BaseTilt(pitch=float("nan")), "base.pitch", ANY),
        (lambda: BaseOscillation("vertical", 0.05, 2.0, roll="x"), "base.roll", "x"),
        (lambda: BaseOscillation(("1", 0, 0)), "base.direction[0]", "1"),
        (lambda: BaseOscillation((0, True, 0)), "base.direction[1]", True),
        (
            lambda: Scenario("s", (Stage("s", 1.0, (0, 0)),), start_pose_deg=(0, "x")),
            "start_pose_deg[1]",
            "x",
        ),
        (
            lambda: Scenario("s", (Stage("a", 1.0, (0, 0)), Stage("b", 1.0, (0,)))),
            "stages[1].pose_deg",
            (0.0,),
        ),
    ],
)
def test_dataclass_errors_name_the_field(call, field, value):
    assert_error(call, field, value)


def test_yaml_example_loads(tmp_path):
    path = tmp_path / "run.yaml"
    path.write_text(EXAMPLE)
    sc = load_scenario(path)
    assert sc == EXPECTED
    assert sc.stages[1].base.direction == (0.0, 0.0, 1.0)
    assert sc.duration == 20.0


@pytest.mark.parametrize(
    "sc", [EXPECTED, *PAPER_SERIES.values()], ids=lambda sc: sc.name
)
def test_save_load_round_trip(tmp_path, sc):
    path = tmp_path / "run.yaml"
    save_scenario(sc, path)
    back = load_scenario(path)
    assert back == sc and back.notes == sc.notes
    assert scenario_from_dict(scenario_to_dict(sc)) == sc


def test_custom_direction_round_trips_to_an_ulp(tmp_path):
    base = BaseOscillation((1, 0, 1), 0.02, 1.0, roll=0.1)
    sc = Scenario("diag", (Stage("s", 1.0, (0, 0), base=base),))
    save_scenario(sc, tmp_path / "d.yaml")
    back = load_scenario(tmp_path / "d.yaml").stages[0].base
    np.testing.assert_allclose(back.direction, base.direction, rtol=1e-15)
    assert (back.amplitude, back.frequency, back.roll) == (0.02, 1.0, 0.1)


def _set(data: dict, path: list, value) -> None:
    for key in path[:-1]:
        data = data[key]
    data[path[-1]] = value


def test_a_bad_element_of_a_direction_names_its_full_path():
    # the dataclass names it base.direction[1]; the file knows where it is
    data = example()
    _set(data, ["stages", 1, "base", "oscillation", "direction"], [0, "z", 1])
    assert_error(lambda: scenario_from_dict(data), f"{OSC}.direction[1]", "z")


@pytest.mark.parametrize(
    ("where", "field"),
    [
        (["colour"], "colour"),
        (["stages", 0, "colour"], "stages[0].colour"),
        (["stages", 1, "base", "colour"], "stages[1].base.colour"),
        (
            ["stages", 1, "base", "oscillation", "frequncy"],
            "stages[1].base.oscillation.frequncy",
        ),
        (["stages", 2, "base", "tilt", "yaw"], "stages[2].base.tilt.yaw"),
    ],
)
def test_unknown_field_names_its_full_path(where, field):
    data = example()
    _set(data, where, 3.0)
    error = assert_error(lambda: scenario_from_dict(data), field, 3.0)
    assert "unknown" in error.reason


@pytest.mark.parametrize(
    ("where", "field"),
    [
        (["stages", 0, "duration"], "stages[0].duration"),
        (["name"], "name"),
        (["stages"], "stages"),
        (
            ["stages", 1, "base", "oscillation", "amplitude"],
            "stages[1].base.oscillation.amplitude",
        ),
    ],
)
def test_missing_field_is_named(where, field):
    data = example()
    node = data
    for key in where[:-1]:
        node = node[key]
    del node[where[-1]]
    error = assert_error(lambda: scenario_from_dict(data), field, None)
    assert "missing" in error.reason


OSC = "stages[1].base.oscillation"


@pytest.mark.parametrize(
    ("where", "value", "field"),
    [
        (["stages", 0, "payload_mass"], -0.1, "stages[0].payload_mass"),
        (["stages", 1, "base", "oscillation", "frequency"], 0.0, f"{OSC}.frequency"),
        (["stages", 1, "base", "oscillation", "amplitude"], -1, f"{OSC}.amplitude"),
        (["stages", 1, "base", "oscillation", "direction"], "up", f"{OSC}.direction"),
        (
            ["stages", 1, "base", "oscillation", "direction"],
            (0, 0, 0),
            f"{OSC}.direction",
        ),
        (["rate"], 0, "rate"),
        (["settle"], -1.0, "settle"),
        (["stages", 2, "duration"], "5 s", "stages[2].duration"),
        (["stages", 2, "duration"], 0, "stages[2].duration"),
        (["stages", 0, "pose_deg", 1], True, "stages[0].pose_deg[1]"),
        (["stages", 0, "payload_com"], [0, 0], "stages[0].payload_com"),
        (
            ["stages", 2, "base", "tilt", "pitch"],
            float("inf"),
            "stages[2].base.tilt.pitch",
        ),
        (["stages", 1, "name"], 7, "stages[1].name"),
        (["stages", 1, "base"], "shaking", "stages[1].base"),
        (["stages", 1], "a stage", "stages[1]"),
        (["stages"], [], "stages"),
        (["stages", 2, "pose_deg"], (45, 45, 0), "stages[2].pose_deg"),
    ],
)
def test_bad_values_name_their_full_path(where, value, field):
    data = example()
    _set(data, where, value)
    assert_error(lambda: scenario_from_dict(data), field, value)


def test_base_needs_exactly_one_kind():
    data = example()
    data["stages"][2]["base"]["oscillation"] = data["stages"][1]["base"]["oscillation"]
    assert_error(lambda: scenario_from_dict(data), "stages[2].base")


@pytest.mark.parametrize(
    "content", [b"name: [unclosed\n  - x: y\n", b"\xff\xfe\x00junk", b"- a\n- b\n", b""]
)
def test_file_that_is_not_a_yaml_mapping_is_named(tmp_path, content):
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    assert_error(lambda: load_scenario(path), str(path))


def test_misspelt_field_is_reported_as_unknown_not_missing():
    data = example()
    osc = data["stages"][1]["base"]["oscillation"]
    osc["frequncy"] = osc.pop("frequency")
    error = assert_error(
        lambda: scenario_from_dict(data), "stages[1].base.oscillation.frequncy", 2.0
    )
    assert "unknown" in error.reason


def test_the_file_structure_is_a_schema():
    # the keys the loader takes are the JSON Schema's an editor can use
    from cosim.scenario_schema import JSON_SCHEMA

    stage = JSON_SCHEMA["$defs"]["StageFields"]
    assert set(stage["properties"]) == {
        "name",
        "duration",
        "pose_deg",
        "payload_mass",
        "payload_com",
        "base",
        "weighing",
    }
    assert set(stage["required"]) == {"name", "duration", "pose_deg"}
    assert stage["additionalProperties"] is False
    assert set(JSON_SCHEMA["required"]) == {"name", "stages"}

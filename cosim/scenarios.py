"""The paper's experiments as scenarios: series A, B and C.

:func:`series_a`, :func:`series_b` and :func:`series_c` build the paper's runs
(section IV) for any pose and masses; :data:`PAPER_SERIES` holds all six as
the paper ran them. User scenarios come from :mod:`cosim.scenario_file`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from types import MappingProxyType

from .scenario import BaseOscillation, Scenario, Stage
from .scenario_fields import number, numbers, renamed


def _pos(pose: tuple) -> str:
    return "POS(" + ", ".join(f"{a:g}" for a in pose) + ")"


def _hover(label, pose, loads, stage_duration, rate, notes, weighing=False):
    # loads: (field named on error, mass [kg]); a stage is named by its mass
    with renamed(names={"duration": "stage_duration"}):
        stages = [Stage("no load", stage_duration, pose, weighing=weighing)]
        for field, m in loads:
            with renamed(names={"payload_mass": field}):
                stage = Stage(f"{m * 1000:g} g", stage_duration, pose, m)
                stages.append(replace(stage, weighing=weighing))
        name = f"series {label} {_pos(pose)}"
        return Scenario(name, tuple(stages), rate=rate, notes=notes)


def series_a(
    pose=(0, 90),
    masses=(0.138, 0.273, 0.360),
    stage_duration=10.0,
    rate=50.0,
    weighing=False,
) -> Scenario:
    """The paper's series A: an empty gripper, then each object in turn, hover.

    Stages ``no load``, then one per object (named by its mass, ``138 g``)
    whose payload is that object alone, as Table I reports each object.

    Args:
        pose: Joint angles held throughout [°], the paper's POS(joint1, joint2).
        masses: The objects' masses [kg], each finite and ≥ 0.
        stage_duration: Length of each stage [s].
        rate: Servo read rate [Hz].
        weighing: Run the active weighing manoeuvre in every stage, after
            each grasp once the arm has settled (``Stage.weighing``).
    """
    pose, masses = numbers(pose, "pose"), numbers(masses, "masses")
    notes = "Paper IV.A: empty, then loaded with objects of increasing weight."
    loads = [(f"masses[{i}]", m) for i, m in enumerate(masses)]
    return _hover("A", pose, loads, stage_duration, rate, notes, weighing)


def series_b(
    direction="horizontal",
    pose=(45, 45),
    mass=0.273,
    amplitude=0.05,
    frequencies=(0.5, 2.0),
    stage_duration=10.0,
    rate=50.0,
) -> Scenario:
    """The paper's series B: a held payload while the UAV oscillates.

    Stages ``settle`` (hover while the paper's running average of 20 samples
    settles), then one oscillation per frequency (``0.5 Hz``, ``2 Hz``),
    payload held throughout.
    The paper's "10 cm" oscillation is read as a 10 cm stroke, ± 5 cm about
    the hover point: ``amplitude`` 0.05 m.

    Args:
        direction: ``"horizontal"`` (world x, in the arm's plane),
            ``"vertical"`` (world z) or a 3-vector.
        pose: Joint angles held throughout [°].
        mass: Payload [kg], ≥ 0.
        amplitude: Half the stroke [m], > 0.
        frequencies: Oscillation frequency of each moving stage [Hz], > 0.
        stage_duration: Length of each stage [s].
        rate: Servo read rate [Hz].
    """
    pose, mass = numbers(pose, "pose"), number(mass, "mass")
    frequencies = numbers(frequencies, "frequencies")
    names = {"duration": "stage_duration", "payload_mass": "mass"}
    names.update({"base.amplitude": "amplitude", "base.direction": "direction"})
    with renamed(names=names):
        stages = [Stage("settle", stage_duration, pose, mass)]
        for i, f in enumerate(frequencies):
            with renamed(names={"base.frequency": f"frequencies[{i}]"}):
                base = BaseOscillation(direction, amplitude, f)
            stages.append(Stage(f"{f:g} Hz", stage_duration, pose, mass, base=base))
        label = direction if isinstance(direction, str) else _pos(base.direction)[3:]
        notes = "Paper IV.B: settle, then one oscillation per frequency, payload held."
        name = f"series B {label} {_pos(pose)}"
        return Scenario(name, tuple(stages), rate=rate, notes=notes)


def series_c(pose=(45, 45), mass=0.0363, stage_duration=15.0, rate=50.0) -> Scenario:
    """The paper's series C, a low mass: ``no load`` then ``36.3 g``, hover.

    Args:
        pose: Joint angles held throughout [°].
        mass: Payload of the second stage [kg], ≥ 0.
        stage_duration: Length of each stage [s].
        rate: Servo read rate [Hz].
    """
    pose, mass = numbers(pose, "pose"), number(mass, "mass")
    notes = "Paper IV.C: a low-mass payload, at rest."
    return _hover("C", pose, [("mass", mass)], stage_duration, rate, notes)


def paper_series(
    rate: float = 50.0,
    *,
    stage_a: float | None = None,
    stage_b: float | None = None,
    stage_c: float | None = None,
) -> dict[str, Scenario]:
    """All six of the paper's runs, by the paper's names, read at ``rate`` [Hz].

    Args:
        rate: Servo read rate [Hz].
        stage_a, stage_b, stage_c: Length of each stage of series A, B and C
            [s]; None: each series' own default (the paper's).
    """

    def args(stage):
        return {"rate": rate} | ({} if stage is None else {"stage_duration": stage})

    a, b, c = args(stage_a), args(stage_b), args(stage_c)
    return {
        "A0-90": series_a((0, 90), **a),
        "A45-45": series_a((45, 45), **a),
        "A90-0": series_a((90, 0), **a),
        "B-horizontal": series_b("horizontal", **b),
        "B-vertical": series_b("vertical", **b),
        "C": series_c(**c),
    }


#: The paper's runs at 50 Hz (read-only): A0-90, A45-45, A90-0, B-…, C.
PAPER_SERIES: Mapping[str, Scenario] = MappingProxyType(paper_series())

"""User scenarios as YAML files: :func:`load_scenario`, :func:`save_scenario`.

A scenario file looks like this:

.. code-block:: yaml

    name: my run
    rate: 50          # Hz, optional (50)
    settle: 2.0       # s, optional (2.0)
    start_pose_deg: [0, 0]   # °, optional (hanging straight down)
    notes: free text  # optional
    stages:
      - name: empty
        duration: 5     # s
        pose_deg: [45, 45]
        payload_mass: 0.0                 # kg, optional (0)
      - name: shaking
        duration: 10
        pose_deg: [45, 45]
        payload_mass: 0.273
        payload_com: [0, 0, -0.01]        # m, tool frame, optional (0, 0, 0)
        base: {oscillation: {direction: vertical, amplitude: 0.05, frequency: 2.0}}
      - name: tilted
        duration: 5
        pose_deg: [45, 45]
        base: {tilt: {roll: 0.0, pitch: 0.1}}   # rad
      - name: weighed
        duration: 6
        pose_deg: [45, 45]
        payload_mass: 0.138
        weighing: true    # the active weighing manoeuvre, optional (false)

A stage without ``base`` hovers; ``base`` holds exactly one of ``oscillation``
(``direction``, ``amplitude`` [m], ``frequency`` [Hz] required; ``roll``,
``pitch`` [rad] optional) or ``tilt`` (``roll``, ``pitch`` [rad], optional).
``direction`` is ``horizontal``, ``vertical`` or a 3-vector. Every problem is
a :class:`ScenarioError` whose ``field`` is the full path of the culprit
(``stages[1].base.oscillation.frequency``). The keys are checked against a
schema (:mod:`cosim.scenario_schema`, pydantic; ``JSON_SCHEMA`` there for
editors), the values by the scenario's dataclasses.

An optional top-level ``uav`` section couples a UAV co-simulation FMU
(format: :mod:`cosim.fmu.uav_coupling`; its ``fmu`` path is relative to
the scenario file); its stages then have no ``base``.

Joint-limit checks need the arm, so the simulator calls
:meth:`Scenario.check_limits` before anything is simulated; the loader checks
only the scenario itself.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, replace
from numbers import Real
from pathlib import Path

import yaml

from dynamics.atomic_file import atomic_write

from .exceptions import ScenarioError
from .scenario import DIRECTIONS, BaseOscillation, BaseTilt, Scenario, Stage
from .scenario_fields import renamed
from .scenario_fields import text as as_text
from .scenario_schema import (
    OscillationFields,
    StageFields,
    TiltFields,
    check_structure,
)

# the keys each mapping takes (the schema's, in the file's order)
_STAGE = tuple(StageFields.model_fields)
_TILT = tuple(TiltFields.model_fields)
_OSCILLATION = tuple(OscillationFields.model_fields)


def _fields(data: Mapping, path: str) -> dict:
    # the keys are the schema's (check_structure); the texts are converted
    # here, the numbers by the dataclasses (their field names, prefixed)
    prefix = f"{path}." if path else ""
    return {
        k: _CONVERT[k](v, prefix + k) if k in _CONVERT else v for k, v in data.items()
    }


def _base(data: object, path: str) -> BaseOscillation | BaseTilt | None:
    if data is None:
        return None
    ((kind, spec),) = data.items()  # exactly one (check_structure)
    path = f"{path}.{kind}"
    if kind == "tilt":
        kw = _fields(spec, path)
        with renamed(f"{path}.", {f"base.{k}": k for k in _TILT}):
            return BaseTilt(**kw)
    kw = _fields(spec, path)
    # the dataclass says "base.amplitude"; here it lives under base.oscillation
    with renamed(f"{path}.", {f"base.{k}": k for k in _OSCILLATION}):
        return BaseOscillation(**kw)


def _stage(data: object, path: str) -> Stage:
    kw = _fields(data, path)
    kw["base"] = _base(kw.get("base"), f"{path}.base")
    with renamed(f"{path}."):
        return Stage(**kw)


# the numbers are checked by the dataclasses themselves (their field names,
# prefixed with the path); only the texts here
_CONVERT = dict.fromkeys(["name", "notes"], as_text)


def scenario_from_dict(data: object) -> Scenario:
    """A :class:`Scenario` from the mapping of the module's YAML format.

    Durations [s], angles [°], masses [kg], lengths [m], rates [Hz], tilts [rad].
    Raises :class:`ScenarioError` naming the full path of the bad field.
    """
    check_structure(data)
    kw = _fields(data, "")
    raw = kw.pop("stages")
    stages = tuple(_stage(s, f"stages[{i}]") for i, s in enumerate(raw))
    if kw.get("uav") is not None:
        from .fmu.uav_coupling import UavCoupling  # FMU tools only when used

        kw["uav"] = UavCoupling.from_dict(kw["uav"])
    return Scenario(stages=stages, **kw)


def _plain(x: object) -> object:
    # yaml.safe_dump takes plain types only: no tuples, no numpy scalars
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, bool):  # a Real too, but a flag
        return x
    return float(x) if isinstance(x, Real) else x


def scenario_to_dict(scenario: Scenario) -> dict:
    """The mapping of the YAML format for ``scenario`` (units as in the format).

    Named directions are written by name; a custom direction is written as
    its unit vector, which may come back one ulp off once re-normalised.
    """
    out = {"name": scenario.name, "rate": scenario.rate, "settle": scenario.settle}
    if scenario.start_pose_deg is not None:
        out["start_pose_deg"] = scenario.start_pose_deg
    if scenario.notes:
        out["notes"] = scenario.notes
    out["stages"] = []
    for stage in scenario.stages:
        item = {k: getattr(stage, k) for k in _STAGE if k not in ("base", "weighing")}
        if stage.weighing:
            item["weighing"] = True
        if stage.base is not None:
            base = asdict(stage.base)
            if isinstance(stage.base, BaseTilt):
                item["base"] = {"tilt": base}
            else:
                named = [k for k, v in DIRECTIONS.items() if v == base["direction"]]
                base["direction"] = named[0] if named else base["direction"]
                item["base"] = {"oscillation": base}
        out["stages"].append(item)
    if scenario.uav is not None:
        out["uav"] = scenario.uav.to_dict()
    return _plain(out)


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    """Write ``scenario`` to the YAML file ``path`` [units of the format]."""
    text = yaml.safe_dump(
        scenario_to_dict(scenario),
        sort_keys=False,
        allow_unicode=True,
        default_flow_style=None,
    )
    with atomic_write(path) as f:
        f.write(text)


def load_scenario(path: str | Path) -> Scenario:
    """Read a :class:`Scenario` from the YAML file ``path`` (format: module doc).

    A file that is not YAML, or whose top is not a mapping, is a
    :class:`ScenarioError` naming the file; a missing file is an ``OSError``.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), str(exc).splitlines()[0], "is not YAML") from exc
    if not isinstance(data, Mapping):
        raise ScenarioError(str(path), data, "must hold a YAML mapping (a scenario)")
    scenario = scenario_from_dict(data)
    if scenario.uav is not None:  # its FMU's path is the file's, not the caller's
        scenario = replace(scenario, uav=scenario.uav.resolved(path.parent))
    return scenario

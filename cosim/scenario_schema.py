"""The scenario file's structure as a schema: :func:`check_structure`.

pydantic models say which keys each mapping of the YAML format takes, which
it needs, and that a ``base`` holds exactly one of ``oscillation`` and
``tilt``; the values themselves (numbers, angles, directions) are checked by
the scenario's dataclasses, which know their units and ranges. A structural
problem becomes one :class:`ScenarioError` naming the culprit's full path
(``stages[1].base.oscillation.frequncy``), an unknown key before a missing
one (a misspelt field is a missing one too, and the typo is the news).
:data:`JSON_SCHEMA` is the same structure as JSON Schema, for editors.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from .exceptions import ScenarioError


class _Mapping(BaseModel):
    model_config = ConfigDict(extra="forbid")


class OscillationFields(_Mapping):
    direction: Any
    amplitude: Any
    frequency: Any
    roll: Any = None
    pitch: Any = None


class TiltFields(_Mapping):
    roll: Any = None
    pitch: Any = None


class BaseFields(_Mapping):
    oscillation: OscillationFields | None = None
    tilt: TiltFields | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> BaseFields:
        if len(self.model_fields_set) != 1:
            raise ValueError("needs exactly one of oscillation, tilt")
        return self


class StageFields(_Mapping):
    name: Any
    duration: Any
    pose_deg: Any
    payload_mass: Any = None
    payload_com: Any = None
    base: BaseFields | None = None
    weighing: Any = None


class ScenarioFields(_Mapping):
    name: Any
    stages: list[StageFields]
    rate: Any = None
    settle: Any = None
    start_pose_deg: Any = None
    notes: Any = None
    uav: Any = None


#: The file's structure as JSON Schema (the values' types are the
#: dataclasses' to check).
JSON_SCHEMA = ScenarioFields.model_json_schema()


def _path(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def _model_at(loc: tuple) -> type[BaseModel]:
    """The model of the mapping that ``loc`` (a key's path) sits in."""
    model: type[BaseModel] = ScenarioFields
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        annotation = model.model_fields[part].annotation
        inner = getattr(annotation, "__args__", (annotation,))
        model = next(
            a for a in inner if isinstance(a, type) and issubclass(a, BaseModel)
        )
    return model


def check_structure(data: object) -> None:
    """Check the keys of a scenario file's mapping (module doc).

    Raises:
        ScenarioError: The first unknown key, else the first other problem:
            a missing required key, a mapping that is none, ``stages`` not a
            non-empty list, a ``base`` without exactly one kind.
    """
    if not isinstance(data, dict):
        raise ScenarioError("scenario", data, "must be a mapping")
    try:
        ScenarioFields.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
        unknown = [e for e in errors if e["type"] == "extra_forbidden"]
        error = (unknown or errors)[0]
        loc, kind = tuple(error["loc"]), error["type"]
        path = _path(loc)
        if kind == "extra_forbidden":
            known = ", ".join(_model_at(loc).model_fields)
            raise ScenarioError(
                path, error["input"], f"unknown field ({known})"
            ) from None
        if kind == "missing":
            raise ScenarioError(path, None, "missing required field") from None
        if loc == ("stages",):
            reason = "must be a non-empty list of stages"
            raise ScenarioError(path, error["input"], reason) from None
        if kind == "value_error":
            reason = str(error["ctx"]["error"])
            raise ScenarioError(path, error["input"], reason) from None
        raise ScenarioError(path, error["input"], "must be a mapping") from None
    if not data["stages"]:
        raise ScenarioError(
            "stages", data["stages"], "must be a non-empty list of stages"
        )

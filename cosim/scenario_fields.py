"""Checked conversion of scenario fields, naming the field's full path on error."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from numbers import Real

from .exceptions import ScenarioError


@contextmanager
def renamed(prefix: str = "", names: Mapping[str, str] | None = None) -> Iterator:
    """Re-raise a ScenarioError with ``prefix`` and a field renamed by ``names``.

    The dataclasses name fields as they know them; callers know the full path.
    A name renames its elements too (``base.direction[1]``).
    """
    try:
        yield
    except ScenarioError as exc:
        field = exc.field
        for old, new in (names or {}).items():
            if field == old or field.startswith(old + "["):
                field = new + field[len(old) :]
                break
        raise ScenarioError(prefix + field, exc.value, exc.reason) from exc


def number(value: object, path: str) -> float:
    """A finite real number, or a ScenarioError naming ``path``."""
    # bool is an int to Python, but `yes` in YAML is never meant as 1
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ScenarioError(path, value, "must be a number")
    if not math.isfinite(value):
        raise ScenarioError(path, value, "must be finite")
    return float(value)


def numbers(value: object, path: str, length: int | None = None) -> tuple:
    """A tuple of finite numbers (``length`` of them if given)."""
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__"):
        raise ScenarioError(path, value, "must be a list of numbers")
    if len(value) == 0 or (length is not None and len(value) != length):
        raise ScenarioError(path, value, f"must hold {length or 'at least 1'} numbers")
    return tuple(number(x, f"{path}[{k}]") for k, x in enumerate(value))


def text(value: object, path: str) -> str:
    """A string, or a ScenarioError naming ``path``."""
    if not isinstance(value, str):
        raise ScenarioError(path, value, "must be a string")
    return value

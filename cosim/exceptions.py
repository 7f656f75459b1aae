"""Exceptions raised by :mod:`cosim`."""

from __future__ import annotations


class CosimError(Exception):
    """Base class of every error raised by :mod:`cosim`."""


class ScenarioError(CosimError, ValueError):
    """A scenario (or servo model) field has a value that cannot be simulated.

    Attributes:
        field: The field's name (``"stages[2].payload_mass"``).
        value: The offending value.
        reason: What is wrong with it.
    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field}: {reason} (got {value!r})")

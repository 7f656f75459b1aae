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


class FmuError(CosimError):
    """Base class of the FMU side's errors (:mod:`cosim.fmu`)."""


class FmuExportError(FmuError, ValueError):
    """An FMU cannot be exported: what and why are in the message.

    Raised before anything is written to the output path.
    """


class CompilerNotFound(FmuError):
    """No C compiler to build an FMU's binary with.

    Attributes:
        tried: The compiler commands looked for.
    """

    def __init__(self, tried: tuple[str, ...]) -> None:
        self.tried = tuple(tried)
        super().__init__(
            "no C compiler found (tried " + ", ".join(self.tried) + "; set CC, or "
            "install one, e.g. apt-get install gcc)"
        )

"""Exceptions raised by :mod:`estimator`.

Every error derives from :class:`EstimatorError`; errors about the caller's
data also derive from :class:`ValueError`.
"""

from __future__ import annotations


class EstimatorError(Exception):
    """Base class of every error raised by :mod:`estimator`."""


class BadSample(EstimatorError, ValueError):
    """A sample of a recording cannot be used.

    Attributes:
        index: The sample's index in the recording.
        field: The field that is wrong (``"t"``, ``"q"``, ``"tau"``, ...).
        value: The offending value.
        reason: What is wrong with it.
    """

    def __init__(self, index: int, field: str, value: object, reason: str) -> None:
        self.index = int(index)
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"sample {self.index}, {field}: {reason} (got {value!r})")


class BadShape(EstimatorError, ValueError):
    """A field of a recording has the wrong shape.

    Attributes:
        field: The field's name.
        shape: Its shape.
        expected: What was expected, in words.
    """

    def __init__(self, field: str, shape: tuple, expected: str) -> None:
        self.field = field
        self.shape = tuple(shape)
        self.expected = expected
        super().__init__(f"{field}: shape {self.shape}, expected {expected}")


class NotEnoughData(EstimatorError, ValueError):
    """Too few usable samples to estimate anything.

    Attributes:
        needed: How many samples are needed.
        got: How many usable samples there were.
        detail: Why (e.g. how many were dropped).
    """

    def __init__(self, needed: int, got: int, detail: str = "") -> None:
        self.needed = needed
        self.got = got
        self.detail = detail
        extra = f": {detail}" if detail else ""
        super().__init__(f"need at least {needed} usable samples, got {got}{extra}")


class RecordingFileError(EstimatorError, ValueError):
    """A file cannot be read as a :class:`~estimator.Recording`.

    Attributes:
        path: The file.
        reason: What is wrong with it, in words.
    """

    def __init__(self, path, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class LogError(EstimatorError, ValueError):
    """A servo log cannot be read as a :class:`~estimator.Recording`.

    Attributes:
        path: The file.
        column: The column (or field, or ``"file"``) that is wrong.
        reason: What is wrong, in words (with the sample where one is).
    """

    def __init__(self, path, column, reason: str) -> None:
        self.path = str(path)
        self.column = column
        self.reason = reason
        super().__init__(f"{self.path}: {column}: {reason}")


class ArmMismatch(EstimatorError, ValueError):
    """A recording of one arm handed to an estimator of another (both named)."""


class Undetermined(EstimatorError, ValueError):
    """The data fix no physical value of a quantity a fit asked for.

    Attributes:
        quantity: What was fitted (``"load_friction"``, ...).
        value: The value the fit came to.
        reason: Why it is refused, and what to do instead.
    """

    def __init__(self, quantity: str, value: float, reason: str) -> None:
        self.quantity = quantity
        self.value = value
        self.reason = reason
        super().__init__(f"{quantity} fitted as {value:.3g}: {reason}")

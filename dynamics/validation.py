"""Argument checks shared by the dynamics API.

They turn whatever the caller passed into a float64 array of the expected
shape, or raise :class:`~dynamics.exceptions.InvalidInput` naming the argument.
They sit on the hot path of every torque call, so they do as little as they can.
"""

from __future__ import annotations

import math

import numpy as np

from .exceptions import InvalidInput

_FLOAT = np.dtype(np.float64)


def as_vector(name: str, value: object, size: int) -> np.ndarray:
    """Return ``value`` as a finite float64 vector of length ``size``.

    Args:
        name: The argument's name, used in the error.
        value: Anything :func:`numpy.asarray` accepts.
        size: The required length.

    Raises:
        InvalidInput: Wrong shape, not numeric, or a NaN/inf entry.
    """
    if type(value) is np.ndarray and value.dtype == _FLOAT and value.shape == (size,):
        # fast path: x·x is finite exactly when every entry is (barring
        # overflow beyond 1e154, which the full check below then settles)
        if math.isfinite(value @ value) or np.isfinite(value).all():
            return value
        raise InvalidInput(name, value, "holds NaN or inf")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(name, value, "is not numeric") from exc
    if arr.shape != (size,):
        if arr.size == size and arr.ndim <= 2 and 1 in arr.shape:
            arr = arr.reshape(size)
        else:
            raise InvalidInput(
                name, value, f"must have shape ({size},), has {arr.shape}"
            )
    if not np.isfinite(arr).all():
        raise InvalidInput(name, value, "holds NaN or inf")
    return arr


def as_scalar(name: str, value: object, *, minimum: float | None = None) -> float:
    """Return ``value`` as a finite float, optionally at least ``minimum``.

    Raises:
        InvalidInput: Not a real number (text such as ``"0.2"`` included: a
            number read from a file or a command line must be converted
            where it is read), NaN/inf, or below ``minimum``.
    """
    if isinstance(value, str | bytes):
        raise InvalidInput(name, value, "is text, not a number")
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InvalidInput(name, value, "is not a real number") from exc
    if not np.isfinite(x):
        raise InvalidInput(name, value, "is NaN or inf")
    if minimum is not None and x < minimum:
        raise InvalidInput(name, value, f"must be >= {minimum}")
    return x


def frozen(arr: np.ndarray) -> np.ndarray:
    """Mark ``arr`` read-only (it is shared by a frozen value) and return it."""
    arr.flags.writeable = False
    return arr

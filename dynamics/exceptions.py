"""Exceptions raised by :mod:`dynamics`.

Every error derives from :class:`DynamicsError`. Errors about a caller's
values also derive from :class:`ValueError`, so ``except ValueError`` keeps
working for code that does not know skyscale. Each subclass carries the data
that explains it as attributes.
"""

from __future__ import annotations

from collections.abc import Sequence


class DynamicsError(Exception):
    """Base class of every error raised by :mod:`dynamics`."""


class URDFError(DynamicsError):
    """A URDF file cannot be read or does not describe a usable arm.

    Attributes:
        path: The file (or ``"<string>"``) that was being read.
        reason: What is wrong with it.
    """

    def __init__(self, path: str, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class FrameNotFound(URDFError):
    """A frame (link) named by the caller is not in the URDF.

    Attributes:
        frame: The missing frame's name.
        role: What the frame was asked for (``"mount"``, ``"tool"``).
        available: The link names the file does have.
    """

    def __init__(
        self, path: str, frame: str, role: str, available: Sequence[str]
    ) -> None:
        self.frame = frame
        self.role = role
        self.available = tuple(available)
        shown = ", ".join(sorted(self.available)[:12])
        more = "" if len(self.available) <= 12 else ", ..."
        super().__init__(
            path,
            f"{role} frame {frame!r} is not a link of this URDF (links: {shown}{more})",
        )


class NotSerialChain(URDFError):
    """The links below the mount are not one serial chain ending at the tool.

    Attributes:
        joints: The joints that break the chain.
    """

    def __init__(self, path: str, reason: str, joints: Sequence[str] = ()) -> None:
        self.joints = tuple(joints)
        super().__init__(path, reason)


class InvalidInput(DynamicsError, ValueError):
    """An argument has the wrong shape, a non-finite entry or a bad value.

    Attributes:
        argument: The argument's name (``"q"``, ``"base.orientation_xyzw"``).
        value: The offending value, as given.
        reason: What is wrong with it.
    """

    def __init__(self, argument: str, value: object, reason: str) -> None:
        self.argument = argument
        self.value = value
        self.reason = reason
        super().__init__(f"{argument}: {reason} (got {value!r})")


class ServoRangeError(DynamicsError, ValueError):
    """A raw servo value lies outside the register's range.

    Attributes:
        servo: The servo model's name (``"MX-28"``).
        quantity: What the value is (``"position ticks"``, ``"Present Load"``).
        value: The offending value.
        lower: Smallest valid value.
        upper: Largest valid value.
    """

    def __init__(
        self, servo: str, quantity: str, value: object, lower: float, upper: float
    ) -> None:
        self.servo = servo
        self.quantity = quantity
        self.value = value
        self.lower = lower
        self.upper = upper
        super().__init__(f"{servo}: {quantity} {value!r} is outside [{lower}, {upper}]")

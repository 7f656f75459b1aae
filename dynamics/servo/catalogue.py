"""Every Dynamixel model skyscale knows, by name: :data:`SERVOS`, :func:`servo_spec`.

One module per family holds the figures and their sources
(:mod:`~dynamics.servo.ax`, :mod:`~dynamics.servo.mx`,
:mod:`~dynamics.servo.x_series`). Names are matched without regard to case,
spaces, dashes and brackets (``mx-106 2.0``, ``MX106(2.0)``). ``MX-64`` and
``MX-106`` alone are the firmware 2.0 (protocol 2.0, Present Current) that
ROBOTIS ships them with; ``MX-64(1.0)`` and ``MX-106(1.0)`` the protocol 1.0
firmware (Present Load).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from types import MappingProxyType

from dynamics.exceptions import InvalidInput

from .ax import AX18A
from .mx import MX28, MX64, MX64_2, MX106, MX106_2
from .spec import ServoSpec
from .x_series import XL330, XM430

#: Model name → :class:`ServoSpec`.
SERVOS: Mapping[str, ServoSpec] = MappingProxyType(
    {s.name: s for s in (MX28, AX18A, MX64, MX106, MX64_2, MX106_2, XL330, XM430)}
)


def _key(name: str) -> str:
    return re.sub(r"[\s\-_()]", "", name).lower()


_BY_KEY = {_key(name): spec for name, spec in SERVOS.items()}
_BY_KEY.update({_key("XL330-M288-T"): XL330, _key("XL330"): XL330})
_BY_KEY.update({_key("XM430"): XM430})
_BY_KEY.update({_key("MX-64"): MX64_2, _key("MX-106"): MX106_2})


def servo_spec(name: str | ServoSpec) -> ServoSpec:
    """The :class:`ServoSpec` of a model name (a spec is returned as it is).

    Raises:
        InvalidInput: An unknown name, with the known ones.
    """
    if isinstance(name, ServoSpec):
        return name
    if not isinstance(name, str):
        raise InvalidInput("servo", name, "must be a model name or a ServoSpec")
    spec = _BY_KEY.get(_key(name))
    if spec is None:
        raise InvalidInput("servo", name, f"unknown; known: {', '.join(SERVOS)}")
    return spec


def servo_specs(names) -> list[ServoSpec]:
    """:func:`servo_spec` of each of ``names`` (names or specs)."""
    if isinstance(names, str | ServoSpec):
        names = [names]
    return [servo_spec(n) for n in names]

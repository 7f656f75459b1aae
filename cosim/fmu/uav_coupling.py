"""How a UAV co-simulation FMU couples to the arm: :class:`UavCoupling`.

A scenario's ``uav:`` section (YAML)::

    uav:
      fmu: uav.fmu                 # relative to the scenario file
      step: 0.002                  # coupling step [s], a multiple of 2 ms
      inertia_filter: 0.01         # [s], default 5 steps (cosim.fmu.master)
      motion:                      # the mount's motion from the FMU's outputs
        position: [x, y, z]        # [m], world
        quat: [qx, qy, qz, qw]     # optional: hover (identity) without
      inputs:                      # the arm's action on the FMU, optional
        wrench: [fx, fy, fz, mx, my, mz]   # [N], [N·m], mount frame
        payload_mass: [m]          # [kg], the arm's true payload
        payload_com: [cx, cy, cz]  # [m], mount frame
      constants: {sp_x: 0.0}       # input name → value
      tables: {sp_z: [[0, 1.0], [5, 1.2]]}   # input name → (t [s], value) rows
      parameters: {mass: 1.5}      # set before initialisation

Motion keys: ``position`` (3, world [m]), ``velocity`` (3, world [m/s]),
``acceleration`` (3, world, gravity excluded [m/s²]), ``quat`` (4, x y z w,
mount → world), ``omega`` (3, mount frame [rad/s]), ``domega`` (3, mount
frame [rad/s²]). What the FMU does not give is differentiated, once per
coupling step h, with second-order backward differences (only past and
present samples, so no look-ahead and no delay to first order)::

    v̂_k = (3 p_k − 4 p_{k−1} + p_{k−2}) / (2h)          = v(t_k) − h²/3 · p'''(t_k)
    â_k = (2 p_k − 5 p_{k−1} + 4 p_{k−2} − p_{k−3}) / h² = a(t_k) − 11h²/12 · p''''(t_k)

(plus O(h³)). The acceleration comes from ``acceleration`` if given, else
from ``velocity`` by the first formula, else from ``position`` by the second;
``omega`` likewise from ``quat`` (ω = 2 Im(q̄ ⊗ q̇), q̇ by the first formula),
``domega`` from ``omega``. Before enough samples exist, the first sample is
taken as held since −∞ (the UAV at rest): the derivatives start at zero.

Times in ``tables`` are the scenario's (0 = the first recorded read; the
settling runs from −settle); a table is held piecewise constant: the value
of the last row at or before t, the first row's before it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from types import MappingProxyType

import numpy as np

from dynamics.base_motion import quaternion_xyzw_to_matrix

from ..exceptions import ScenarioError
from ..scenario_fields import number

#: Motion keys → how many FMU outputs each takes.
MOTION_SIZES = MappingProxyType(
    {
        "position": 3,
        "velocity": 3,
        "acceleration": 3,
        "quat": 4,
        "omega": 3,
        "domega": 3,
    }
)
#: Input keys → how many FMU inputs each takes.
INPUT_SIZES = MappingProxyType({"wrench": 6, "payload_mass": 1, "payload_com": 3})
#: The arm simulation's step [s]: the coupling step is a multiple of it.
ARM_STEP = 0.002


def _names(value: object, path: str, size: int) -> tuple[str, ...]:
    if isinstance(value, str) and size == 1:
        value = [value]
    if (
        isinstance(value, (str, bytes, Mapping))
        or not hasattr(value, "__len__")
        or not all(isinstance(n, str) and n for n in value)
    ):
        raise ScenarioError(path, value, "must be a list of FMU variable names")
    if len(value) != size:
        raise ScenarioError(path, value, f"must name {size} variables")
    return tuple(value)


def _name_map(value: object, path: str, sizes: Mapping[str, int]) -> Mapping:
    if value is None:
        value = {}
    if not isinstance(value, Mapping):
        raise ScenarioError(path, value, "must be a mapping")
    out = {}
    for key, names in value.items():
        if key not in sizes:
            raise ScenarioError(
                f"{path}.{key}", names, f"unknown key ({', '.join(sizes)})"
            )
        out[key] = _names(names, f"{path}.{key}", sizes[key])
    return MappingProxyType(out)


def _values(value: object, path: str) -> Mapping:
    if value is None:
        value = {}
    if not isinstance(value, Mapping):
        raise ScenarioError(path, value, "must be a mapping of name → number")
    for name in value:
        if not isinstance(name, str) or not name:
            raise ScenarioError(path, name, "keys must be FMU variable names")
    return MappingProxyType({k: number(v, f"{path}.{k}") for k, v in value.items()})


def _table(rows: object, path: str) -> tuple[tuple[float, float], ...]:
    if isinstance(rows, (str, bytes, Mapping)) or not hasattr(rows, "__len__"):
        raise ScenarioError(path, rows, "must be a list of [t, value] rows")
    if len(rows) == 0:
        raise ScenarioError(path, rows, "needs at least one [t, value] row")
    out = []
    for k, row in enumerate(rows):
        if isinstance(row, (str, bytes, Mapping)) or len(row) != 2:
            raise ScenarioError(f"{path}[{k}]", row, "must be a [t, value] row")
        out.append(
            (number(row[0], f"{path}[{k}][0]"), number(row[1], f"{path}[{k}][1]"))
        )
    times = [r[0] for r in out]
    if any(b <= a for a, b in pairwise(times)):
        raise ScenarioError(path, rows, "times must increase strictly")
    return tuple(out)


@dataclass(frozen=True)
class UavCoupling:
    """The ``uav:`` section of a scenario (format and methods: module doc).

    Args:
        fmu: Path of the UAV's co-simulation FMU (FMI 2.0 or 3.0).
        motion: Motion key → the FMU's output names (at least ``position``,
            ``velocity`` or ``acceleration``, or none of them for a UAV that
            only turns).
        inputs: Input key → the FMU's input names (``wrench``: force [N]
            and torque [N·m] of the arm on the UAV at the mount, mount frame;
            ``payload_mass`` [kg]; ``payload_com`` [m], mount frame).
        constants: Input name → value, set every step.
        tables: Input name → ``(t [s], value)`` rows, held piecewise constant.
        parameters: Name → value, set before the FMU's initialisation.
        step: Coupling step [s]: a multiple of the arm's 2 ms step. Keep
            the default with a UAV that reacts to the arm: coupled to
            skyscale's UAV FMU at 10 ms the loop oscillates at the read
            rate, and with the estimate fed forward the UAV flipped
            (``benchmarks/bench_closed_loop.py --step 0.01``).
        inertia_filter: Time constant [s] of the first-order filter on the
            UAV's acceleration that enters the arm's wrench (the master's
            doc says why); None: five coupling steps; 0: none (explicit,
            unstable when the arm is heavy against the UAV).

    Raises:
        ScenarioError: Naming the field (``uav.motion.quat``) and value.
    """

    fmu: str
    motion: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    inputs: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    constants: Mapping[str, float] = field(default_factory=dict)
    tables: Mapping[str, tuple[tuple[float, float], ...]] = field(default_factory=dict)
    parameters: Mapping[str, float] = field(default_factory=dict)
    step: float = ARM_STEP
    inertia_filter: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.fmu, (str, Path)) or not str(self.fmu):
            raise ScenarioError("uav.fmu", self.fmu, "must be the path of an FMU")
        set_ = object.__setattr__
        set_(self, "fmu", str(self.fmu))
        set_(self, "motion", _name_map(self.motion, "uav.motion", MOTION_SIZES))
        set_(self, "inputs", _name_map(self.inputs, "uav.inputs", INPUT_SIZES))
        set_(self, "constants", _values(self.constants, "uav.constants"))
        set_(self, "parameters", _values(self.parameters, "uav.parameters"))
        tables = self.tables if self.tables is not None else {}
        if not isinstance(tables, Mapping):
            raise ScenarioError("uav.tables", tables, "must be a mapping")
        set_(
            self,
            "tables",
            MappingProxyType(
                {k: _table(v, f"uav.tables.{k}") for k, v in tables.items()}
            ),
        )
        step = number(self.step, "uav.step")
        ratio = step / ARM_STEP
        if step <= 0 or abs(ratio - round(ratio)) > 1e-9 * max(ratio, 1):
            raise ScenarioError(
                "uav.step", self.step, f"must be a positive multiple of {ARM_STEP} s"
            )
        set_(self, "step", step)
        tau = 5.0 * step if self.inertia_filter is None else self.inertia_filter
        tau = number(tau, "uav.inertia_filter")
        if tau < 0:
            raise ScenarioError(
                "uav.inertia_filter", self.inertia_filter, "must be ≥ 0"
            )
        set_(self, "inertia_filter", tau)
        # one input fed twice would be set in an order nobody chose
        seen: dict[str, str] = {}
        sources = [(f"inputs.{k}", n) for k, ns in self.inputs.items() for n in ns]
        sources += [("constants", n) for n in self.constants]
        sources += [("tables", n) for n in self.tables]
        for where, name in sources:
            if name in seen:
                raise ScenarioError(
                    f"uav.{where}", name, f"is already set by uav.{seen[name]}"
                )
            seen[name] = where

    def __hash__(self) -> int:
        return hash(
            (self.fmu, self.step, self.inertia_filter)
            + tuple(
                tuple(sorted(getattr(self, k).items()))
                for k in ("motion", "inputs", "constants", "tables", "parameters")
            )
        )

    @property
    def steps_per_coupling(self) -> int:
        """How many arm steps one coupling step holds."""
        return round(self.step / ARM_STEP)

    @property
    def output_names(self) -> tuple[str, ...]:
        """Every FMU output the motion reads, in :data:`MOTION_SIZES` order."""
        return tuple(n for k in MOTION_SIZES for n in self.motion.get(k, ()))

    def input_values(self, t: float) -> dict[str, float]:
        """The constant and table inputs at scenario time ``t`` [s]."""
        out = dict(self.constants)
        for name, rows in self.tables.items():
            k = max(np.searchsorted([r[0] for r in rows], t + 1e-12, "right") - 1, 0)
            out[name] = rows[k][1]
        return out

    def resolved(self, folder: str | Path) -> UavCoupling:
        """The same coupling with a relative ``fmu`` taken from ``folder``."""
        from dataclasses import replace

        path = Path(self.fmu)
        return (
            self if path.is_absolute() else replace(self, fmu=str(Path(folder) / path))
        )

    @classmethod
    def from_dict(cls, data: object) -> UavCoupling:
        """From the YAML mapping of the module doc (unknown keys are errors)."""
        if not isinstance(data, Mapping):
            raise ScenarioError("uav", data, "must be a mapping")
        known = (
            "fmu",
            "motion",
            "inputs",
            "constants",
            "tables",
            "parameters",
            "step",
            "inertia_filter",
        )
        for key, value in data.items():
            if key not in known:
                raise ScenarioError(
                    f"uav.{key}", value, f"unknown field ({', '.join(known)})"
                )
        if "fmu" not in data:
            raise ScenarioError("uav.fmu", None, "missing required field")
        return cls(**data)

    def to_dict(self) -> dict:
        """The YAML mapping (plain types)."""
        out: dict = {
            "fmu": self.fmu,
            "step": self.step,
            "inertia_filter": self.inertia_filter,
        }
        for key in ("motion", "inputs"):
            if getattr(self, key):
                out[key] = {k: list(v) for k, v in getattr(self, key).items()}
        for key in ("constants", "parameters"):
            if getattr(self, key):
                out[key] = dict(getattr(self, key))
        if self.tables:
            out["tables"] = {k: [list(r) for r in v] for k, v in self.tables.items()}
        return out


# backward-difference weights, newest sample first (module doc)
_D1 = np.array([3.0, -4.0, 1.0]) / 2.0
_D2 = np.array([2.0, -5.0, 4.0, -1.0])


def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # Hamilton product, (x, y, z, w)
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


@dataclass(frozen=True)
class MountSample:
    """The mount's motion at one coupling instant.

    Attributes:
        position: [m], world. velocity: [m/s], world.
        base: :meth:`dynamics.BaseMotion.as_vector`'s 13 numbers: quaternion
            (x, y, z, w), ω [rad/s] and α [rad/s²] in the mount frame,
            acceleration [m/s²] in the world frame, gravity excluded.
    """

    position: np.ndarray
    velocity: np.ndarray
    base: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        """R_WM (3×3)."""
        return quaternion_xyzw_to_matrix(self.base[:4])


class MountMotion:
    """Turns the FMU's outputs at each coupling step into a :class:`MountSample`.

    Call :meth:`update` once per coupling step, in order, with the outputs
    named by :attr:`UavCoupling.output_names`; ``h`` is the coupling step [s].
    """

    def __init__(self, coupling: UavCoupling) -> None:
        self.motion = coupling.motion
        self.h = coupling.step
        self._history: dict[str, deque] = {}
        # where each mapped key's values sit in the outputs, worked out once
        self._slices, k = {}, 0
        for key, size in MOTION_SIZES.items():
            if key in self.motion:
                self._slices[key] = slice(k, k + size)
                k += size

    def _diff(self, key: str, value: np.ndarray, weights: np.ndarray) -> np.ndarray:
        past = self._history.setdefault(key, deque(maxlen=4))
        if not past:  # at rest since −∞
            past.extend([value] * 4)
        past.appendleft(value)
        rows = np.array([past[j] for j in range(len(weights))])
        return weights @ rows / self.h ** (1 if len(weights) == 3 else 2)

    def update(self, outputs: np.ndarray) -> MountSample:
        """The mount's motion from one step's outputs (module doc's methods)."""
        outputs = np.asarray(outputs, dtype=float)
        values = {key: outputs[part] for key, part in self._slices.items()}
        zero = np.zeros(3)
        position = values.get("position", zero)
        if "velocity" in values:
            velocity = values["velocity"]
        elif "position" in values:
            velocity = self._diff("v", position, _D1)
        else:
            velocity = zero
        if "acceleration" in values:
            acc = values["acceleration"]
        elif "velocity" in values:
            acc = self._diff("a", velocity, _D1)
        elif "position" in values:
            acc = self._diff("a", position, _D2)
        else:
            acc = zero
        quat = values.get("quat", np.array([0.0, 0.0, 0.0, 1.0]))
        norm = math.sqrt(float(quat @ quat))
        if not (norm > 0.5 and math.isfinite(norm)):
            raise ScenarioError(
                "uav.motion.quat", quat.tolist(), "not a unit quaternion"
            )
        quat = quat / norm
        if "omega" in values:
            omega = values["omega"]
        elif "quat" in values:
            # q and −q are one attitude: keep the sign continuous for the difference
            last = self._history.get("q")
            if last and float(quat @ last[0]) < 0:
                quat = -quat
            dq = self._diff("q", quat, _D1)
            conj = np.array([-quat[0], -quat[1], -quat[2], quat[3]])
            omega = 2.0 * _quat_multiply(conj, dq)[:3]
        else:
            omega = zero
        if "domega" in values:
            domega = values["domega"]
        elif "omega" in values or "quat" in values:
            domega = self._diff("w", omega, _D1)
        else:
            domega = zero
        base = np.concatenate([quat, omega, domega, acc])
        return MountSample(position.copy(), np.array(velocity), base)

"""Servo logs (CSV, JSON) to a :class:`~estimator.Recording`: :func:`read_log`.

A log is a table of columns, one row per sample: a CSV file with a header
row, a JSON object of column arrays, or a JSON list of records (objects),
at the top or under one key (``{"entries": [...], ...}``, as the BAM
authors' XL330 logs). ``columns`` says which column holds what::

    read_log("run.json", ["XL330"],
             {"t": "timestamp", "q": "position", "v": "speed",
              "pwm": "load", "voltage": "input_volts"},
             units={"pwm": "raw"})

Fields (per joint: a column name, or a list of names, one per joint):

=========  ====================================  ===========================
field      meaning                               units (first: the default)
=========  ====================================  ===========================
t          sample time                           s, ms, us, ns
q          joint angle                           rad, deg, ticks
v          joint speed (optional)                rad/s, deg/s, rpm, raw
a          joint acceleration (optional)         rad/s2, deg/s2
load       Present Load                          fraction (ROS), raw
current    Present Current                       A, mA, raw
pwm        Present PWM (needs the speed)         raw, fraction, percent
voltage    supply (optional; default 12 V or     V, raw (0.1 V)
           the servo's rated voltage)
=========  ====================================  ===========================

Exactly one of ``load``, ``current`` and ``pwm``. ``raw`` is the register
as the servo reports it (:mod:`dynamics.servo`: two's complement on
protocol 2.0, the protocol's speed units). The torque is the datasheet
conversion of that reading (:class:`~dynamics.servo.ServoSpec`), servo
sense, before calibration.

Derived motion (``derive=True``): where the log has no speed, it is the
time derivative of the angle, and where it has no acceleration, that of the
speed, each after a zero-phase low-pass filter: a second-order Butterworth
run forwards and backwards (``scipy.signal.filtfilt``: no delay, an
effective fourth order, −6 dB at ``cutoff``), designed at the log's median
sample interval, then central differences on the samples' own times
(``numpy.gradient``). A logged speed is used as it is (the PWM torque's
back-EMF needs it unfiltered and undelayed, as the servo's own).

Bad input (a missing column, one of another length, a time that does not
increase, a reading its register cannot hold, an unknown servo or unit)
raises :class:`~estimator.exceptions.LogError` naming the file and the
column (and the sample); nothing partial is returned.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from dynamics.exceptions import DynamicsError
from dynamics.servo import ServoSpec, servo_specs

from .exceptions import LogError
from .recording import Recording

#: Field → its units and their factor to SI (None: a register, converted by
#: the servo's spec), the first the default.
UNITS: Mapping[str, Mapping[str, float | None]] = {
    "t": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9},
    "q": {"rad": 1.0, "deg": math.pi / 180, "ticks": None},
    "v": {"rad/s": 1.0, "deg/s": math.pi / 180, "rpm": math.pi / 30, "raw": None},
    "a": {"rad/s2": 1.0, "deg/s2": math.pi / 180},
    "load": {"fraction": 1.0, "raw": None},
    "current": {"A": 1.0, "mA": 1e-3, "raw": None},
    "pwm": {"raw": None, "fraction": 1.0, "percent": 0.01},
    "voltage": {"V": 1.0, "raw": 0.1},
}
#: The torque readings, one of which a log must have.
READINGS = ("load", "current", "pwm")
#: Default cutoff of the derivatives' low-pass filter [Hz].
CUTOFF = 10.0


def read_log(
    path: str | Path,
    servos: Sequence[ServoSpec | str],
    columns: Mapping[str, str | Sequence[str]],
    units: Mapping[str, str] | None = None,
    *,
    derive: bool = True,
    cutoff: float = CUTOFF,
) -> Recording:
    """Read a CSV or JSON servo log (module doc) as a :class:`Recording`.

    Args:
        path: The ``.csv`` or ``.json`` file.
        servos: Each joint's servo: names (``"XL330"``) or specs.
        columns: Field → column name(s) (module doc's table).
        units: Field → unit (module doc's table); defaults as listed.
        derive: Compute a missing speed or acceleration (module doc).
        cutoff: The derivatives' low-pass cutoff [Hz], below half the
            sampling rate.

    Returns:
        The recording: ``q`` [rad], ``tau`` [N·m] (servo sense, before
        calibration), ``v``, ``a``; ``raw`` holds the reading's columns as
        logged and ``"voltage"`` [V]; ``saturated`` marks readings at their
        register's limit.

    Raises:
        LogError: The file, a column, a unit or a value is wrong (named).
    """
    path = Path(path)
    try:
        specs = servo_specs(servos)
    except DynamicsError as exc:
        raise LogError(path, "servos", str(exc)) from exc
    nq = len(specs)
    units = dict(units or {})
    _check_fields(path, columns, units)
    table = _read_table(path)
    n = None

    def get(field: str) -> np.ndarray:
        """The field's columns as (N,) for t and voltage, (N, nq) for the rest."""
        nonlocal n
        names = columns[field]
        names = [names] if isinstance(names, str) else list(names)
        scalar = field in ("t", "voltage")
        if scalar and len(names) != 1:
            raise LogError(path, field, f"needs one column, got {names}")
        if not scalar and len(names) != nq:
            if len(names) == 1 and nq > 1:
                reason = f"needs one column per joint ({nq}), got {names}"
                raise LogError(path, field, reason)
            raise LogError(path, field, f"needs {nq} columns, got {names}")
        out = []
        for name in names:
            if name not in table:
                known = ", ".join(sorted(table)[:12])
                raise LogError(path, name, f"no such column (the log has {known})")
            values = table[name]
            if n is None:
                n = len(values)
            elif len(values) != n:
                raise LogError(path, name, f"has {len(values)} values, the others {n}")
            out.append(values)
        arr = np.column_stack(out) if out else np.zeros((0, nq))
        return arr[:, 0] if scalar else arr

    t = get("t") * UNITS["t"][units.get("t", "s")]
    _check_times(path, columns["t"], t)
    voltage = None
    if "voltage" in columns:
        voltage = get("voltage") * UNITS["voltage"][units.get("voltage", "V")]
        bad = ~(np.isfinite(voltage) & (voltage > 0))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise LogError(path, columns["voltage"], f"sample {k}: {voltage[k]} V")
    else:
        voltage = np.full(len(t), specs[0].rated_voltage)
    q = _angles(path, columns["q"], get("q"), specs, units.get("q", "rad"))
    v = None
    if "v" in columns:
        v = _speeds(path, columns["v"], get("v"), specs, units.get("v", "rad/s"))
    a = None
    if "a" in columns:
        a = get("a") * UNITS["a"][units.get("a", "rad/s2")]
    if derive:
        if v is None:
            v = derivative(t, q, cutoff)
        if a is None:
            a = derivative(t, v, cutoff)
    (reading,) = [r for r in READINGS if r in columns]
    logged = get(reading)
    tau, saturated = _torques(
        path, columns[reading], reading, logged, specs, units, v, voltage
    )
    for name, arr in (("q", q), ("v", v), ("a", a)):
        if arr is not None and not np.isfinite(arr).all():
            k = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
            raise LogError(path, columns.get(name, name), f"sample {k} is NaN or inf")
    raw = {reading: logged, "voltage": voltage}
    return Recording(t=t, q=q, tau=tau, v=v, a=a, raw=raw, saturated=saturated)


def derivative(t: np.ndarray, x: np.ndarray, cutoff: float = CUTOFF) -> np.ndarray:
    """d/dt of ``x`` (N, k) sampled at ``t`` (N,) [s], zero-phase low-passed
    at ``cutoff`` [Hz] first (the module doc's filter).

    Raises:
        ValueError: ``cutoff`` not below half the sampling rate, or fewer
            samples than the filter needs (10).
    """
    from scipy.signal import butter, filtfilt

    dt = float(np.median(np.diff(t)))
    nyquist = 0.5 / dt
    if not 0 < cutoff < nyquist:
        raise ValueError(
            f"cutoff {cutoff!r} Hz must be in (0, {nyquist:.4g}) Hz, half the "
            f"log's sampling rate"
        )
    if len(t) < 10:
        raise ValueError(f"{len(t)} samples: the filter needs at least 10")
    b, a = butter(2, cutoff / nyquist)
    smooth = filtfilt(b, a, x, axis=0)
    return np.gradient(smooth, t, axis=0)


def _check_fields(path: Path, columns, units) -> None:
    fields = set(UNITS)
    for field in columns:
        if field not in fields:
            reason = f"unknown field (known: {', '.join(UNITS)})"
            raise LogError(path, field, reason)
    for field in ("t", "q"):
        if field not in columns:
            raise LogError(path, field, "missing: every log needs t and q")
    given = [r for r in READINGS if r in columns]
    if len(given) != 1:
        reason = f"give exactly one torque reading of {', '.join(READINGS)}"
        raise LogError(path, "columns", f"{reason} (got {', '.join(given) or 'none'})")
    for field, unit in units.items():
        if field not in UNITS:
            raise LogError(path, field, f"unknown field (known: {', '.join(UNITS)})")
        if unit not in UNITS[field]:
            known = ", ".join(UNITS[field])
            raise LogError(path, field, f"unknown unit {unit!r} (known: {known})")


def _read_table(path: Path) -> dict[str, np.ndarray]:
    """The file's columns: name → float array (bool as 0/1)."""
    if not path.is_file():
        raise LogError(path, "file", "does not exist")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            with path.open(newline="") as file:
                rows = list(csv.DictReader(file))
            if not rows:
                raise LogError(path, "file", "has no rows under its header")
            return _columns(path, rows)
        if suffix == ".json":
            with path.open() as file:
                data = json.load(file)
            return _json_columns(path, data)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, csv.Error) as exc:
        raise LogError(path, "file", f"cannot be read ({exc})") from exc
    raise LogError(path, "file", f"unknown kind {suffix!r}: .csv or .json")


def _json_columns(path: Path, data) -> dict[str, np.ndarray]:
    if isinstance(data, list):
        return _columns(path, data)
    if not isinstance(data, dict):
        raise LogError(path, "file", "is not a JSON object or list")
    records = [
        k
        for k, v in data.items()
        if isinstance(v, list) and v and isinstance(v[0], dict)
    ]
    if len(records) == 1:
        return _columns(path, data[records[0]])
    if len(records) > 1:
        raise LogError(path, "file", f"several lists of records: {records}")
    arrays = {k: v for k, v in data.items() if isinstance(v, list)}
    if not arrays:
        raise LogError(path, "file", "holds no columns (arrays) or records")
    return {k: _numbers(path, k, v) for k, v in arrays.items()}


def _columns(path: Path, rows) -> dict[str, np.ndarray]:
    if not all(isinstance(r, dict) for r in rows):
        raise LogError(path, "file", "records must all be objects")
    names = list(rows[0])
    out = {}
    for name in names:
        try:
            values = [r[name] for r in rows]
        except KeyError:
            k = next(i for i, r in enumerate(rows) if name not in r)
            raise LogError(path, name, f"missing from record {k}") from None
        try:
            out[name] = _numbers(path, name, values)
        except LogError:
            continue  # a text column (a name, a date) that no field asks for
    return out


def _numbers(path: Path, name: str, values) -> np.ndarray:
    try:
        return np.array([_number(v) for v in values], dtype=float)
    except (TypeError, ValueError) as exc:
        raise LogError(
            path, name, f"holds a value that is not a number ({exc})"
        ) from exc


def _number(value) -> float:
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, str) and value.strip().lower() in ("true", "false"):
        return float(value.strip().lower() == "true")
    return float(value)


def _check_times(path: Path, column, t: np.ndarray) -> None:
    if len(t) < 2:
        raise LogError(path, column, f"{len(t)} samples: a log needs two or more")
    bad = ~np.isfinite(t)
    if bad.any():
        raise LogError(path, column, f"sample {int(np.flatnonzero(bad)[0])} is NaN")
    step = np.diff(t)
    if (step <= 0).any():
        k = int(np.flatnonzero(step <= 0)[0]) + 1
        what = "repeats" if step[k - 1] == 0 else "goes back from"
        raise LogError(
            path,
            column,
            f"sample {k}: time {float(t[k])!r} s {what} the previous "
            f"{float(t[k - 1])!r} s",
        )


def _per_joint(path, column, convert, values, specs):
    """``convert(spec, column)`` per joint, errors named with the sample."""
    out = np.empty_like(values, dtype=float)
    names = [column] if isinstance(column, str) else list(column)
    for j, spec in enumerate(specs):
        try:
            out[:, j] = convert(spec, values[:, j])
        except DynamicsError as exc:
            bad = _first_bad(convert, spec, values[:, j])
            raise LogError(path, names[j], f"sample {bad}: {exc}") from exc
    return out


def _first_bad(convert, spec, column) -> int:
    for k, value in enumerate(column):
        try:
            convert(spec, np.array([value]))
        except DynamicsError:
            return k
    return 0


def _angles(path, column, values, specs, unit) -> np.ndarray:
    factor = UNITS["q"][unit]
    if factor is not None:
        return values * factor
    return _per_joint(path, column, lambda s, x: s.ticks_to_rad(x), values, specs)


def _speeds(path, column, values, specs, unit) -> np.ndarray:
    factor = UNITS["v"][unit]
    if factor is not None:
        return values * factor
    return _per_joint(
        path, column, lambda s, x: s.speed_register_to_rad_s(x), values, specs
    )


def _torques(path, column, reading, values, specs, units, v, voltage):
    """The readings' datasheet torques (N, nq) [N·m] and saturation flags."""
    unit = units.get(reading, next(iter(UNITS[reading])))
    factor = UNITS[reading][unit]
    if reading == "pwm" and v is None:
        raise LogError(path, "v", "a PWM reading needs the speed (or derive=True)")
    for spec in specs:
        try:
            spec.check_reading(reading)
        except DynamicsError as exc:
            raise LogError(path, column, exc.reason) from exc
    if factor is None:  # the register as the servo reports it
        to = lambda s, x: s.register_value(reading, x)  # noqa: E731
    elif reading == "load":  # a fraction of stall torque, checked as ROS's
        to = lambda s, x: s.ros_load_to_fraction(x * factor)  # noqa: E731
    else:
        to = lambda s, x: x * factor  # noqa: E731
    value = _per_joint(path, column, to, values, specs)
    speed = np.zeros_like(value) if v is None else v
    tau = np.empty_like(value)
    saturated = np.zeros(value.shape, dtype=bool)
    for j, spec in enumerate(specs):
        try:
            tau[:, j] = spec.reading_torque(reading, value[:, j], speed[:, j], voltage)
        except DynamicsError as exc:
            raise LogError(path, column, str(exc)) from exc
        saturated[:, j] = spec.reading_saturated(reading, value[:, j])
    return tau, saturated

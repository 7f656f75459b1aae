"""A run of servo and UAV data, column by column: :class:`Recording`."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dynamics import BaseMotion
from dynamics.base_motion import BASE_SIZE, QUATERNION_NORM_TOLERANCE
from dynamics.servo import ServoSpec, servo_specs

from .exceptions import ArmMismatch, BadSample, BadShape
from .motion import motion_direction
from .recording_file import load_recording, save_recording
from .servo_readings import TORQUE_FIELDS, decode_readings

#: Columns of ``Recording.base``: BaseMotion.as_vector() per sample.
#: BaseMotion.as_vector() of a hovering UAV.
HOVER_VECTOR = BaseMotion.hover().as_vector()


def _first_bad(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask.reshape(mask.shape[0], -1).any(axis=1))[0])


def _matrix(name: str, value, n: int, width: int | None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise BadShape(name, np.shape(value), "numbers") from exc
    if arr.ndim == 1 and width in (None, 1) and name != "t":
        arr = arr.reshape(-1, 1)
    expected = f"({n}, {width if width else 'nq'})"
    if arr.ndim != 2 or arr.shape[0] != n or (width and arr.shape[1] != width):
        raise BadShape(name, arr.shape, expected)
    bad = ~np.isfinite(arr)
    if bad.any():
        k = _first_bad(bad)
        raise BadSample(k, name, arr[k], "NaN or inf")
    arr.flags.writeable = False
    return arr


def check_arm(recording, arm) -> None:
    """Refuse a recording made on an arm of other joints than ``arm``'s (both
    named); warn where the joints match but the model differs (its
    :attr:`~dynamics.ArmModel.identity` fingerprint: another URDF, a link's
    mass changed). A recording that does not say its arm passes.

    Raises:
        ArmMismatch: The joints differ.
    """
    made_on = getattr(recording, "arm", None)
    if made_on is None:
        return
    this = arm.identity
    if tuple(made_on["joints"]) != tuple(this["joints"]):
        raise ArmMismatch(
            f"the recording was made on {made_on['name']!r} (joints "
            f"{', '.join(made_on['joints'])}), not on {this['name']!r} (joints "
            f"{', '.join(this['joints'])}): give the arm it was recorded on"
        )
    if made_on["fingerprint"] and made_on["fingerprint"] != this["fingerprint"]:
        warnings.warn(
            f"the recording was made on {made_on['name']!r} (model "
            f"{made_on['fingerprint']}); this is {this['name']!r} (model "
            f"{this['fingerprint']}): the same joints, another geometry or "
            "inertia",
            stacklevel=3,
        )


@dataclass(frozen=True, eq=False)
class Recording:
    """Samples of one run, in SI units, one row per sample.

    Args:
        t: Sample times (N,) [s], strictly increasing.
        q: Joint angles (N, nq) [rad].
        tau: Measured joint torques (N, nq) [N·m] (servo readings converted
            by the datasheet, before any calibration).
        v: Joint velocities (N, nq) [rad/s]; ``None`` for zero.
        a: Joint accelerations (N, nq) [rad/s²]; ``None`` for zero.
        base: The UAV's motion: ``None`` (hover), one :class:`BaseMotion` for
            every sample, or an (N, 13) array of
            :meth:`BaseMotion.as_vector` rows (quaternion ``x, y, z, w``).
        truth: Ground truth if known, arrays with N rows (``"mass"`` (N,)
            [kg], ``"com"`` (N, 3) [m, tool frame], ``"tau"`` (N, nq) [N·m]).
        raw: The raw readings the SI columns came from (ticks, load registers),
            kept as they were.
        saturated: (N, nq) True where a load reading was at its ±100 % limit:
            the true torque is then only bounded, not known.
        last_motion: (N, nq) sign of each joint's last motion (−1, 0, +1);
            by default worked out from ``q`` in order. Kept when samples are
            selected, so a selection still knows how the arm came to its pose.
        arm: The arm it was made on, if known: :attr:`dynamics.ArmModel.identity`
            (``name``, ``joints``, ``fingerprint``); the estimators refuse a
            recording of other joints and warn of another fingerprint
            (:func:`check_arm`).

    Raises:
        BadShape: A field of the wrong shape.
        BadSample: A NaN/inf entry, or a time not after the previous one; the
            error names the sample index and the field.
    """

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    v: np.ndarray | None = None
    a: np.ndarray | None = None
    base: object = None
    truth: Mapping[str, np.ndarray] | None = None
    raw: Mapping[str, np.ndarray] = field(default_factory=dict)
    saturated: np.ndarray | None = None
    last_motion: np.ndarray | None = None
    arm: Mapping[str, object] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        t = np.array(self.t, dtype=float).reshape(-1)
        n = t.shape[0]
        t = _matrix("t", t.reshape(n, 1), n, 1).reshape(n)
        steps = np.diff(t)
        if (steps <= 0).any():
            k = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise BadSample(k, "t", t[k], f"not after sample {k - 1} at {t[k - 1]!r} s")
        set_(self, "t", t)
        q = _matrix("q", self.q, n, None)
        nq = q.shape[1]
        set_(self, "q", q)
        set_(self, "tau", _matrix("tau", self.tau, n, nq))
        for name in ("v", "a"):
            value = getattr(self, name)
            set_(self, name, None if value is None else _matrix(name, value, n, nq))
        set_(self, "base", self._base_array(self.base, n))
        truth = {} if self.truth is None else dict(self.truth)
        for key, value in truth.items():
            arr = np.array(value, dtype=float)
            if arr.shape[:1] != (n,):
                raise BadShape(f"truth[{key!r}]", arr.shape, f"{n} rows")
            arr.flags.writeable = False
            truth[key] = arr
        set_(self, "truth", truth or None)
        set_(self, "raw", {k: np.asarray(v) for k, v in dict(self.raw).items()})
        sat = np.zeros((n, nq), bool) if self.saturated is None else self.saturated
        sat = np.array(sat, dtype=bool)
        if sat.shape != (n, nq):
            raise BadShape("saturated", sat.shape, f"({n}, {nq})")
        set_(self, "saturated", sat)
        if self.last_motion is None:
            motion = motion_direction(q)
        else:
            motion = np.array(self.last_motion, dtype=float)
            if motion.shape != (n, nq) or not np.isin(motion, (-1.0, 0.0, 1.0)).all():
                raise BadShape("last_motion", motion.shape, f"({n}, {nq}) of −1, 0, 1")
        motion.flags.writeable = False
        set_(self, "last_motion", motion)
        if self.arm is not None:
            arm = {
                "name": str(self.arm.get("name", "")),
                "joints": tuple(str(j) for j in self.arm.get("joints", ())),
                "fingerprint": str(self.arm.get("fingerprint", "")),
            }
            if len(arm["joints"]) != nq:
                raise BadShape("arm.joints", (len(arm["joints"]),), f"({nq},)")
            set_(self, "arm", arm)

    @staticmethod
    def _base_array(base, n: int) -> np.ndarray | None:
        if base is None:
            return None
        if isinstance(base, BaseMotion):
            return np.tile(base.as_vector(), (n, 1))
        arr = _matrix("base", base, n, BASE_SIZE).copy()
        norms = np.linalg.norm(arr[:, :4], axis=1)
        bad = np.abs(norms - 1.0) > QUATERNION_NORM_TOLERANCE
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise BadSample(k, "base", arr[k, :4], "quaternion (x, y, z, w) not unit")
        arr[:, :4] /= norms[:, None]
        arr.flags.writeable = False
        return arr

    # ------------------------------------------------------------------ views
    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def nq(self) -> int:
        """Number of joints."""
        return self.q.shape[1]

    def velocity(self, k: int) -> np.ndarray | None:
        """Joint velocities of sample k [rad/s], or None (zero)."""
        return None if self.v is None else self.v[k]

    def acceleration(self, k: int) -> np.ndarray | None:
        """Joint accelerations of sample k [rad/s²], or None (zero)."""
        return None if self.a is None else self.a[k]

    def base_motion(self, k: int) -> BaseMotion:
        """The UAV's motion at sample k."""
        if self.base is None:
            return BaseMotion.hover()
        return BaseMotion.from_vector(self.base[k])

    def base_vectors(self) -> np.ndarray:
        """(N, 13) base motion rows, hover filled in when there is none."""
        if self.base is None:
            return np.tile(HOVER_VECTOR, (len(self), 1))
        return np.asarray(self.base)

    def select(self, index) -> Recording:
        """The samples at ``index`` (a slice, mask or index array), as a Recording."""
        pick = np.arange(len(self))[index]
        return Recording(
            t=self.t[pick],
            q=self.q[pick],
            tau=self.tau[pick],
            v=None if self.v is None else self.v[pick],
            a=None if self.a is None else self.a[pick],
            base=None if self.base is None else self.base[pick],
            truth=None
            if self.truth is None
            else {k: v[pick] for k, v in self.truth.items()},
            raw=self._raw_at(pick),
            saturated=self.saturated[pick],
            last_motion=self.last_motion[pick],
            arm=self.arm,
        )

    def _raw_at(self, pick) -> dict:
        # the decoder's report of dropped samples is no column: it stays whole
        return {
            k: v if k == "dropped" else v[pick]
            for k, v in self.raw.items()
            if k == "dropped" or len(v) == len(self)
        }

    def between(self, start: float, stop: float) -> Recording:
        """Samples with ``start ≤ t < stop`` [s]."""
        return self.select((self.t >= start) & (self.t < stop))

    # --------------------------------------------------------------- raw data
    @classmethod
    def from_raw(
        cls,
        t,
        servos: Sequence[ServoSpec | str],
        position_ticks,
        load=None,
        *,
        load_register=None,
        current=None,
        current_register=None,
        pwm_register=None,
        speed_register=None,
        voltage=12.0,
        on_bad: str = "raise",
        **kwargs,
    ) -> Recording:
        """Decode raw Dynamixel readings through :mod:`dynamics.servo`.

        Args:
            t: Sample times (N,) [s].
            servos: The servo model of each joint: specs or names
                (``["MX-28", "AX-18A"]``, :func:`dynamics.servo.servo_spec`).
            position_ticks: Present Position (N, nq) [ticks].
            load: ROS ``MotorState.load`` (N, nq): signed fraction of stall
                torque, as the ``dynamixel_motor`` driver publishes it.
            load_register: Or the raw Present Load register (N, nq), 0–2047.
            current: Or the motor current (N, nq) [A], servo sense.
            current_register: Or the Present Current register (N, nq).
            pwm_register: Or the Present PWM register (N, nq): its duty
                through the DC motor model, which needs the speed
                (``speed_register`` or ``v``).
            speed_register: Present Speed (1.0, 0–2047) or Present Velocity
                (2.0, signed), if read: gives ``v``, and ``a`` as its backward
                difference (causal, what an online estimator can do too; 0
                at the first sample).
            voltage: Supply voltage [V] (scalar or (N,)), for the stall
                torque and the PWM duty.
            on_bad: ``"raise"``: the first bad sample raises
                :class:`BadSample` naming its index and field; ``"drop"``:
                bad samples are left out and listed in ``raw["dropped"]``
                (index, field, reason) so nothing is silently lost.
            **kwargs: ``v``, ``a``, ``base``, ``truth`` as for the constructor.

        Exactly one torque reading. One at its register's limit (a load of
        ±1023/1024, the current limit, 100 % duty) is kept, and marked in
        ``saturated``: the torque is at least that, not that.
        """
        readings = {
            "load": load,
            "load_register": load_register,
            "current": current,
            "current_register": current_register,
            "pwm_register": pwm_register,
        }
        given = [k for k, v in readings.items() if v is not None]
        if len(given) != 1:
            raise ValueError(
                f"give exactly one torque reading of {', '.join(readings)}"
                f" (got {', '.join(given) or 'none'})"
            )
        if on_bad not in ("raise", "drop"):
            raise ValueError(f"on_bad must be 'raise' or 'drop', got {on_bad!r}")
        servos = servo_specs(servos)
        t = np.asarray(t, dtype=float).reshape(-1)
        n = t.shape[0]
        ticks = np.asarray(position_ticks, dtype=float)
        (field_name,) = given
        loads = np.asarray(readings[field_name], dtype=float)
        for name, arr in (("position_ticks", ticks), (field_name, loads)):
            if arr.shape != (n, len(servos)):
                raise BadShape(name, arr.shape, f"({n}, {len(servos)})")
        volts = np.broadcast_to(np.asarray(voltage, dtype=float), (n,))
        speeds = None
        if speed_register is not None:
            speeds = np.asarray(speed_register, dtype=float)
            if speeds.shape != (n, len(servos)):
                raise BadShape("speed_register", speeds.shape, f"({n}, {len(servos)})")
        velocity = kwargs.get("v")
        if velocity is not None:
            velocity = np.asarray(velocity, dtype=float)
            if velocity.shape != (n, len(servos)):
                raise BadShape("v", velocity.shape, f"({n}, {len(servos)})")
        decoded = decode_readings(
            t, servos, ticks, loads, field_name, volts, speeds, on_bad, velocity
        )
        keep, fraction, dropped = decoded.keep, decoded.fraction, decoded.dropped
        q, tau, speed = decoded.q, decoded.tau, decoded.speed
        raw = {
            "position_ticks": ticks[keep],
            field_name: loads[keep],
            TORQUE_FIELDS[field_name][2]: fraction[keep],
            "dropped": np.array(sorted(dropped), dtype=object).reshape(-1, 3),
        }
        for key in ("v", "a", "truth"):
            if kwargs.get(key) is not None:
                value = kwargs[key]
                kwargs[key] = (
                    {k2: np.asarray(v2)[keep] for k2, v2 in value.items()}
                    if key == "truth"
                    else np.asarray(value)[keep]
                )
        base = kwargs.get("base")
        if base is not None and not isinstance(base, BaseMotion):
            kwargs["base"] = np.asarray(base)[keep]
        if speeds is not None:
            raw["speed_register"] = speeds[keep]
            v = speed[keep]
            if kwargs.get("v") is None:
                kwargs["v"] = v
            if kwargs.get("a") is None:
                dt = np.diff(t[keep])[:, None]
                kwargs["a"] = np.vstack(
                    [np.zeros((1, v.shape[1])), np.diff(v, axis=0) / dt]
                )
        return cls(
            t=t[keep],
            q=q[keep],
            tau=tau[keep],
            raw=raw,
            saturated=decoded.saturated[keep],
            **kwargs,
        )

    # ------------------------------------------------------------ save / load
    def save(self, path: str | Path) -> None:
        """Write to a ``.npz`` file (the format: :mod:`estimator.recording_file`).

        ``path`` is used as it is (no suffix added); an existing file is
        replaced only by the complete new one.

        Raises:
            BadShape: A ``raw`` entry holds Python objects, which the file
                could not give back (nothing is written).
        """
        save_recording(self, path)

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        """Read a recording file: one written by :meth:`save`, or plain arrays
        ``t``, ``q``, ``tau`` (and the optional ones) saved with ``np.savez``.

        Raises:
            RecordingFileError: The file is not a recording; one line names
                it and what is wrong.
            OSError: It cannot be opened.
        """
        return load_recording(cls, path)

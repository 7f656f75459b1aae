"""The paper's Listing 1 as skyscale's baseline: :class:`PaperEstimator`."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from .exceptions import BadShape
from .recording import Recording

_AVERAGES = ("exponential", "window")
_RAW_FIELDS = ("position_ticks", "load_fraction")


@dataclass(frozen=True)
class PaperOutput:
    """One iteration of the listing's callback.

    Attributes:
        mass_j1: Payload mass from joint 1's torque [kg]; NaN if its lever is 0.
        mass_j2: Payload mass from joint 2's torque [kg]; NaN if its lever is 0.
        mass: The direct mass [kg]: mean of the finite joint masses, NaN if none.
        averages: Window N → running average after this sample [kg], NaN
            until the first valid sample.
        valid: The sample gave a finite ``mass`` and entered the averages.
    """

    mass_j1: float
    mass_j2: float
    mass: float
    averages: Mapping[int, float]
    valid: bool


@dataclass(frozen=True, eq=False)
class PaperRun:
    """:meth:`PaperEstimator.update` over every sample of a recording.

    Attributes:
        t: Sample times (N,) [s].
        mass_j1: Mass from joint 1 (N,) [kg].
        mass_j2: Mass from joint 2 (N,) [kg].
        mass: Direct mass (N,) [kg].
        averages: Window N → running average after each sample (N,) [kg].
        valid: (N,) True where the sample entered the averages.
    """

    t: np.ndarray
    mass_j1: np.ndarray
    mass_j2: np.ndarray
    mass: np.ndarray
    averages: Mapping[int, np.ndarray]
    valid: np.ndarray


class PaperEstimator:
    """Payload mass from two Dynamixel loads, as in the paper's Listing 1.

    Lines 16–51 of the listing, with the listing's constants as defaults and
    these fixes (listing line numbers):

    - Fix 1 (line 48): the listing averages ``massfromM1``/``massfromM2``,
      which it never computes; here ``massJ1`` and ``massJ2``.
    - Fix 2 (line 51): ``avgMass20`` is a local, so the average had no
      memory; here one running average per window is kept across calls.
    - Fix 3 (line 51): ``(avg·20 + x)/21`` is an exponential average, not a
      20-sample window. ``"exponential"`` keeps ``(avg·N + x)/(N + 1)``,
      started from the first valid sample, not from zero (which would pull
      it down for about N samples); ``"window"`` is the mean of the last N
      valid direct masses (of fewer at the start).
    - Fix 4 (lines 24–25): ``droneAngle`` was added to both alpha and the
      relative joint-2 angle beta, counting the tilt twice in alpha + beta;
      it is added to alpha only.
    - Fix 5 (ours, lines 46–47): a lever of zero (POS(0, 0), straight down)
      would divide by zero. That joint's mass is NaN and ``mass`` is the
      other joint's mass if finite; a sample whose ``mass`` is not finite,
      or with a NaN/inf input, is flagged (``valid=False``) and leaves the
      averages untouched. |lever| ≤ ``min_lever`` counts as zero, so that
      round-off (a 180° pose gives 1e-17 m) does not give a huge mass.

    Args:
        gravity [m/s²] (also the listing's 9.81 of lines 46–47); servo_mass
        [kg]; l1, l2 [m]; max_torque_mx28, max_torque_ax18a [N·m] (stall
        torques at 12 V); corr_mx28, corr_ax18 [-] (torque corrections);
        lever1_factor, lever2_factor [-] (arms' centres of gravity along their
        levers); deg_per_tick1, deg_per_tick2 [°/tick]; centre1, centre2
        [ticks] (POS(0, 0)); windows [samples] (Figure 6 shows 10, 20, 30);
        average (``"exponential"`` or ``"window"``, Fix 3); min_lever [m]
        (Fix 5). The defaults are the listing's, line numbers at the signature.

    Raises:
        ValueError: An unknown ``average``, or a window not a positive integer.
    """

    def __init__(
        self,
        *,
        gravity: float = 9.81,  # line 5
        servo_mass: float = 0.06,  # line 16: "54.5g -> estimate to 60g"
        l1: float = 0.0733,  # line 17
        l2: float = 0.1055,  # line 18
        max_torque_mx28: float = 2.5,  # line 19
        max_torque_ax18a: float = 1.8,  # line 20
        corr_mx28: float = 2.4,  # line 42
        corr_ax18: float = 1.65,  # line 43
        lever1_factor: float = 0.9,  # line 38
        lever2_factor: float = 0.5,  # line 39
        deg_per_tick1: float = 0.088,  # line 24
        deg_per_tick2: float = 0.29,  # line 25
        centre1: float = 2048,  # line 24
        centre2: float = 512,  # line 25
        windows: Sequence[int] = (10, 20, 30),  # line 51 and Figure 6
        average: str = "exponential",
        min_lever: float = 1e-9,  # ours (Fix 5)
    ) -> None:
        if average not in _AVERAGES:
            raise ValueError(
                f"average must be 'exponential' or 'window', got {average!r}"
            )
        windows = tuple(windows)
        if not windows or any(
            isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1
            for n in windows
        ):
            raise ValueError(f"windows must be positive integers, got {windows!r}")
        self.gravity, self.servo_mass, self.l1, self.l2 = gravity, servo_mass, l1, l2
        self.max_torque_mx28, self.max_torque_ax18a = max_torque_mx28, max_torque_ax18a
        self.corr_mx28, self.corr_ax18 = corr_mx28, corr_ax18
        self.lever1_factor, self.lever2_factor = lever1_factor, lever2_factor
        self.deg_per_tick1, self.deg_per_tick2 = deg_per_tick1, deg_per_tick2
        self.centre1, self.centre2, self.min_lever = centre1, centre2, min_lever
        self.windows = tuple(dict.fromkeys(int(n) for n in windows))
        self.average = average
        self.reset()

    def reset(self) -> None:
        """Forget every running average (as before the first sample)."""
        self._avg = dict.fromkeys(self.windows, math.nan)
        self._last = {n: deque(maxlen=n) for n in self.windows}

    def _joint_mass(self, torque: float, noload: float, lever: float, corr: float):
        """Lines 46–47 [kg], NaN for a zero lever (Fix 5)."""
        if abs(lever) <= self.min_lever:
            return math.nan
        return (torque + noload) / lever / -self.gravity * corr

    def update(
        self,
        position1: float,
        position2: float,
        load1: float,
        load2: float,
        drone_angle: float = 0.0,
        drone_vert_acc: float = 0.0,
    ) -> PaperOutput:
        """One iteration of the listing's callback (lines 16–51).

        Args:
            position1: Motor 1 (MX-28) Present Position [ticks].
            position2: Motor 2 (AX-18A) Present Position [ticks].
            load1: Motor 1 ROS ``MotorState.load`` [-] (± fraction of stall).
            load2: Motor 2 ROS ``MotorState.load`` [-].
            drone_angle: Tilt of the drone from the vertical [°] (line 13).
            drone_vert_acc: Vertical acceleration of the drone [m/s²] (line 14).

        Returns: The joint masses, direct mass and running averages [kg].
        """
        inputs = [float(x) for x in (position1, position2, load1, load2)]
        inputs += [float(drone_angle), float(drone_vert_acc)]
        if not all(math.isfinite(x) for x in inputs):
            # math.sin(inf) raises, and a NaN must not reach the averages
            return self._output(math.nan, math.nan, math.nan)
        pos1, pos2, load1, load2, drone_angle, drone_vert_acc = inputs
        weight = self.servo_mass * (drone_vert_acc + self.gravity)
        alpha = drone_angle + (pos1 - self.centre1) * self.deg_per_tick1
        beta = (pos2 - self.centre2) * self.deg_per_tick2  # Fix 4: no drone_angle
        lever1 = self.l1 * math.sin(alpha * math.pi / 180)
        lever2 = self.l2 * math.sin((alpha + beta) * math.pi / 180)
        lever12 = lever1 + lever2
        torque1 = load1 * self.max_torque_mx28
        torque2 = load2 * self.max_torque_ax18a
        noload1 = (lever1 * self.lever1_factor + lever12) * weight
        noload2 = (lever2 * self.lever2_factor) * weight
        mass_j1 = self._joint_mass(torque1, noload1, lever12, self.corr_mx28)
        mass_j2 = self._joint_mass(torque2, noload2, lever2, self.corr_ax18)
        finite = [m for m in (mass_j1, mass_j2) if math.isfinite(m)]
        mass = sum(finite) / len(finite) if finite else math.nan
        return self._output(mass_j1, mass_j2, mass)

    def _output(self, mass_j1: float, mass_j2: float, mass: float) -> PaperOutput:
        """Feed ``mass`` to the averages if finite; package the result."""
        valid = math.isfinite(mass)
        if valid:
            for n in self.windows:
                if self.average == "window":
                    self._last[n].append(mass)
                    # fsum of the window, not a running sum: no drift over time
                    self._avg[n] = math.fsum(self._last[n]) / len(self._last[n])
                elif math.isnan(self._avg[n]):
                    self._avg[n] = mass
                else:
                    self._avg[n] = (self._avg[n] * n + mass) / (n + 1)
        averages = MappingProxyType(dict(self._avg))
        return PaperOutput(mass_j1, mass_j2, mass, averages, valid)

    def run(
        self, recording: Recording, *, drone_angle=None, drone_vert_acc=None
    ) -> PaperRun:
        """:meth:`update` over every sample of ``recording``, after a :meth:`reset`.

        Args:
            recording: Its ``raw`` must hold ``"position_ticks"`` (N, 2)
                [ticks] and ``"load_fraction"`` (N, 2) [-], motor 1 then 2,
                as :meth:`Recording.from_raw` stores them.
            drone_angle: Drone tilt per sample (N,) or one value [°].
            drone_vert_acc: Vertical acceleration (N,) or one value [m/s²];
                None is 0 for either.

        Returns: Every output of :meth:`update`, as arrays; the estimator
            keeps the averages of the last sample.

        Raises:
            ValueError: A raw field missing; BadShape (a ValueError) if of the
                wrong shape, or a drone array.
        """
        n = len(recording)
        raw = []
        for name in _RAW_FIELDS:
            if name not in recording.raw:
                present = sorted(recording.raw) or "none"
                raise ValueError(
                    f"recording.raw has no {name!r} (present: {present}); "
                    "build the recording with Recording.from_raw"
                )
            raw.append(np.asarray(recording.raw[name], dtype=float))
            if raw[-1].shape != (n, 2):
                raise BadShape(f"raw[{name!r}]", raw[-1].shape, f"({n}, 2)")
        angle = _per_sample("drone_angle", drone_angle, n)
        acc = _per_sample("drone_vert_acc", drone_vert_acc, n)
        self.reset()
        columns = np.full((3 + len(self.windows), n), np.nan)
        valid = np.zeros(n, dtype=bool)
        for k, ((pos1, pos2), (load1, load2)) in enumerate(zip(*raw, strict=True)):
            out = self.update(pos1, pos2, load1, load2, angle[k], acc[k])
            averages = [out.averages[w] for w in self.windows]
            columns[:, k] = [out.mass_j1, out.mass_j2, out.mass, *averages]
            valid[k] = out.valid
        averages = MappingProxyType(dict(zip(self.windows, columns[3:], strict=True)))
        t = np.array(recording.t, dtype=float)
        return PaperRun(t, *columns[:3], averages, valid)


def _per_sample(name: str, value, n: int) -> np.ndarray:
    """``value`` as (n,) floats: None is 0, a scalar is repeated [unit of value]."""
    arr = np.asarray(0.0 if value is None else value, dtype=float)
    if arr.ndim > 1 or arr.size not in (1, n):
        raise BadShape(name, arr.shape, f"({n},) or a scalar")
    return np.broadcast_to(arr.reshape(-1), (n,))

"""Payload mass and centre of mass, sample by sample: :class:`OnlineEstimator`.

A thin Python wrapper around ``skyscale_online_step``
(:mod:`estimator.online.step`): it packs the parameters once, keeps the state
in a numpy buffer bound to a CasADi ``FunctionBuffer`` (argument conversion to
``DM`` costs more than the whole step: ``benchmarks/bench_online.py``), and
turns each output vector into a :class:`PayloadEstimate`. All arithmetic is
the function's.
"""

from __future__ import annotations

import math
import weakref

import numpy as np

from dynamics import BaseMotion

from ..exceptions import BadShape
from ..payload_estimate import PayloadEstimate
from ..recording import HOVER_VECTOR, check_arm
from .layout import (
    EVENT_MALFORMED,
    EVENT_SATURATED,
    OUTPUT,
    event_names,
    initial_state,
    input_layout,
    state_layout,
)
from .step import build_step_function
from .tuning import OnlineTuning, step_parameters

#: Where the mass, centre of mass and their stds sit in the step's output.
_HELD = (*range(OUTPUT.theta.start, OUTPUT.theta.stop),) + (
    *range(OUTPUT.std.start, OUTPUT.std.stop),
)

_FUNCTIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _evaluator(function, args, results, use_buffer: bool = True):
    """A no-argument callable that evaluates ``function(*args)`` into ``results``.

    A ``FunctionBuffer`` binds the numpy arrays once and evaluates on their
    memory (no conversion at all); CasADi builds without it fall back to a
    DM call and copy, slower (``benchmarks/bench_online.py`` times both).
    Returns (buffer or None, callable); keep the buffer alive as long as the
    callable.
    """
    if use_buffer and hasattr(function, "buffer"):
        buffer, evaluate = function.buffer()
        for i, arg in enumerate(args):
            buffer.set_arg(i, memoryview(arg))
        for i, res in enumerate(results):
            buffer.set_res(i, memoryview(res))
        return buffer, evaluate

    def evaluate() -> None:
        for res, value in zip(results, function(*args), strict=True):
            res[:] = np.asarray(value).ravel()

    return None, evaluate


class OnlineEstimator:
    """Recursive payload estimate from one servo sample at a time.

    Args:
        arm: The :class:`~dynamics.ArmModel`.
        calibration: Joint name → :class:`ServoCalibration` (missing joints:
            identity), a :class:`CalibrationResult`, or None for identity.
            Its ``coulomb`` [N·m] is the gear friction whose sign follows
            each joint's last motion: a joint that came to rest moving in
            direction d reads d·coulomb above its load, and the filter
            subtracts that (d tracked from q, sample to sample, see
            ``motion_threshold``; a sliding joint's velocity's sign instead,
            and none where the UAV shakes, see ``shaking_acceleration``).
            Its ``friction`` [N·m] is the residual band of a bias that stays
            put while the arm holds still: the filter considers it (see
            :mod:`estimator.online.step`), so the reported std includes what
            it can do to the estimate and stops shrinking at one pose;
            moving by more than ``friction_decorrelation``, or a shaking UAV,
            re-draws it. Its ``damping`` [N·m·s/rad] is the motor's
            back-EMF: ``damping·v`` is taken off each reading, v the
            sample's joint velocity (none given: zero, nothing taken off).
        noise_std: White torque noise σ per joint, scalar or (nq,) [N·m],
            > 0 (not the friction band: that is ``calibration``'s). Default:
            each joint's calibration's ``noise_std`` (what ``calibrate``
            measured), else 0.01 N·m.
        saturation: (nq,) limit of a reading [N·m]; a reading with
            abs(reading) ≥ it is flagged. Default +inf (no check); pass e.g.
            stall torque × 1023/1024, the Present Load register's end.
        com: The payload's centre of mass if known, (3,) [m, tool frame]
            (e.g. ``(0, 0, 0)``: the paper's object centred on the grasp
            point); only the mass is then estimated, and ``com`` is reported
            as it is with std 0. None (default): estimated with the mass.
        **tuning: Fields of :class:`OnlineTuning`.

    Bad data never raises: it is flagged, counted and named in the
    estimate's ``events``, and the estimate is left as it was. Once an
    estimate has been valid it is never NaN where it was known: where the
    step leaves a component undetermined again (a detected change resets
    the filter) it holds its last finite value with ``valid=False`` and
    ``"held"`` in ``events`` (the exported FMU's outputs hold alike); a
    component never determined (not identifiable) stays NaN.

    Each :class:`PayloadEstimate` has ``t`` = the last processed sample's
    time [s], ``n_samples`` = samples used, ``n_rejected`` = gated plus
    flagged samples, ``residual_rms`` of the last processed sample [N·m],
    ``condition_number`` NaN (not tracked online), and ``extras`` with
    this sample's ``test_ratio``, ``nis`` and ``z`` (NaN if flagged), and
    ``t_change`` [s], ``n_flagged``, ``n_changes``.
    """

    def __init__(
        self,
        arm,
        calibration=None,
        *,
        noise_std=None,
        saturation=None,
        com=None,
        **tuning,
    ):
        self.arm = arm
        self.tuning = OnlineTuning(**tuning)
        self._nq = arm.nq
        self._in, self._st = input_layout(arm.nq), state_layout(arm.nq)
        self._params = step_parameters(
            arm, calibration, noise_std, saturation, self.tuning, com
        )
        self._params.flags.writeable = False
        if arm not in _FUNCTIONS:
            _FUNCTIONS[arm] = build_step_function(arm)
        self._function = _FUNCTIONS[arm]
        self._state = np.zeros(self._st.size)
        self._next = np.zeros(self._st.size)
        self._input = np.zeros(self._in.size)
        self._output = np.zeros(OUTPUT.size)
        self._buffer, self._evaluate = _evaluator(
            self._function,
            (self._state, self._input, self._params),
            (self._next, self._output),
        )
        self._names: dict[int, tuple[str, ...]] = {}
        self.reset()

    # -------------------------------------------------------------- properties
    @property
    def step_function(self):
        """The ``casadi.Function`` skyscale_online_step(state, input, params)."""
        return self._function

    @property
    def params(self) -> np.ndarray:
        """The flat parameter vector (read-only; layout ``param_layout(nq)``)."""
        return self._params

    @property
    def state(self) -> np.ndarray:
        """A copy of the flat state vector (layout ``state_layout(nq)``)."""
        return self._state.copy()

    @property
    def n_accepted(self) -> int:
        """Samples used by the filter."""
        return int(self._state[self._st.n_accepted])

    @property
    def n_rejected(self) -> int:
        """Samples rejected by the innovation gate."""
        return int(self._state[self._st.n_rejected])

    @property
    def n_flagged(self) -> int:
        """Samples flagged as bad input (nothing of them was used)."""
        return int(self._state[self._st.n_flagged])

    @property
    def estimate(self) -> PayloadEstimate:
        """The latest estimate."""
        return self._last

    # ---------------------------------------------------------------- updates
    def reset(self) -> None:
        """Forget everything: the prior again, counters zero."""
        self._state[:] = initial_state(self._params, self._nq)
        self._input[:] = np.nan  # a flagged step reports the state as it is
        self._evaluate()
        self._held: list[float] | None = None  # (m, c, σm, σc) once valid
        self._last = self._estimate(self._output.tolist(), ())

    def update(self, t, q, tau, v=None, a=None, base=None) -> PayloadEstimate:
        """Feed one sample; return the estimate after it.

        Args:
            t: Time [s], increasing.
            q: Joint angles (nq,) [rad].
            tau: Servo torque readings (nq,) [N·m], datasheet-converted,
                servo sense, before calibration.
            v: Joint velocities (nq,) [rad/s]; None for zero (then the
                calibration's back-EMF term is zero too).
            a: Joint accelerations (nq,) [rad/s²]; None for zero.
            base: The UAV's motion (:class:`BaseMotion`); None for hover.
        """
        if base is None:
            vec = HOVER_VECTOR
        elif isinstance(base, BaseMotion):
            vec = base.as_vector()
        else:
            return self._reject(EVENT_MALFORMED)
        return self._step(t, q, tau, v, a, vec)

    def run(self, recording, progress=None) -> list[PayloadEstimate]:
        """:meth:`update` over every sample of a :class:`Recording`, in order.

        Samples the recording marks ``saturated`` are flagged "saturated".
        ``progress(done, total)``, if given, is called every tenth of the
        samples (a long log's command line says how far it is).
        """
        check_arm(recording, self.arm)
        if recording.nq != self._nq:
            raise BadShape("recording.q", recording.q.shape, f"(N, {self._nq})")
        bases = recording.base_vectors()
        n = len(recording)
        if progress is None:
            return [self._sample(recording, k, bases[k]) for k in range(n)]
        out, every = [], max(n // 10, 1)
        for k in range(n):
            out.append(self._sample(recording, k, bases[k]))
            if (k + 1) % every == 0 or k + 1 == n:
                progress(k + 1, n)
        return out

    def update_from(self, recording, k: int) -> PayloadEstimate:
        """:meth:`update` with sample ``k`` of a :class:`Recording` (as
        :meth:`run` takes each): a saturated sample is flagged "saturated".
        """
        if recording.nq != self._nq:
            raise BadShape("recording.q", recording.q.shape, f"(N, {self._nq})")
        base = HOVER_VECTOR if recording.base is None else recording.base[k]
        return self._sample(recording, k, base)

    def _sample(self, recording, k: int, base_vec) -> PayloadEstimate:
        if recording.saturated[k].any():
            return self._reject(EVENT_SATURATED)
        v, a = recording.velocity(k), recording.acceleration(k)
        return self._step(
            recording.t[k], recording.q[k], recording.tau[k], v, a, base_vec
        )

    def _step(self, t, q, tau, v, a, base_vec) -> PayloadEstimate:
        lay, buf, nq = self._in, self._input, self._nq
        try:
            buf[lay.t] = t
            for part, value in ((lay.q, q), (lay.tau, tau), (lay.v, v), (lay.a, a)):
                if value is None:
                    buf[part] = 0.0
                    continue
                value = np.asarray(value, dtype=float)
                if value.shape != (nq,):  # a missing joint must not broadcast
                    return self._reject(EVENT_MALFORMED)
                buf[part] = value
            buf[lay.base] = base_vec
        except (TypeError, ValueError):
            return self._reject(EVENT_MALFORMED)
        self._evaluate()
        np.copyto(self._state, self._next)
        values = self._output.tolist()
        bits = int(values[OUTPUT.events])
        names = self._names.get(bits)
        if names is None:
            names = self._names[bits] = event_names(bits)
        names = self._hold(values, names)
        self._last = self._estimate(values, names)
        return self._last

    def _hold(self, values: list, names: tuple[str, ...]) -> tuple[str, ...]:
        """Once an estimate has been valid, never NaN again where it was
        known: a component of ``values`` (the step's output, as a list: it is
        filled in place) the step leaves undetermined (a change reset the
        filter) holds its last finite value, and the returned ``names`` say
        ``held`` (``valid`` is the step's). A component never determined (not
        identifiable from the poses seen) stays NaN. Plain floats: this runs
        at every update."""
        held = self._held
        if held is None:
            if not values[OUTPUT.valid] > 0.5:
                return names
            held = self._held = [math.nan] * len(_HELD)
        filled = False
        for i, k in enumerate(_HELD):
            if math.isfinite(values[k]):
                held[i] = values[k]
            elif math.isfinite(held[i]):
                values[k] = held[i]
                filled = True
        return (*names, "held") if filled else names

    def _reject(self, bit: int) -> PayloadEstimate:
        """A sample the function cannot be fed: run it as all-NaN, rename."""
        self._input[:] = np.nan
        self._evaluate()  # flags it: state unchanged but for n_flagged
        np.copyto(self._state, self._next)
        values = self._output.tolist()
        names = self._hold(values, event_names(bit))
        self._last = self._estimate(values, names)
        return self._last

    @staticmethod
    def _estimate(o: list, names: tuple[str, ...]) -> PayloadEstimate:
        """Build the estimate from an output vector (as a list: cheap slices)."""
        out = OUTPUT
        theta, std = o[out.theta], o[out.std]
        return PayloadEstimate(
            mass=theta[0],
            com=theta[1:],
            mass_std=std[0],
            com_std=std[1:],
            covariance=o[out.covariance],
            identifiable=[x > 0.5 for x in o[out.identifiable]],
            valid=o[out.valid] > 0.5,
            settled=o[out.settled] > 0.5,
            residual_rms=o[out.residual_rms],
            n_samples=int(o[out.n_accepted]),
            n_rejected=int(o[out.n_rejected] + o[out.n_flagged]),
            events=names,
            t=o[out.t],
            extras={
                "test_ratio": o[out.test_ratio],
                "nis": o[out.nis],
                "z": o[out.z],
                "t_change": o[out.t_change],
                "n_flagged": int(o[out.n_flagged]),
                "n_changes": int(o[out.n_changes]),
            },
        )

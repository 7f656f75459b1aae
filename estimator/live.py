"""The online estimator on live servos: :func:`run_live` (``skyscale live``).

At a fixed rate: read every servo (:class:`~estimator.servo_bus.ServoBus`),
decode the registers as :meth:`Recording.from_raw` does (the same datasheet
conversions a saved log gets), and update the
:class:`~estimator.OnlineEstimator`; the joint acceleration is the speed's
backward difference between two complete reads. A read in which a servo
did not answer is handed to the estimator as a flagged sample (its state
untouched) and reported not valid; the log keeps every read: the complete
ones as the recording's samples, the others in ``raw["dropped"]`` with the
bus's reason.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from dynamics import ArmModel

from .online import OnlineEstimator
from .payload_estimate import PayloadEstimate
from .recording import Recording
from .servo_bus import BusSample, ServoBus
from .servo_readings import register_field


@dataclass(frozen=True)
class LiveRun:
    """What :func:`run_live` returns.

    Attributes:
        estimates: One per read, in order (a read without every servo is
            reported ``valid=False``).
        samples: Every :class:`BusSample` read.
        recording: The complete reads decoded (``raw["dropped"]`` lists the
            others with why), or ``None`` if there was none.
    """

    estimates: list
    samples: list
    recording: Recording | None


def run_live(
    bus: ServoBus,
    arm: ArmModel,
    calibration=None,
    *,
    rate: float = 50.0,
    reads: int | None = None,
    duration: float | None = None,
    log: str | Path | None = None,
    report: Callable[[float, PayloadEstimate, BusSample], None] | None = None,
    **options,
) -> LiveRun:
    """Read the bus at ``rate`` [Hz] and estimate (module doc).

    Args:
        bus: The servos, one per joint of ``arm`` in its order.
        arm: The arm. calibration, **options: As :class:`OnlineEstimator`.
        rate: Reads per second [Hz], > 0.
        reads: Stop after this many reads; or
        duration: after this long [s]; neither: until interrupted (Ctrl-C
            ends the run cleanly, and the log is still written).
        log: Write the recording here (:meth:`Recording.save`, atomic).
        report: Called with (t [s], estimate, sample) after each read.

    Raises:
        ValueError: ``rate`` not > 0, or servos that do not match the arm.
    """
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate {rate!r} must be > 0 [Hz]")
    if len(bus.specs) != arm.nq:
        raise ValueError(f"{len(bus.specs)} servos for an arm of {arm.nq} joints")
    estimator = OnlineEstimator(arm, calibration, **options)
    samples, estimates = [], []
    last_good = None  # (t, v) of the last complete read
    period = 1.0 / rate
    start = time.monotonic()
    try:
        while True:
            n = len(samples)
            if reads is not None and n >= reads:
                break
            if duration is not None and n * period >= duration:
                break
            wait = start + n * period - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            sample = bus.read()
            samples.append(sample)
            t = sample.t - start
            if sample.complete:
                row = _decode(bus, [sample], [t])
                v = row.v[0]
                a = (
                    np.zeros_like(v)
                    if last_good is None
                    else ((v - last_good[1]) / (t - last_good[0]))
                )
                if row.saturated.any():  # flagged by the estimator as such
                    estimate = estimator.update_from(row, 0)
                else:
                    estimate = estimator.update(t, row.q[0], row.tau[0], v, a)
                last_good = (t, v)
            else:
                nan = np.full(arm.nq, np.nan)
                estimate = replace(estimator.update(t, nan, nan), valid=False)
            estimates.append(estimate)
            if report is not None:
                report(t, estimate, sample)
    except KeyboardInterrupt:
        pass
    recording = _log(bus, samples, start)
    if recording is not None:
        recording = replace(recording, arm=arm.identity)  # it knows its arm
    if log is not None and recording is not None:
        recording.save(log)
    return LiveRun(estimates, samples, recording)


def _decode(bus: ServoBus, samples, times) -> Recording:
    """The reads as :meth:`Recording.from_raw` decodes them (bad ones dropped)."""
    field = register_field(bus.specs[0].reading)
    return Recording.from_raw(
        np.asarray(times, dtype=float),
        bus.specs,
        np.array([s.ticks for s in samples]),
        speed_register=np.array([s.speed for s in samples]),
        voltage=np.array(
            [np.nanmean(s.voltage) if s.complete else 12.0 for s in samples]
        ),
        on_bad="drop",
        **{field: np.array([s.torque for s in samples])},
    )


def _log(bus: ServoBus, samples, start: float) -> Recording | None:
    good = [k for k, s in enumerate(samples) if s.complete]
    if not good:
        return None
    times = [samples[k].t - start for k in good]
    recording = _decode(bus, [samples[k] for k in good], times)
    # every read is in the log: the incomplete ones listed with the bus's reason
    dropped = [
        (int(k), "bus", "; ".join(e for e in s.errors if e))
        for k, s in enumerate(samples)
        if not s.complete
    ]
    kept = [tuple(row) for row in recording.raw["dropped"]]
    raw = dict(recording.raw)
    raw["dropped"] = np.array(sorted(kept + dropped), dtype=object).reshape(-1, 3)
    return replace(recording, raw=raw)

"""The estimator inside the co-simulation loop: one update per servo read.

The master (:mod:`cosim.fmu.master`) hands each read, as the bus reads it
(a one-sample :class:`~estimator.Recording`), to a loop estimator, and feeds
its latest estimate forward to the UAV's controller. Two of them, one
interface:

* :class:`PythonLoopEstimator`: :class:`~estimator.OnlineEstimator`;
* :class:`FmuLoopEstimator`: the exported estimator FMU
  (:func:`~cosim.fmu.export_fmu`) through :class:`~cosim.fmu.fmu_slave.FmuSlave`.

Both keep every read's estimate (:meth:`arrays`), and :meth:`payload` is the
payload to feed forward (its centre of mass the estimate where determined,
the grasp point where not), by one of two rules:

* ``"estimate"``: the last estimate whose mass the step determined (not a
  value held over a reset) with a std below the estimator's ``valid_std``
  (its own test of a good sample), held between such samples;
* ``"valid"``: the last estimate while the ``valid`` flag is up, which
  adds the flag's hysteresis (``valid_count`` good samples in a row, and
  down again at a detected change): after a grasp it comes 0.5 s later
  (``benchmarks/bench_closed_loop.py``).

Nothing before the first such estimate.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from dynamics import ArmModel, Payload

from .fmu_slave import FmuSlave

#: The estimate fields kept per read (mass [kg], com [m, tool frame], …).
FIELDS = ("mass", "mass_std", "com", "com_std", "valid", "settled")


def sample_inputs(reads) -> tuple[float, np.ndarray]:
    """The last sample of ``reads`` (a Recording) as the estimator FMU takes
    it: its time [s] and its inputs in :func:`~cosim.fmu.estimator_fmu.input_names`
    order (q, tau, v, a, base; v and a zero where ``reads`` has none)."""
    k = len(reads) - 1
    v, a = reads.velocity(k), reads.acceleration(k)
    zero = np.zeros(reads.nq)
    inputs = np.concatenate(
        [
            reads.q[k],
            reads.tau[k],
            zero if v is None else v,
            zero if a is None else a,
            reads.base_vectors()[k],
        ]
    )
    return float(reads.t[k]), inputs


class Kept:
    """Per-read rows, and the payloads to feed forward (module doc).

    Args:
        valid_std: The estimator's ``valid_std`` [kg].
    """

    def __init__(self, valid_std: float) -> None:
        self.rows: dict[str, list] = {k: [] for k in FIELDS}
        self.valid_std = valid_std
        self.fed = {"estimate": Payload(0.0), "valid": Payload(0.0)}

    def keep(
        self, mass, mass_std, com, com_std, valid, settled, determined=True
    ) -> None:
        """Keep one read's estimate; ``determined``: the step determined the
        mass at this read (not a value held over a reset)."""
        for name, value in zip(
            FIELDS, (mass, mass_std, com, com_std, valid, settled), strict=True
        ):
            self.rows[name].append(value)
        if not (determined and math.isfinite(mass) and mass_std < self.valid_std):
            return
        centre = np.where(np.isfinite(com), com, 0.0)  # not determined: grasp
        payload = Payload(max(mass, 0.0), com=centre)
        self.fed["estimate"] = payload
        if valid:
            self.fed["valid"] = payload

    def payload(self, rule: str = "estimate") -> Payload:
        """The payload to feed forward by ``rule`` (``"estimate"``, ``"valid"``)."""
        return self.fed[rule]

    def arrays(self) -> dict[str, np.ndarray]:
        """Every read's estimate: (N,) or (N, 3) arrays, valid/settled 0/1."""
        return {k: np.array(v, dtype=float) for k, v in self.rows.items()}


class PythonLoopEstimator(Kept):
    """:class:`~estimator.OnlineEstimator` in the loop.

    Args:
        arm: The arm. calibration, options: As for the estimator.
    """

    def __init__(self, arm: ArmModel, calibration=None, options=None) -> None:
        from estimator import OnlineEstimator

        estimator = OnlineEstimator(arm, calibration, **dict(options or {}))
        super().__init__(estimator.tuning.valid_std)
        self.estimator = estimator

    def update(self, reads) -> None:
        """The last sample of ``reads`` (a Recording): saturated ones flagged."""
        e = self.estimator.update_from(reads, len(reads) - 1)
        determined = bool(e.identifiable[0])  # a held value is not news
        self.keep(e.mass, e.mass_std, e.com, e.com_std, e.valid, e.settled, determined)

    def close(self) -> None:
        """Nothing to free."""


class FmuLoopEstimator(Kept):
    """The exported estimator FMU in the loop (exported into a temporary
    folder at construction, FMI ``fmi_version``).

    Its outputs hold their last finite value (:mod:`cosim.fmu.estimator_fmu`)
    where the Python estimator reports NaN. A read the bus marks saturated
    is fed as it is: the FMU's own ``saturation`` parameters decide.
    """

    def __init__(
        self,
        arm: ArmModel,
        calibration=None,
        options=None,
        fmi_version: int = 2,
        start_time: float = 0.0,
    ) -> None:
        from .estimator_fmu import export_fmu, input_names

        self._folder = tempfile.TemporaryDirectory(prefix="skyscale-est-")
        path = Path(self._folder.name) / "estimator.fmu"
        options = dict(options or {})
        export_fmu(path, arm, calibration, fmi_version=fmi_version, **options)
        self.slave = FmuSlave(path, "estimator", start_time=start_time)
        super().__init__(float(self.slave.get(["valid_std"])[0]))
        names = input_names(arm.nq)
        outs = ["mass", "mass_std", *(f"com[{j}]" for j in (1, 2, 3))]
        outs += [*(f"com_std[{j}]" for j in (1, 2, 3))]
        self.write = self.slave.writer(names)
        self.read = self.slave.reader(outs)
        self.flags = self.slave.reader(["valid", "settled", "identifiable[1]"])
        self._last_t: float | None = None

    def update(self, reads) -> None:
        """The last sample of ``reads`` (a Recording) as one doStep at its time."""
        t, inputs = sample_inputs(reads)
        self.write(inputs)
        h = 0.0 if self._last_t is None else t - self._last_t
        self.slave.step(t, h)
        self._last_t = t
        out = self.read()
        valid, settled, determined = self.flags()
        self.keep(
            out[0],
            out[1],
            out[2:5],
            out[5:8],
            bool(valid),
            bool(settled),
            bool(determined),
        )

    def close(self) -> None:
        """Free the FMU and its folder."""
        self.slave.close()
        self._folder.cleanup()

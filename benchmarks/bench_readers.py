"""Issue 12's reader targets: ``read_log`` of a 6,000-sample log ≤ 0.1 s, a
batch fit of it ≤ 0.5 s.

``python benchmarks/bench_readers.py`` builds a 6,000-sample JSON log from
the shipped real XL330 log (tests/data/bam-xl330, its first 1,000 entries six
times over, times shifted), and prints the medians of five runs of
:func:`estimator.read_log` and of :meth:`BatchEstimator.fit` on it (the
pendulum arm, centre of mass known). Medians on a shared machine.
"""

from __future__ import annotations

import json
import statistics
import tempfile
import time
import warnings
from pathlib import Path

from bench_xl330 import COLUMNS, ROOT  # the BAM logs' columns, run beside it

from dynamics import ArmModel
from estimator import BatchEstimator, read_log

LOG = ROOT / "tests" / "data" / "bam-xl330" / "sin_sin_kp100.json"


def _median(run, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> None:
    warnings.simplefilter("ignore")  # the bench's 7.3 V is above the XL330's rating
    data = json.loads(LOG.read_text())
    entries = data["entries"][:1000]
    span = entries[-1]["timestamp"] + 0.01
    data["entries"] = [
        {**e, "timestamp": e["timestamp"] + k * span} for k in range(6) for e in entries
    ]
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "log.json"
        path.write_text(json.dumps(data))
        read_log(path, ["XL330"], COLUMNS)  # imports, scipy's filter design
        seconds = _median(lambda: read_log(path, ["XL330"], COLUMNS))
        rec = read_log(path, ["XL330"], COLUMNS)
    print(
        f"read_log, {len(rec)} samples: median {seconds * 1000:.0f} ms "
        "(target ≤ 100 ms)"
    )
    arm = ArmModel.from_urdf(ROOT / "tests" / "data" / "pendulum.urdf", "mount", "tip")
    estimator = BatchEstimator(arm, com=(0.0, 0.0, 0.0))
    estimator.fit(rec)
    seconds = _median(lambda: estimator.fit(rec))
    print(
        f"batch fit, {len(rec)} samples: median {seconds * 1000:.0f} ms "
        "(target ≤ 500 ms)"
    )


if __name__ == "__main__":
    main()

"""Timing helpers shared by the benchmark scripts: medians, and C drivers.

A machine shared with others is noisy: every figure is the median over
batches of the mean time per call within a batch.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from dynamics import BaseMotion

#: The moving base every benchmark times: tilted, turning, accelerating.
BASE = BaseMotion((0.05, 0.1, 0.0, 0.99373), (0.1, 0.2, 0.3), (0, 0.1, 0), (0.5, 0, 1))

#: What every C driver of the benchmarks needs: a monotonic clock [s] and the
#: comparison qsort takes to find a median.
C_CLOCK = r"""
static double now(void) {
  struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}
static int cmp(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b; return (x > y) - (x < y);
}
"""

_DRIVER = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "bench_functions.h"
%(clock)sint main(int argc, char** argv) {
  int batches = atoi(argv[1]), calls = atoi(argv[2]);
  double* per_call = malloc(sizeof(double) * batches);
  volatile double sink = 0;
  %(setup)s
  for (int b = 0; b < batches; ++b) {
    double t0 = now();
    for (int i = 0; i < calls; ++i) {
      %(call)s
    }
    per_call[b] = (now() - t0) / calls;
  }
  qsort(per_call, batches, sizeof(double), cmp);
  printf("%%.6f\n", per_call[batches / 2] * 1e6);
  return sink == 12345.0;
}
"""


def median_us(fn, batches: int, calls: int) -> float:
    """Median over ``batches`` of the mean µs per call of ``fn()``."""
    for _ in range(calls):  # warm-up
        fn()
    per_call = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        per_call.append((time.perf_counter() - t0) / calls)
    return float(np.median(per_call)) * 1e6


def c_array(values) -> str:
    """Numbers as a C initialiser list (NaN as ``NAN``)."""
    return ", ".join("NAN" if np.isnan(x) else repr(float(x)) for x in values)


def c_call_us(
    functions: Sequence[ca.Function], setup: str, call: str, batches: int, calls: int
) -> float | None:
    """Median µs per ``call`` (C statements) of CasADi functions generated as C.

    ``setup`` declares and fills the arguments once; ``call`` runs inside the
    timed loop and should change an input (so nothing is hoisted) and feed
    ``sink``. Returns None without gcc.
    """
    gcc = shutil.which("gcc")
    if gcc is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        gen = ca.CodeGenerator("bench_functions.c", {"with_header": True})
        for function in functions:
            gen.add(function)
        gen.generate(tmp + "/")
        (directory / "driver.c").write_text(
            _DRIVER % {"setup": setup, "call": call, "clock": C_CLOCK}
        )
        exe = directory / "bench"
        sources = [str(directory / "bench_functions.c"), str(directory / "driver.c")]
        subprocess.run(
            [gcc, "-O2", "-I", tmp, *sources, "-o", str(exe), "-lm"], check=True
        )
        out = subprocess.run(
            [str(exe), str(batches), str(calls)],
            capture_output=True,
            text=True,
            check=True,
        )
    return float(out.stdout)


def print_table(doc: str, run) -> None:
    """Command line of a µs benchmark: ``run(batches, calls)`` → name → µs."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--batches", type=int, default=21)
    parser.add_argument("--calls", type=int, default=2000)
    args = parser.parse_args()
    print(f"{'median per call':<40} {'µs':>9}")
    for name, value in run(args.batches, args.calls).items():
        shown = "n/a (no gcc)" if value is None else f"{value:9.3f}"
        print(f"{name:<40} {shown}")

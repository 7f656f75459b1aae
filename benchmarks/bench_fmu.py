"""FMU figures: export time, and doStep of the exported estimator timed in C.

``python benchmarks/bench_fmu.py`` exports the estimator FMU (FMI 2.0 and
3.0) for the paper's arm, timing each export, then loads the FMI 2.0 binary
from a small C driver (dlopen, fmi2Instantiate with calloc/free, the FMI
calling sequence) and times fmi2SetReal of the inputs plus fmi2DoStep per
sample, a held pose with noisy readings and a moving base: the median over
batches of the mean per call, without Python or fmpy in the loop.
Targets (issue 11): doStep ≤ 2 µs, export ≤ 30 s.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import tempfile
import time
import zipfile
from pathlib import Path

from fmpy import read_model_description
from timing import C_CLOCK

from cosim.fmu import export_fmu
from cosim.fmu.build import fmi_headers

_DRIVER = r"""
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s,
                   fmi2String c, fmi2String m, ...) { (void)e; (void)n; (void)s;
                   (void)c; (void)m; }
%(clock)s
#define LOAD(name) name##TYPE* name = (name##TYPE*)dlsym(lib, #name)
int main(int argc, char** argv) {
  void* lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
  int batches = atoi(argv[3]), calls = atoi(argv[4]);
  LOAD(fmi2Instantiate); LOAD(fmi2SetupExperiment);
  LOAD(fmi2EnterInitializationMode); LOAD(fmi2ExitInitializationMode);
  LOAD(fmi2SetReal); LOAD(fmi2GetReal); LOAD(fmi2DoStep); LOAD(fmi2FreeInstance);
  fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
  fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, argv[2], "",
                                    &cb, fmi2False, fmi2False);
  if (!c) return 2;
  fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0);
  fmi2EnterInitializationMode(c);
  fmi2ExitInitializationMode(c);
  /* q[1..2], tau[1..2], v, a, base quat, omega, domega, acc: vr 0..20 */
  fmi2ValueReference vr[21]; double u[21] = {0.785, 0.785, 0.55, 0.35, 0, 0, 0, 0,
      0.05, 0.1, 0.0, 0.99373, 0.1, 0.2, 0.3, 0, 0.1, 0, 0.5, 0, 1};
  for (int i = 0; i < 21; i++) vr[i] = i;
  double* per_call = malloc(sizeof(double) * batches);
  double t = 0, sink = 0; fmi2ValueReference mass_vr = atoi(argv[5]);
  unsigned seed = 1;
  for (int b = 0; b < batches; ++b) {
    double t0 = now();
    for (int i = 0; i < calls; ++i) {
      seed = seed * 1103515245u + 12345u;  /* reading noise, ~1 mN·m */
      u[2] = 0.55 + 1e-3 * ((double)(seed >> 16 & 0x7fff) / 16384.0 - 1.0);
      fmi2SetReal(c, vr, 21, u);
      fmi2DoStep(c, t, 0.02, fmi2True);
      t += 0.02;
    }
    per_call[b] = (now() - t0) / calls;
    double m; fmi2GetReal(c, &mass_vr, 1, &m); sink += m;
  }
  qsort(per_call, batches, sizeof(double), cmp);
  printf("%.6f %.6f\n", per_call[batches / 2] * 1e6, sink);
  fmi2FreeInstance(c);
  return 0;
}
"""


def _time_dostep(fmu: Path, batches: int, calls: int) -> float:
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    assert vr["q[1]"] == 0 and vr["base_acc[3]"] == 20  # the driver's layout
    with tempfile.TemporaryDirectory() as tmp:
        with zipfile.ZipFile(fmu) as archive:
            binary = next(n for n in archive.namelist() if n.endswith(".so"))
            archive.extract(binary, tmp)
        driver = Path(tmp) / "driver.c"
        driver.write_text(_DRIVER.replace("%(clock)s", C_CLOCK))
        exe = Path(tmp) / "driver"
        subprocess.run(
            ["gcc", "-O2", f"-I{fmi_headers()}", str(driver), "-o", str(exe), "-ldl"],
            check=True,
        )
        out = subprocess.run(
            [
                str(exe),
                str(Path(tmp) / binary),
                md.guid,
                str(batches),
                str(calls),
                str(vr["mass"]),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
    return float(out.stdout.split()[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, default=21)
    parser.add_argument("--calls", type=int, default=5000)
    parser.add_argument("--exports", type=int, default=3, help="exports per version")
    args = parser.parse_args()
    if shutil.which("gcc") is None:
        raise SystemExit("needs gcc")
    with tempfile.TemporaryDirectory() as tmp:
        for version in (2, 3):
            seconds = []
            for k in range(args.exports):
                t0 = time.perf_counter()
                export_fmu(Path(tmp) / f"e{version}_{k}.fmu", fmi_version=version)
                seconds.append(time.perf_counter() - t0)
            print(
                f"export FMI {version}.0, median of {args.exports}: "
                f"{statistics.median(seconds):7.2f} s   (target ≤ 30 s)"
            )
        us = _time_dostep(Path(tmp) / "e2_0.fmu", args.batches, args.calls)
        print(
            f"fmi2SetReal(21 inputs) + fmi2DoStep, median per call: {us:7.3f} µs   "
            "(target ≤ 2 µs)"
        )


if __name__ == "__main__":
    main()

"""The flight side needs no Drake: with ``pydrake`` unimportable, the model,
the estimators and the FMU export work, and a command that simulates says
which extra to install instead of a traceback."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

#: Run first in the child: every ``pydrake`` import fails, as without Drake.
BLOCK = """
import importlib.abc, sys

class _NoDrake(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "pydrake" or name.startswith("pydrake."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, _NoDrake())
"""


def _run(code: str, tmp_path) -> subprocess.CompletedProcess:
    script = BLOCK + textwrap.dedent(code)
    return subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )


@pytest.mark.slow  # a child interpreter that compiles an FMU
def test_the_flight_side_runs_without_drake(tmp_path):
    done = _run(
        """
        import numpy as np
        from dynamics import ArmModel, Payload
        from estimator import BatchEstimator, OnlineEstimator, Recording
        from cosim.fmu import export_fmu

        arm = ArmModel.from_urdf()
        q = np.repeat(np.radians([(45, 45), (30, 60)]), 20, axis=0)
        tau = np.array([arm.joint_torques(x, payload=Payload(0.2)) for x in q])
        rec = Recording(t=np.arange(len(q)) / 50, q=q, tau=tau)
        fit = BatchEstimator(arm, com=(0, 0, 0), noise_std=0.005).fit(rec)
        online = OnlineEstimator(arm, noise_std=0.005, com=(0, 0, 0)).run(rec)
        export_fmu("estimator.fmu", arm)
        print(round(fit.mass, 3), round(online[-1].mass, 3))
        print(sorted(m for m in sys.modules if "drake" in m))
        """,
        tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["0.2 0.2", "[]"]
    assert (tmp_path / "estimator.fmu").stat().st_size > 0


def test_a_simulating_command_names_the_extra(tmp_path):
    done = _run(
        """
        from cosim.cli import main
        raise SystemExit(main(["demo", "--quick", "--out", "out"]))
        """,
        tmp_path,
    )
    assert done.returncode == 2
    assert "skyscale[sim]" in done.stderr and "Traceback" not in done.stderr

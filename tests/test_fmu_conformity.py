"""skyscale's FMUs against a second validator: fmu-manipulation-toolbox.

fmpy's validate_fmu is checked in test_estimator_fmu.py and test_uav_fmu.py;
``fmutool -check`` is another reading of the standard (its generic
conformity checks and its semantic checks of FMI 2.0 and 3.0), so that the
FMUs follow FMI rather than one tool's tolerance.
"""

from __future__ import annotations

import shutil
import subprocess

import pytest

from cosim.fmu import export_fmu, export_uav_fmu

pytestmark = pytest.mark.slow  # compiles four FMUs


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["estimator", "uav"])
def test_fmutool_finds_the_fmus_compliant(kind, version, tmp_path):
    fmutool = shutil.which("fmutool")
    assert fmutool, "fmu-manipulation-toolbox (the test extras) gives fmutool"
    export = export_fmu if kind == "estimator" else export_uav_fmu
    path = export(tmp_path / f"{kind}.fmu", fmi_version=version)
    result = subprocess.run(
        [fmutool, "-input", str(path), "-check"],
        capture_output=True,
        text=True,
        check=False,
    )
    log = result.stdout + result.stderr
    assert result.returncode == 0, log
    assert f"seems to be compliant with FMI-{version}.0" in log, log
    assert f"No semantic error against the FMI-{version} standard" in log, log
    assert "ERROR" not in log and "WARNING" not in log, log

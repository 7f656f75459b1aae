"""The closed loop: the UAV flies with the estimate (``skyscale demo --uav``).

skyscale's own UAV FMU (:func:`~cosim.fmu.export_uav_fmu`) hovers with the
paper's arm at POS(45, 45); at ``t = hover`` the gripper takes
``payload`` [kg]. The master (:mod:`cosim.fmu.master`) runs the same
scenario once per feed-forward, telling the UAV's controller what hangs at
the mount: the arm alone (``"arm"``: no estimate), the arm plus the online
estimate (``"estimate"``: its last good sample; ``"valid"``: only while
its valid flag is up), or the arm plus the true payload (``"true"``).

Each run's figures of merit, after the grasp: the altitude error (the mount
point's height against the setpoint) as its peak and RMS [m], and the tilt
(the angle between the body's z axis and the vertical) as its peak and RMS
[rad].
"""

from __future__ import annotations

import csv
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dynamics import ArmModel
from dynamics.atomic_file import atomic_write

from ..scenario import Scenario, Stage
from .master import CosimResult, run_cosimulation
from .uav_coupling import UavCoupling
from .uav_fmu import export_uav_fmu

#: The feed-forwards compared, in the table's order.
MODES = ("arm", "valid", "estimate", "true")
#: The paper's series-B pose [°].
POSE = (45.0, 45.0)


def _names(group: str, n: int) -> list[str]:
    return [f"{group}[{i}]" for i in range(1, n + 1)]


def uav_coupling(path: str | Path, step: float = 0.002) -> UavCoupling:
    """Every motion output of skyscale's UAV FMU mapped, every arm input fed."""
    return UavCoupling(
        str(path),
        motion={
            "position": _names("position", 3),
            "velocity": _names("velocity", 3),
            "acceleration": _names("acc", 3),
            "quat": _names("quat", 4),
            "omega": _names("omega", 3),
            "domega": _names("domega", 3),
        },
        inputs={
            "wrench": _names("wrench", 6),
            "payload_mass": ["payload_mass"],
            "payload_com": _names("payload_com", 3),
        },
        step=step,
    )


def grasp_scenario(
    payload: float = 0.3, hover: float = 3.0, held: float = 5.0
) -> Scenario:
    """Hover empty for ``hover`` [s], then hold ``payload`` [kg] for ``held``."""
    return Scenario(
        "closed loop",
        (
            Stage("hover", hover, POSE),
            Stage(f"grasp {payload:g} kg", held, POSE, payload_mass=payload),
        ),
    )


@dataclass(frozen=True)
class LoopRun:
    """One feed-forward's run and its figures of merit after the grasp.

    Attributes:
        mode: The feed-forward (:data:`MODES`).
        result: The master's :class:`~cosim.fmu.master.CosimResult`.
        altitude_peak, altitude_rms: Altitude error [m].
        tilt_peak, tilt_rms: Tilt [rad].
        seconds: Wall time of the run [s].
    """

    mode: str
    result: CosimResult
    altitude_peak: float
    altitude_rms: float
    tilt_peak: float
    tilt_rms: float
    seconds: float


def tilt(base: np.ndarray) -> np.ndarray:
    """Angle between the mount's z axis and the vertical [rad], per row of
    :meth:`~dynamics.BaseMotion.as_vector` rows (quaternion x, y, z, w):
    cos θ = 1 − 2 (x² + y²)."""
    cos = 1.0 - 2.0 * (base[:, 0] ** 2 + base[:, 1] ** 2)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def figures_of_merit(
    result: CosimResult, t_grasp: float, setpoint: float
) -> tuple[float, float, float, float]:
    """(altitude peak, altitude RMS [m], tilt peak, tilt RMS [rad]) after
    ``t_grasp`` [s], the altitude against ``setpoint`` [m]."""
    uav = result.uav
    after = uav["t"] >= t_grasp
    error = uav["position"][after, 2] - setpoint
    angle = tilt(uav["base"][after])
    rms = math.sqrt(float(np.mean(error**2)))
    return (
        float(np.abs(error).max()),
        rms,
        float(angle.max()),
        math.sqrt(float(np.mean(angle**2))),
    )


def run_closed_loop(
    *,
    payload: float = 0.3,
    modes: Sequence[str] = MODES,
    calibration=None,
    noise_std=None,
    estimator: str = "python",
    step: float = 0.002,
    seed: int = 0,
    hover: float = 3.0,
    held: float = 5.0,
    progress: Callable[[str], None] | None = None,
) -> list[LoopRun]:
    """The grasp under each feed-forward of ``modes``.

    Args:
        payload: The grasped mass [kg].
        modes: Feed-forwards (:data:`MODES`).
        calibration: The estimator's servo calibration (default: fitted on
            the evaluation's calibration runs, as ``skyscale demo``).
        noise_std: The estimator's torque noise [N·m] (default: the
            calibration's ``noise_std``).
        estimator: ``"python"`` or ``"fmu"`` (the exported FMU).
        step: Coupling step [s]. seed: Servo noise seed.
        hover, held: Stage lengths [s].
        progress: Called with one line per run.
    """
    from ..evaluation import fit_calibration

    arm = ArmModel.from_urdf()
    if calibration is None:
        calibration = fit_calibration(arm)
    noise = calibration.noise_std if noise_std is None else noise_std
    options = {"noise_std": noise, "com": (0.0, 0.0, 0.0)}
    scenario = grasp_scenario(payload, hover, held)
    runs = []
    with tempfile.TemporaryDirectory(prefix="skyscale-loop-") as tmp:
        coupling = uav_coupling(export_uav_fmu(Path(tmp) / "uav.fmu"), step)
        for mode in modes:
            started = time.perf_counter()
            result = run_cosimulation(
                scenario,
                coupling,
                arm=arm,
                estimator=None if mode in ("arm", "true") else estimator,
                calibration=calibration,
                estimator_options=options,
                seed=seed,
                feed_forward=mode,
            )
            seconds = time.perf_counter() - started
            setpoint = float(result.uav["position"][0, 2])  # starts there
            merit = figures_of_merit(result, hover, setpoint)
            runs.append(LoopRun(mode, result, *merit, seconds))
            if progress is not None:
                progress(
                    f"{mode:<9} altitude peak {merit[0] * 1000:6.1f} mm, "
                    f"tilt peak {math.degrees(merit[2]):5.2f}° ({seconds:.1f} s)"
                )
    return runs


def write_closed_loop(runs: Sequence[LoopRun], out_dir: str | Path) -> list[Path]:
    """``closed_loop.csv`` (the figures of merit) and ``closed_loop.png``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out_dir)
    table = out / "closed_loop.csv"
    with atomic_write(table, newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            [
                "feed_forward",
                "altitude_peak_mm",
                "altitude_rms_mm",
                "tilt_peak_deg",
                "tilt_rms_deg",
            ]
        )
        for r in runs:
            writer.writerow(
                [
                    r.mode,
                    f"{r.altitude_peak * 1000:.1f}",
                    f"{r.altitude_rms * 1000:.1f}",
                    f"{math.degrees(r.tilt_peak):.2f}",
                    f"{math.degrees(r.tilt_rms):.2f}",
                ]
            )
    fig = Figure(figsize=(8, 6))
    FigureCanvasAgg(fig)
    height, angle = fig.subplots(2, 1, sharex=True)
    for r in runs:
        uav = r.result.uav
        z0 = uav["position"][0, 2]
        height.plot(uav["t"], (uav["position"][:, 2] - z0) * 1000, label=r.mode)
        angle.plot(uav["t"], np.degrees(tilt(uav["base"])), label=r.mode)
    height.set_ylabel("altitude error [mm]")
    angle.set_ylabel("tilt [°]")
    angle.set_xlabel("time [s] (the grasp at the end of hover)")
    height.set_title("hover, grasp at POS(45, 45): what the UAV's controller is told")
    height.legend(title="feed-forward", fontsize=8)
    for ax in (height, angle):
        ax.grid(True, alpha=0.3)
    figure = out / "closed_loop.png"
    with atomic_write(figure, "wb") as f:
        fig.savefig(f, dpi=110, format="png")
    return [table, figure]

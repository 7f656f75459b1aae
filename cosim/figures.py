"""Figures like the paper's Figures 6–9: mass over time, per run.

:func:`plot_run` draws one run: the paper's direct mass and its running
averages, skyscale's online estimate with its ±2σ band, the true mass, and the
stage changes. Drawn on a bare :class:`~matplotlib.figure.Figure` with the Agg
canvas: no display, no pyplot state shared between calls.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dynamics.atomic_file import atomic_write
from estimator import PaperRun, PayloadEstimate, Recording

from .scenario import Scenario

#: Resolution of the saved PNG [dots per inch].
DPI = 110
#: Size of the figure [inch].
SIZE = (10.0, 5.5)
#: Colours of the paper's running averages, by window [samples].
AVERAGE_COLOURS = {10: "tab:orange", 20: "tab:red", 30: "tab:purple"}


def mass_limits(truth_max: float) -> tuple[float, float]:
    """Y-range of a run's figure [kg] for a largest true mass ``truth_max`` [kg].

    ``[−0.1, 1.5 · truth_max + 0.1]``: the estimates' spikes (the direct
    mass at a grasp, the online filter's first samples) must not squash the
    rest of the figure.
    """
    return -0.1, 1.5 * max(float(truth_max), 0.0) + 0.1


def _stage_label(stage) -> str:
    """A stage's label in the y axis's unit (kg), with its base motion."""
    label = f"{stage.payload_mass:.3g} kg"
    base = stage.base
    if base is not None and hasattr(base, "frequency"):
        label += f", {base.frequency:g} Hz ±{base.amplitude * 100:g} cm"
    return label


def _title(name: str, scenario: Scenario) -> str:
    """The run and its experiment; the pose where every stage holds one."""
    poses = {tuple(s.pose_deg) for s in scenario.stages}
    title = f"{name}: {scenario.name}"
    if len(poses) == 1 and "POS(" not in scenario.name:
        (pose,) = poses
        title += f" at POS({', '.join(f'{a:g}' for a in pose)})"
    return title


def _online_arrays(estimates: Sequence[PayloadEstimate]):
    """Online mass and its std per sample (N,) [kg], NaN where missing."""
    mass = np.array([e.mass for e in estimates], dtype=float)
    std = np.array([e.mass_std for e in estimates], dtype=float)
    return mass, std


def plot_run(
    path,
    name: str,
    scenario: Scenario,
    recording: Recording,
    paper_run: PaperRun,
    online_estimates: Sequence[PayloadEstimate],
    batch: Sequence[tuple[float, float]] | None = None,
) -> Path:
    """Draw one run as the paper's Figures 6–9 do and save it as a PNG.

    Time [s] on x, mass [kg] on y: the paper algorithm's direct mass (thin)
    and its running averages (every window of ``paper_run.averages``),
    skyscale's online estimate with a ±2σ band (samples with a NaN mass or
    std are left out), the true mass (dashed step line, from
    ``recording.truth["mass"]``), and a vertical line, labelled with the
    stage's name, at every stage start.

    Args:
        path: The PNG file to write.
        name: The run's name, the title.
        scenario: The scenario the recording was simulated from (its stages'
            starts [s] and names).
        recording: The simulated recording; ``t`` [s] and ``truth["mass"]``
            [kg] are used.
        paper_run: :meth:`PaperEstimator.run` on ``recording``.
        online_estimates: :meth:`OnlineEstimator.run` on ``recording``, one
            per sample.
        batch: The batch fit per stage, (mass, std) [kg] (NaN: none), drawn
            as a level with its ±2σ over the stage.

    Returns: ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: The inputs do not have one value per sample.
        OSError: The file cannot be written.
    """
    path = Path(path)
    t = np.asarray(recording.t, dtype=float)
    truth = np.asarray(recording.truth["mass"], dtype=float)
    online, online_std = _online_arrays(online_estimates)
    if not (len(paper_run.t) == len(online) == len(truth) == len(t)):
        raise ValueError(
            f"{len(t)} samples, but {len(paper_run.t)} paper outputs, "
            f"{len(online)} online estimates and {len(truth)} true masses"
        )

    fig = Figure(figsize=SIZE, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(
        paper_run.t, paper_run.mass, lw=0.6, color="0.55", label="paper: direct mass"
    )
    for window, average in paper_run.averages.items():
        ax.plot(
            paper_run.t,
            average,
            lw=1.1,
            color=AVERAGE_COLOURS.get(window),
            label=f"paper: running average of {window}",
        )
    lo, hi = online - 2 * online_std, online + 2 * online_std
    finite = np.isfinite(lo) & np.isfinite(hi)
    ax.fill_between(
        t,
        np.where(finite, lo, 0.0),
        np.where(finite, hi, 0.0),
        where=finite,
        color="tab:blue",
        alpha=0.2,
        lw=0,
        label="skyscale online ±2σ",
    )
    ax.plot(t, online, lw=1.6, color="tab:blue", label="skyscale online")
    if batch is not None:
        ends = [*scenario.starts[1:], float(scenario.duration)]
        first = True
        for start, end, (mass, std) in zip(scenario.starts, ends, batch, strict=True):
            if not np.isfinite(mass):
                continue
            ax.plot(
                [start, end],
                [mass, mass],
                lw=2.0,
                color="tab:green",
                label="skyscale batch fit ±2σ" if first else None,
            )
            if np.isfinite(std):
                ax.fill_between(
                    [start, end],
                    mass - 2 * std,
                    mass + 2 * std,
                    color="tab:green",
                    alpha=0.15,
                    lw=0,
                )
            first = False
    ax.plot(
        t, truth, "--", drawstyle="steps-post", lw=1.4, color="k", label="true mass"
    )

    label_y = ax.get_xaxis_transform()  # x in data [s], y in axes fraction
    for start, stage in zip(scenario.starts, scenario.stages, strict=True):
        ax.axvline(start, color="0.3", lw=0.8, ls=":")
        ax.text(
            start,
            0.98,
            f" {_stage_label(stage)}",
            transform=label_y,
            va="top",
            ha="left",
            fontsize=9,
            color="0.2",
        )

    ax.set_xlim(0.0, max(float(scenario.duration), float(t[-1]) if t.size else 0.0))
    truth_max = float(np.nanmax(truth)) if truth.size else 0.0
    ax.set_ylim(*mass_limits(truth_max))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("mass [kg]")
    ax.set_title(_title(name, scenario))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, 0.92), fontsize=8, ncol=2)
    with atomic_write(path, "wb") as f:
        fig.savefig(f, dpi=DPI, format=Path(path).suffix.lstrip(".") or "png")
    fig.clear()  # a bare Figure is not in pyplot's registry: nothing to close
    return path

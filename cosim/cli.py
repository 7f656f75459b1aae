"""The ``skyscale`` command line.

``skyscale model`` summarises an arm and tabulates its static joint torques
at the paper's poses, with and without a payload; ``skyscale fit`` estimates
the payload of a saved :class:`estimator.Recording`; ``skyscale calibrate
RUN.npz ... -o CAL.json`` fits servo calibrations from recordings with known
payloads (an output never replaces an input or a file of another kind:
:mod:`cosim.output_files`); ``skyscale export-fmu OUT.fmu`` and ``skyscale
export-uav-fmu OUT.fmu`` write the estimator and the UAV as FMUs
(:mod:`cosim.fmu`); ``skyscale demo`` simulates the paper's six
runs and writes tables and figures (:mod:`cosim.demo`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml

from dynamics import ArmModel, DynamicsError, Payload
from dynamics.atomic_file import atomic_write
from estimator import (
    FRICTION_FAMILIES,
    BatchEstimator,
    CalibrationResult,
    EstimatorError,
    Recording,
    calibrate,
)

from .exceptions import CosimError
from .output_files import check_output

#: Said where a command needs the simulator and Drake is not installed.
DRAKE_MISSING = (
    "this command simulates in Drake, which is not installed: "
    "python -m pip install 'skyscale[sim]' (in a clone: '.[sim]')"
)

#: The paper's experiment poses, POS(joint 1 [°], joint 2 [°]).
PAPER_POSES = ((0.0, 90.0), (45.0, 45.0), (90.0, 0.0))


def _numbers(text: str, count: int | None, words: str) -> tuple[float, ...]:
    """Comma-separated numbers for argparse; ``count`` of them if given."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if not values or (count is not None and len(values) != count):
        raise argparse.ArgumentTypeError(f"{text!r} is not {words}")
    return values


def _pose(text: str) -> tuple[float, ...]:
    return _numbers(text, None, "comma-separated degrees, e.g. 45,45")


def model_report(
    arm: ArmModel, poses_deg: Sequence[Sequence[float]], payload_mass: float
) -> str:
    """The text ``skyscale model`` prints: the arm and its static torques.

    Args:
        arm: The arm.
        poses_deg: Joint angles of each pose [°], nq per pose.
        payload_mass: Point mass at the tool frame for the loaded columns [kg].
    """
    lines = [repr(arm), f"  from {arm.chain.source}"]
    limits = zip(arm.joint_names, arm.lower_limits, arm.upper_limits, strict=True)
    for name, lo, hi in limits:
        lines.append(
            f"  {name:<12} limits [{np.degrees(lo):7.1f}°, {np.degrees(hi):6.1f}°]"
        )
    model = arm.model
    for i in range(2, model.njoints):
        body = model.inertias[i]
        lines.append(
            f"  moved by {model.names[i]:<12} {body.mass * 1000:8.2f} g, "
            f"CoM {np.round(body.lever * 1000, 2)} mm (joint frame)"
        )
    arm_mass = arm.composite_inertia(np.zeros(arm.nq)).mass
    lines.append(
        f"  arm mass {arm_mass * 1000:.1f} g; rigid on the mount (loads no joint) "
        f"{arm.mount_inertia.mass * 1000:.1f} g"
    )
    payload = Payload(payload_mass)
    header = "  ".join(
        f"{n + ' ' + label:>22}"
        for n in arm.joint_names
        for label in ("empty", f"+{payload_mass:g} kg")
    )
    lines += ["", "Static joint torques in hover [N·m]", f"{'pose [°]':<18}{header}"]
    for pose in poses_deg:
        q = np.radians(pose)
        empty = arm.joint_torques(q)
        loaded = arm.joint_torques(q, payload=payload)
        pairs = zip(empty, loaded, strict=True)
        cells = "  ".join(f"{x:22.4f}" for pair in pairs for x in pair)
        label = "POS(" + ", ".join(f"{p:g}" for p in pose) + ")"
        lines.append(f"{label:<18}{cells}")
    return "\n".join(lines)


def _cmd_model(args: argparse.Namespace) -> int:
    arm = _arm(args)
    if args.pose:
        poses = args.pose
    elif arm.nq == len(PAPER_POSES[0]):
        poses = PAPER_POSES
    else:
        poses = [tuple([0.0] * arm.nq)]
    for pose in poses:
        if len(pose) != arm.nq:
            print(
                f"skyscale: pose {pose} has {len(pose)} angles, arm has {arm.nq}",
                file=sys.stderr,
            )
            return 2
        angles = np.radians(pose)
        for name, x, lo, hi in zip(
            arm.joint_names, angles, arm.lower_limits, arm.upper_limits, strict=True
        ):
            if not lo - 1e-9 <= x <= hi + 1e-9:
                raise ValueError(
                    f"--pose {','.join(f'{p:g}' for p in pose)}: {name} at "
                    f"{np.degrees(x):g}° is outside its limits "
                    f"[{np.degrees(lo):g}°, {np.degrees(hi):g}°] (the URDF's)"
                )
    print(model_report(arm, poses, args.payload))
    return 0


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("skyscale")
    except PackageNotFoundError:  # run from a checkout that is not installed
        return "unknown (not installed)"


def estimate_fields(estimate) -> dict:
    """A :class:`PayloadEstimate` as plain fields with their units in the
    names (``skyscale fit --json``/``--csv``); NaN (not identifiable) is
    ``None``."""

    def number(x):
        x = float(x)
        return x if np.isfinite(x) else None

    out = {"mass_kg": number(estimate.mass), "mass_std_kg": number(estimate.mass_std)}
    for axis, c, s in zip("xyz", estimate.com, estimate.com_std, strict=True):
        out[f"com_{axis}_m"] = number(c)
        out[f"com_{axis}_std_m"] = number(s)
    out["valid"] = bool(estimate.valid)
    out["n_samples"] = int(estimate.n_samples)
    out["n_rejected"] = int(estimate.n_rejected)
    out["residual_rms_Nm"] = number(estimate.residual_rms)
    return out


def estimate_report(estimate) -> str:
    """The text ``skyscale fit`` prints for a :class:`PayloadEstimate`."""
    rows = [("mass [kg]", estimate.mass, estimate.mass_std)]
    rows += [
        (f"c{axis} [m, tool frame]", c, s)
        for axis, c, s in zip("xyz", estimate.com, estimate.com_std, strict=True)
    ]
    lines = [f"{'':<22}{'estimate':>12}{'std':>12}"]
    for name, value, std in rows:
        if np.isnan(value):
            lines.append(f"{name:<22}{'not identifiable':>24}")
        else:
            lines.append(f"{name:<22}{value:12.5f}{std:12.5f}")
    lines.append(
        f"valid {estimate.valid}, {estimate.n_samples} samples used, "
        f"{estimate.n_rejected} rejected, residual RMS {estimate.residual_rms:.4g} N·m"
    )
    return "\n".join(lines)


def _arm(args: argparse.Namespace) -> ArmModel:
    return ArmModel.from_urdf(args.urdf, mount_frame=args.mount, tool_frame=args.tool)


def _cmd_fit(args: argparse.Namespace) -> int:
    arm = _arm(args)
    calibration = (
        None if args.calibration is None else CalibrationResult.load(args.calibration)
    )
    estimator = BatchEstimator(
        arm, calibration, noise_std=args.noise_std, loss=args.loss, com=args.com
    )
    recording = _recording(args.recording, args)
    if args.start is not None or args.stop is not None:
        start = -np.inf if args.start is None else args.start
        stop = np.inf if args.stop is None else args.stop
        recording = recording.between(start, stop)
        if len(recording) == 0:
            raise ValueError(f"--start/--stop: no samples in [{start}, {stop}) s")
    if args.segments:
        parts = estimator.fit_segments(recording)
        for start, stop, part in parts:
            fields = {"t_start_s": start, "t_stop_s": stop, **estimate_fields(part)}
            if args.json:
                print(json.dumps(fields))
            else:
                print(f"[{start:.2f}, {stop:.2f}) s:\n{estimate_report(part)}")
        return 0 if parts and all(p.valid for _, _, p in parts) else 1
    estimate = estimator.fit(recording)
    fields = estimate_fields(estimate)
    if args.json:
        print(json.dumps(fields, indent=2))
    elif args.csv:
        print(",".join(fields))
        print(",".join("" if v is None else str(v) for v in fields.values()))
    else:
        print(estimate_report(estimate))
    return 0 if estimate.valid else 1  # a script must not fly an invalid one


#: What a ``--columns`` file may hold (estimator.read_log's arguments).
_COLUMN_FILE_KEYS = ("columns", "units", "cutoff")


def _recording(path: str, args: argparse.Namespace) -> Recording:
    """A saved recording (.npz), or a CSV/JSON servo log read by
    :func:`estimator.read_log` with ``--servos`` and ``--columns``."""
    if getattr(args, "columns", None) is None:
        if Path(path).suffix.lower() == ".csv":
            raise ValueError(f"{path}: a CSV log needs --servos and --columns")
        return Recording.load(path)  # says what a JSON file that is none is
    from estimator import read_log

    if args.servos is None:
        raise ValueError(f"{path}: a CSV or JSON log needs --servos and --columns")
    spec = yaml.safe_load(Path(args.columns).read_text())
    if not isinstance(spec, dict) or "columns" not in spec:
        raise ValueError(
            f"{args.columns}: needs a 'columns' mapping (estimator.read_log's fields)"
        )
    unknown = set(spec) - set(_COLUMN_FILE_KEYS)
    if unknown:
        raise ValueError(
            f"{args.columns}: unknown keys {sorted(unknown)} "
            f"(known: {', '.join(_COLUMN_FILE_KEYS)})"
        )
    options = {"cutoff": float(spec["cutoff"])} if "cutoff" in spec else {}
    servos = [s.strip() for s in args.servos.split(",")]
    return read_log(path, servos, spec["columns"], spec.get("units"), **options)


def _add_log_options(parser: argparse.ArgumentParser, servos: bool = True) -> None:
    if servos:
        parser.add_argument(
            "--servos",
            default=None,
            help="the joints' servos, comma-separated (e.g. MX-28,AX-18A; any "
            "case): needed to read a CSV or JSON log",
        )
    parser.add_argument(
        "--columns",
        default=None,
        help="YAML file mapping a CSV/JSON log's columns: 'columns' (t, q, v, "
        "a, load | current | pwm, voltage), optional 'units' and 'cutoff' "
        "(estimator.read_log)",
    )


def _cmd_calibrate(args: argparse.Namespace) -> int:
    out = check_output(args.output, "calibration", args.recordings)
    arm = _arm(args)
    servos = (
        None if args.servos is None else [s.strip() for s in args.servos.split(",")]
    )
    recordings = [_recording(path, args) for path in args.recordings]
    if args.window is not None:
        start, stop = args.window
        recordings = [r.between(start, stop) for r in recordings]
    payloads = None
    if args.masses is not None:
        if len(args.masses) != len(recordings):
            raise ValueError(
                f"--masses: {len(args.masses)} masses for {len(recordings)} recordings"
            )
        payloads = list(args.masses)
    result = calibrate(
        arm,
        recordings,
        payloads,
        servos=servos,
        moving=args.moving,
        transient=args.transient,
        friction=args.friction,
    )
    for name, cal in result.calibrations.items():
        gain_error = "" if cal.gain_std is None else f" ± {100 * cal.gain_std:.1f} %"
        extra = f"  load friction {cal.load_friction:.3f}" if cal.load_friction else ""
        if cal.stribeck:
            extra += (
                f"  stribeck {cal.stribeck:.4f} N·m at {cal.stribeck_speed:.2f} rad/s"
            )
        print(
            f"{name:<12} gain {cal.gain:.4f}{gain_error}  direction "
            f"{cal.direction:+d}  offset {cal.offset:+.4f} N·m  friction "
            f"±{cal.friction:.4f} N·m  coulomb {cal.coulomb:.4f} N·m  damping "
            f"{cal.damping:.4f} N·m·s/rad{extra}"
        )
    print(f"cross-validated RMS error per joint [N·m]: {np.round(result.cv_rms, 5)}")
    result.save(out)
    print(f"wrote {out}")
    return 0


def _com(text: str) -> tuple[float, ...]:
    return _numbers(text, 3, "a centre of mass X,Y,Z [m, tool frame], e.g. 0,0,0")


def _masses(text: str) -> tuple[float, ...]:
    values = _numbers(text, None, "masses [kg], comma-separated, e.g. 0,0.138")
    if any(not (v >= 0 and np.isfinite(v)) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: masses must be finite and ≥ 0")
    return values


def _window(text: str) -> tuple[float, float]:
    try:
        start, stop = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not START:STOP [s]") from None
    if not stop > start:
        raise argparse.ArgumentTypeError(f"{text!r}: STOP must be after START")
    return start, stop


def _seed(text: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if seed < 0:
        raise argparse.ArgumentTypeError(f"{seed}: must be ≥ 0")
    return seed


def _add_com_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--com",
        type=_com,
        default=None,
        help="known payload centre of mass X,Y,Z [m, tool frame], e.g. 0,0,0 "
        "(the object centred on the grasp point): only the mass is estimated "
        "(default: estimated)",
    )


def _cmd_live(args: argparse.Namespace) -> int:
    from estimator.live import run_live
    from estimator.servo_bus import ServoBus

    out = None if args.log is None else check_output(args.log, "recording")
    arm = _arm(args)
    calibration = (
        None if args.calibration is None else CalibrationResult.load(args.calibration)
    )
    servos = [s.strip() for s in args.servos.split(",")]
    try:
        ids = [int(i) for i in args.ids.split(",")]
    except ValueError:
        raise ValueError(f"--ids {args.ids!r}: servo ids, e.g. 1,2") from None
    if len(ids) != len(servos):
        raise ValueError(f"--ids {args.ids!r}: one id per servo ({len(servos)})")
    options = {} if args.noise_std is None else {"noise_std": args.noise_std}
    if args.com is not None:
        options["com"] = args.com

    def report(t, estimate, sample) -> None:
        missing = "; ".join(e for e in sample.errors if e)
        print(
            f"{t:8.2f} s  mass {estimate.mass:8.4f} kg ± {estimate.mass_std:.4f}  "
            f"valid {estimate.valid!s:<5}" + (f"  ({missing})" if missing else ""),
            flush=True,
        )

    with ServoBus(args.port, servos, ids, args.baud) as bus:
        run = run_live(
            bus,
            arm,
            calibration,
            rate=args.rate,
            reads=args.reads,
            duration=args.duration,
            log=out,
            report=report,
            **options,
        )
    if out is not None and run.recording is not None:
        print(f"wrote {out} ({len(run.samples)} reads)")
    return 0


def _cmd_export_fmu(args: argparse.Namespace) -> int:
    from .fmu import export_fmu  # fmpy's headers and the C compiler

    inputs = [] if args.calibration is None else [args.calibration]
    out = check_output(args.output, "fmu", inputs)
    arm = _arm(args)
    calibration = (
        None if args.calibration is None else CalibrationResult.load(args.calibration)
    )
    options = {} if args.noise_std is None else {"noise_std": args.noise_std}
    path = export_fmu(
        out, arm, calibration, fmi_version=args.fmi_version, com=args.com, **options
    )
    print(f"wrote {path} (FMI {args.fmi_version}.0 co-simulation, {arm.nq} joints)")
    return 0


def _cmd_export_uav_fmu(args: argparse.Namespace) -> int:
    from .fmu import UavParameters, export_uav_fmu

    out = check_output(args.output, "fmu")
    params = UavParameters() if args.mass is None else UavParameters(mass=args.mass)
    path = export_uav_fmu(out, params, fmi_version=args.fmi_version)
    print(f"wrote {path} (FMI {args.fmi_version}.0 co-simulation, {params.mass} kg)")
    return 0


#: Samples from which ``skyscale online`` says its progress.
LONG_LOG = 100_000


def _say_progress(done: int, total: int) -> None:
    print(f"  {done}/{total} samples ({100 * done // total} %)", file=sys.stderr)


def _cmd_online(args: argparse.Namespace) -> int:
    from estimator import OnlineEstimator

    arm = _arm(args)
    calibration = (
        None if args.calibration is None else CalibrationResult.load(args.calibration)
    )
    out = None if args.csv_out is None else check_output(args.csv_out, "csv")
    plot = None if args.plot is None else check_output(args.plot, "figure")
    recording = _recording(args.recording, args)
    options = {} if args.noise_std is None else {"noise_std": args.noise_std}
    estimator = OnlineEstimator(arm, calibration, com=args.com, **options)
    # a long log (~40 µs a sample: 100,000 is 4 s) says how far it is
    long = len(recording) >= LONG_LOG
    estimates = estimator.run(recording, progress=_say_progress if long else None)
    events = [(t, e.events) for t, e in zip(recording.t, estimates, strict=True)]
    changes = [(t, ev) for t, ev in events if "change" in ev]
    last = estimates[-1]
    print(estimate_report(last))
    print(
        f"{len(changes)} load changes detected"
        + "".join(f"\n  {t:8.2f} s: {', '.join(ev)}" for t, ev in changes)
    )
    if out is not None:
        rows = [estimate_fields(e) for e in estimates]
        with atomic_write(out) as file:
            file.write("t_s," + ",".join(rows[0]) + "\n")
            for t, row in zip(recording.t, rows, strict=True):
                values = ("" if v is None else str(v) for v in row.values())
                file.write(f"{t}," + ",".join(values) + "\n")
        print(f"wrote {out}")
    if plot is not None:
        _plot_online(recording, estimates, plot)
        print(f"wrote {plot}")
    return 0 if last.valid else 1


def _plot_online(recording, estimates, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = recording.t
    mass = np.array([e.mass for e in estimates])
    std = np.array([e.mass_std for e in estimates])
    valid = np.array([e.valid for e in estimates])
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, mass, color="0.6", lw=0.8, label="estimate")
    ax.plot(t, np.where(valid, mass, np.nan), color="C0", lw=1.5, label="valid")
    ax.fill_between(
        t, mass - 2 * std, mass + 2 * std, color="C0", alpha=0.15, label="±2σ"
    )
    if recording.truth and "mass" in recording.truth:
        ax.plot(t, recording.truth["mass"], "k--", lw=1, label="truth")
    for k, e in enumerate(estimates):
        if "change" in e.events:
            ax.axvline(t[k], color="C3", lw=0.8, alpha=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("payload mass [kg]")
    ax.set_title("online estimate (red: detected load changes)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    with atomic_write(path, "wb") as file:
        fig.savefig(file, format="png", dpi=120)
    plt.close(fig)


def _simulate_with_progress(scenario, seed: int):
    """:func:`cosim.simulate` stage by stage, saying each stage as it
    starts (on stderr: the recording's lines stay on stdout)."""
    import time

    from .simulation import ArmSimulation

    run, started, shown = ArmSimulation(scenario, seed=seed), time.perf_counter(), -1
    n = len(scenario.stages)
    while not run.done:
        if run.t >= 0 and run.stage != shown:
            shown = run.stage
            stage = scenario.stages[shown]
            print(
                f"  [{shown + 1}/{n}] {stage.name!r} from {run.t:.1f} s "
                f"({time.perf_counter() - started:.1f} s in)",
                file=sys.stderr,
            )
        run.advance(run.scenario_base())
    return run.recording()


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .scenario_file import load_scenario
    from .simulation import simulate

    out = check_output(args.output, "recording", [args.scenario])
    scenario = load_scenario(args.scenario)
    where = "with its UAV FMU" if scenario.uav is not None else "on its base motion"
    print(f"simulating {scenario.name!r} ({scenario.duration:g} s, {where})")
    recording = (
        simulate(scenario, seed=args.seed)
        if scenario.uav is not None
        else _simulate_with_progress(scenario, args.seed)
    )
    recording.save(out)
    print(f"wrote {out}: {len(recording)} reads of {recording.nq} joints")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    if args.uav:
        return _cmd_demo_uav(args)
    from .demo import run_demo  # matplotlib: only for this command

    result = run_demo(args.out, quick=args.quick, seed=args.seed)
    print(f"\nwrote {len(result.files)} files to {args.out} in {result.seconds:.1f} s:")
    for path in result.files:
        print(f"  {path}")
    return 0


def _cmd_demo_uav(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from .fmu.closed_loop import run_closed_loop, write_closed_loop

    started = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print("closed loop: hover, grasp 0.3 kg at POS(45, 45), per feed-forward")
    held = 2.0 if args.quick else 5.0
    runs = run_closed_loop(seed=args.seed, held=held, progress=print)
    files = write_closed_loop(runs, out)
    by_mode = {r.mode: r for r in runs}
    ratio = by_mode["estimate"].altitude_peak / by_mode["arm"].altitude_peak
    print(f"peak altitude error with the estimate / without it: {ratio:.3f}")
    seconds = time.perf_counter() - started
    print(f"\nwrote {len(files)} files to {out} in {seconds:.1f} s:")
    for path in files:
        print(f"  {path}")
    return 0


def _add_arm_options(
    parser: argparse.ArgumentParser, calibration: bool = False
) -> None:
    parser.add_argument(
        "--urdf", default=None, help="URDF file (default: the paper's arm)"
    )
    parser.add_argument(
        "--mount",
        "--mount-frame",
        default="mount",
        help="mount link (default: mount)",
    )
    parser.add_argument(
        "--tool",
        "--tool-frame",
        default="gripper",
        help="tool link (default: gripper)",
    )
    if calibration:
        parser.add_argument(
            "--calibration", help="servo calibration JSON (skyscale calibrate)"
        )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``skyscale`` command."""
    parser = argparse.ArgumentParser(
        prog="skyscale",
        description="Weigh what a drone's arm is holding.",
    )
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an error"
    )
    parser.add_argument("--version", action="version", version=f"skyscale {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    model = sub.add_parser("model", help="summarise an arm and its static torques")
    _add_arm_options(model)
    model.add_argument(
        "--pose",
        type=_pose,
        action="append",
        help="joint angles in degrees, comma-separated (repeatable; "
        "default: the paper's POS(0,90), POS(45,45), POS(90,0))",
    )
    model.add_argument(
        "--payload",
        type=float,
        default=0.273,
        help="payload mass for the loaded columns [kg] (default: 0.273)",
    )
    model.set_defaults(run=_cmd_model)

    fit = sub.add_parser("fit", help="estimate the payload of a recording or log")
    fit.add_argument(
        "recording",
        help="a .npz file written by Recording.save, or a CSV/JSON servo log "
        "(with --servos and --columns)",
    )
    _add_arm_options(fit, calibration=True)
    fit.add_argument(
        "--noise-std",
        type=float,
        default=None,
        help="torque noise [N·m] (default: learnt from the residuals)",
    )
    fit.add_argument(
        "--loss",
        choices=("l2", "huber"),
        default="l2",
        help="l2: least squares; huber: outliers (a bump, a bad read) "
        "down-weighted past 1.345 σ (default l2). Exit status 1 if the "
        "estimate is not valid",
    )
    _add_com_option(fit)
    _add_log_options(fit)
    fit.add_argument(
        "--segments",
        action="store_true",
        help="fit each stretch of one load apart (the online change detector "
        "finds the grasps and releases)",
    )
    fit.add_argument("--start", type=float, default=None, help="from t ≥ START [s]")
    fit.add_argument("--stop", type=float, default=None, help="to t < STOP [s]")
    out = fit.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="print the estimate as JSON")
    out.add_argument("--csv", action="store_true", help="print a CSV header and row")
    fit.set_defaults(run=_cmd_fit)

    cal = sub.add_parser("calibrate", help="fit servo calibrations from known payloads")
    cal.add_argument("recordings", nargs="+", help=".npz recordings with truth['mass']")
    cal.add_argument(
        "-o",
        "--output",
        required=True,
        help="calibration JSON file to write (never one of the recordings; an "
        "existing file is replaced only if it is a calibration)",
    )
    _add_arm_options(cal)
    cal.add_argument(
        "--servos",
        default=None,
        help="the joints' servos, comma-separated, e.g. MX-28,AX-18A (the paper's "
        "arm): their datasheet back-EMF becomes each joint's damping "
        "(default: none, damping 0); also how a CSV or JSON log is read",
    )
    _add_log_options(cal, servos=False)
    cal.add_argument(
        "--masses",
        type=_masses,
        default=None,
        help="each recording's payload mass [kg], comma-separated (default: "
        "the recordings' truth['mass'])",
    )
    cal.add_argument(
        "--window",
        type=_window,
        default=None,
        help="use only START:STOP [s] of each recording",
    )
    cal.add_argument(
        "--transient",
        type=float,
        default=1.0,
        help="seconds left out after each load change within a recording (1.0)",
    )
    cal.add_argument(
        "--moving",
        action="store_true",
        help="fit on the samples where the joints slide (Coulomb and viscous "
        "friction): for runs that never hold still",
    )
    cal.add_argument(
        "--friction",
        choices=FRICTION_FAMILIES,
        default="coulomb",
        help="friction family (the BAM authors' M1-M4): coulomb (Coulomb and "
        "viscous), stribeck (plus friction growing as a sliding joint slows), "
        "load (plus friction growing with the gears' torque), stribeck-load",
    )
    cal.set_defaults(run=_cmd_calibrate)

    sim = sub.add_parser(
        "simulate", help="simulate a scenario file; write the recording"
    )
    sim.add_argument("scenario", help="scenario YAML (format: cosim/scenario_file.py)")
    sim.add_argument(
        "-o",
        "--output",
        required=True,
        help="recording .npz to write (for skyscale fit and calibrate)",
    )
    sim.add_argument(
        "--seed", type=_seed, default=0, help="seed of the sensor noise (default: 0)"
    )
    sim.set_defaults(run=_cmd_simulate)

    online = sub.add_parser(
        "online", help="run the online estimator over a recording or log"
    )
    online.add_argument("recording", help="a .npz recording, or a CSV/JSON log")
    _add_arm_options(online, calibration=True)
    _add_com_option(online)
    _add_log_options(online)
    online.add_argument("--noise-std", type=float, default=None, help="[N·m]")
    online.add_argument("--csv", dest="csv_out", default=None, help="per-sample CSV")
    online.add_argument("--plot", default=None, help="the estimate's curve (PNG)")
    online.set_defaults(run=_cmd_online)

    live = sub.add_parser("live", help="read live servos and print the online estimate")
    live.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0")
    live.add_argument(
        "--servos",
        required=True,
        help="the joints' servos in the arm's order, e.g. MX-28,AX-18A (one protocol)",
    )
    live.add_argument("--ids", required=True, help="their servo ids, e.g. 1,2")
    live.add_argument("--baud", type=int, default=1_000_000, help="default 1000000")
    live.add_argument("--rate", type=float, default=50.0, help="reads per s (50)")
    live.add_argument(
        "--duration", type=float, default=None, help="[s] (default: Ctrl-C)"
    )
    live.add_argument(
        "--reads", type=int, default=None, help="stop after this many reads"
    )
    live.add_argument("--log", default=None, help="recording .npz of every read")
    live.add_argument(
        "--noise-std", type=float, default=None, help="torque noise [N·m]"
    )
    _add_arm_options(live, calibration=True)
    _add_com_option(live)
    live.set_defaults(run=_cmd_live)

    export = sub.add_parser(
        "export-fmu",
        help="export the online estimator as a standalone co-simulation FMU",
    )
    export.add_argument("output", help="the .fmu file to write")
    _add_arm_options(export, calibration=True)
    _add_com_option(export)
    export.add_argument(
        "--noise-std",
        type=float,
        default=None,
        help="torque noise σ [N·m] (default: the calibration's, else 0.01)",
    )
    export.add_argument("--fmi-version", type=int, choices=(2, 3), default=2)
    export.set_defaults(run=_cmd_export_fmu)

    uav = sub.add_parser(
        "export-uav-fmu", help="export the quadrotor UAV model as an FMU"
    )
    uav.add_argument("output", help="the .fmu file to write")
    uav.add_argument(
        "--mass", type=float, default=None, help="vehicle mass [kg] (default: hector's)"
    )
    uav.add_argument("--fmi-version", type=int, choices=(2, 3), default=2)
    uav.set_defaults(run=_cmd_export_uav_fmu)

    demo = sub.add_parser(
        "demo", help="simulate the paper's six runs; write tables and figures"
    )
    demo.add_argument(
        "--out",
        default="skyscale-demo",
        help="directory for the CSV tables and PNG figures (default: ./skyscale-demo/)",
    )
    demo.add_argument(
        "--quick", action="store_true", help="shorter stages (4-5 s instead of 10-15 s)"
    )
    demo.add_argument(
        "--seed", type=_seed, default=0, help="seed of the sensor noise (default: 0)"
    )
    demo.add_argument(
        "--uav",
        action="store_true",
        help="the closed loop instead: skyscale's UAV FMU flying with the "
        "estimate fed forward, against the arm alone and the true payload "
        "(closed_loop.csv, closed_loop.png)",
    )
    demo.set_defaults(run=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``skyscale`` command; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (CosimError, DynamicsError, EstimatorError, ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"skyscale: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:  # the laboratory's Drake is an extra
        if args.debug or not (exc.name or "").startswith("pydrake"):
            raise
        print(f"skyscale {args.command}: {DRAKE_MISSING}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())

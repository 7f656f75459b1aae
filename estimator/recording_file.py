"""The recording file (``.npz``): what it holds, how it is written and read.

A recording file is a NumPy ``.npz`` archive of plain numeric arrays, one
per field, one row per sample (N samples, nq joints):

=================  ===========  =============================================
array              shape        meaning
=================  ===========  =============================================
``t``              (N,)         sample times [s], strictly increasing
``q``              (N, nq)      joint angles [rad]
``tau``            (N, nq)      measured joint torques [N·m], datasheet-
                                converted, before calibration
``v``, ``a``       (N, nq)      optional: joint velocities [rad/s] and
                                accelerations [rad/s²] (absent: zero)
``base``           (N, 13)      optional: ``BaseMotion.as_vector()`` rows,
                                quaternion ``x, y, z, w`` (absent: hover)
``saturated``      (N, nq)      optional: True where a reading hit its limit
``last_motion``    (N, nq)      optional: sign of each joint's last motion
``truth_<key>``    (N, ...)     optional ground truth (``mass`` [kg], ``com``
                                [m, tool frame], ``tau`` [N·m], ...)
``raw_<key>``      (N, ...)     optional raw readings (ticks, registers)
``dropped_*``      (K,)         optional: index, field, reason of the samples
                                the decoder dropped
``arm_name``,      (), (nq,),   optional: the arm it was made on (URDF robot
``arm_joints``,    ()           name, joint names, model fingerprint:
``arm_fingerprint``             ``ArmModel.identity``)
``format``         ()           ``"skyscale-recording-1"`` (written by
                                :func:`save_recording`; may be left out)
=================  ===========  =============================================

So ``np.savez("run.npz", t=t, q=q, tau=tau)`` makes a valid recording.
Anything else in the archive is refused by name rather than ignored, and a
file that is not such an archive (empty, truncated, text) is refused with
one line that names it: :class:`~estimator.exceptions.RecordingFileError`.
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np

from dynamics.atomic_file import atomic_write

from .exceptions import BadSample, BadShape, RecordingFileError

FORMAT = "skyscale-recording-1"
_REQUIRED = ("t", "q", "tau")
_OPTIONAL = ("v", "a", "base", "saturated", "last_motion", "format")
_ARM = ("arm_name", "arm_joints", "arm_fingerprint")
_DROPPED = ("dropped_index", "dropped_field", "dropped_reason")
_PREFIXES = ("truth_", "raw_")
_ZIP_MAGIC = b"PK\x03\x04"


def save_recording(recording, path: str | Path) -> None:
    """Write ``recording`` to ``path`` (the exact name: no suffix is added).

    An existing file is replaced only by the complete new one.

    Raises:
        BadShape: A ``raw`` entry holds Python objects, which the file could
            not give back (nothing is written).
    """
    arrays = {
        "t": recording.t,
        "q": recording.q,
        "tau": recording.tau,
        "saturated": recording.saturated,
        "last_motion": recording.last_motion,
    }
    for name in ("v", "a", "base"):
        if getattr(recording, name) is not None:
            arrays[name] = getattr(recording, name)
    for key, value in (recording.truth or {}).items():
        arrays[f"truth_{key}"] = value
    if recording.arm is not None:
        arrays["arm_name"] = np.array(recording.arm["name"])
        arrays["arm_joints"] = np.array(recording.arm["joints"], dtype=str)
        arrays["arm_fingerprint"] = np.array(recording.arm["fingerprint"])
    for key, value in recording.raw.items():
        if key == "dropped":  # object rows: np.load refuses pickles
            rows = np.asarray(value, dtype=object).reshape(-1, 3)
            arrays["dropped_index"] = rows[:, 0].astype(int)
            arrays["dropped_field"] = rows[:, 1].astype(str)
            arrays["dropped_reason"] = rows[:, 2].astype(str)
        elif value.dtype == object:  # np.load could not read it back
            raise BadShape(
                f"raw[{key!r}]", value.shape, "a numeric array, not Python objects"
            )
        else:
            arrays[f"raw_{key}"] = value
    with atomic_write(path, "wb") as f:
        np.savez_compressed(f, format=np.array(FORMAT), **arrays)


def _what_it_is(head: bytes) -> str:
    """A guess at what a non-zip file is, for the error message."""
    if not head:
        return "the file is empty"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return "not a .npz archive (its first bytes are not a zip file's)"
    kind = "JSON" if text.lstrip().startswith(("{", "[")) else "text"
    return f"a {kind} file, not a .npz recording archive"


def read_arrays(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of a recording file, each member checked and read.

    Raises:
        RecordingFileError: Empty, truncated, not a zip archive, holding
            Python objects, unknown or missing arrays, or another format.
        OSError: The file cannot be opened (missing, a directory, ...).
    """
    path = Path(path)
    with path.open("rb") as f:
        head = f.read(512)
    if not head.startswith(_ZIP_MAGIC):
        raise RecordingFileError(path, _what_it_is(head))
    try:
        with np.load(path, allow_pickle=False) as data:
            fields = {k: data[k] for k in data.files}
    except ValueError as exc:
        if "pickle" not in str(exc):
            raise RecordingFileError(path, f"corrupt .npz archive ({exc})") from exc
        reason = (
            "an array holds Python objects (pickled data), which skyscale never "
            "reads: save plain numeric arrays"
        )
        raise RecordingFileError(path, reason) from exc
    except (zipfile.BadZipFile, EOFError, OSError, zlib.error) as exc:
        reason = f"truncated or corrupt .npz archive ({exc})"
        raise RecordingFileError(path, reason) from exc
    unknown = sorted(
        k
        for k in fields
        if k not in _REQUIRED + _OPTIONAL + _DROPPED + _ARM
        and not k.startswith(_PREFIXES)
    )
    if unknown:
        known = ", ".join(_REQUIRED + _OPTIONAL) + ", truth_*, raw_*, dropped_*"
        reason = f"unknown array {', '.join(map(repr, unknown))}; a recording holds "
        raise RecordingFileError(path, reason + known)
    missing = [k for k in _REQUIRED if k not in fields]
    if missing:
        names = ", ".join(map(repr, missing))
        reason = f"no {names} array (a recording needs t, q, tau)"
        raise RecordingFileError(path, reason)
    if "format" in fields:
        value = fields.pop("format")
        if value.shape != () or str(value) != FORMAT:
            reason = f"format {value.tolist()!r} is not {FORMAT!r}"
            raise RecordingFileError(path, reason)
    return fields


def load_recording(cls, path: str | Path):
    """Read a recording file into ``cls`` (:class:`~estimator.Recording`).

    Raises:
        RecordingFileError: As :func:`read_arrays`, or a field of the wrong
            shape or a bad sample (the message names the file and the field).
    """
    fields = read_arrays(path)
    truth = {k[6:]: v for k, v in fields.items() if k.startswith("truth_")}
    raw = {k[4:]: v for k, v in fields.items() if k.startswith("raw_")}
    if any(c in fields for c in _DROPPED):
        try:
            rows = zip(*(fields[c].tolist() for c in _DROPPED), strict=True)
            raw["dropped"] = np.array(list(rows), dtype=object).reshape(-1, 3)
        except (KeyError, ValueError) as exc:
            reason = (
                "dropped_index, dropped_field and dropped_reason must come "
                f"together, one entry each per dropped sample ({exc})"
            )
            raise RecordingFileError(path, reason) from exc
    arm = None
    if any(k in fields for k in _ARM):
        if not all(k in fields for k in _ARM):
            reason = "arm_name, arm_joints and arm_fingerprint must come together"
            raise RecordingFileError(path, reason)
        arm = {
            "name": str(fields["arm_name"]),
            "joints": tuple(np.atleast_1d(fields["arm_joints"]).astype(str).tolist()),
            "fingerprint": str(fields["arm_fingerprint"]),
        }
    try:
        return cls(
            t=fields["t"],
            q=fields["q"],
            tau=fields["tau"],
            v=fields.get("v"),
            a=fields.get("a"),
            base=fields.get("base"),
            truth=truth or None,
            raw=raw,
            saturated=fields.get("saturated"),
            last_motion=fields.get("last_motion"),
            arm=arm,
        )
    except (BadShape, BadSample) as exc:
        raise RecordingFileError(path, str(exc)) from exc

"""What the command line may write over: :func:`check_output`.

No command may overwrite one of its inputs or a file of another kind (a
recording taken for a calibration's output, say). Each command names the
kind of file it writes; an existing file at the output path must be of that
kind, or the command refuses before doing any work. The writes themselves
go through :func:`dynamics.atomic_file.atomic_write`.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Callable, Iterable
from pathlib import Path

from dynamics import DynamicsError
from dynamics.servo.calibration import load_calibration
from estimator import EstimatorError
from estimator.recording_file import read_arrays

from .exceptions import CosimError


class OutputRefused(CosimError):
    """An output path that the command will not write to.

    Attributes:
        path: The output path.
        reason: Why not.
    """

    def __init__(self, path, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"will not write {self.path}: {reason}")


def _fmu_description(path: Path) -> None:
    with zipfile.ZipFile(path) as archive:
        archive.getinfo("modelDescription.xml")  # KeyError if it has none


def _reads(reader: Callable[[Path], object], path: Path) -> bool:
    """Whether ``reader`` takes the file: the kind's own reader decides."""
    try:
        reader(path)
    except (
        DynamicsError,
        EstimatorError,
        ValueError,
        KeyError,
        OSError,
        zipfile.BadZipFile,
    ):
        return False
    return True


def _online_csv(path: Path) -> None:
    """``skyscale online --csv``'s table: its header starts ``t_s,mass_kg``."""
    with path.open() as file:
        if not file.readline().startswith("t_s,mass_kg"):
            raise ValueError("not an online estimate table")


def _png(path: Path) -> None:
    if path.read_bytes()[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG image")


#: Kind of file → (words for it, the reader that accepts such a file).
KINDS: dict[str, tuple[str, Callable[[Path], object]]] = {
    "calibration": ("a servo calibration (JSON)", load_calibration),
    "recording": ("a recording (.npz)", read_arrays),
    "fmu": ("an FMU", _fmu_description),
    "csv": ("an online estimate table (CSV)", _online_csv),
    "figure": ("a PNG figure", _png),
}


def _same(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_output(
    path: str | Path, kind: str, inputs: Iterable[str | Path] = ()
) -> Path:
    """Refuse an output path that would overwrite an input or another file.

    Args:
        path: Where the command will write.
        kind: What it writes: a key of :data:`KINDS`.
        inputs: The files the command reads.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputRefused: ``path`` is one of ``inputs``, a directory, or an
            existing file that is not of ``kind``.
    """
    out = Path(path)
    words, reader = KINDS[kind]
    for source in inputs:
        if _same(out, Path(source)):
            raise OutputRefused(out, "it is one of the command's inputs")
    if out.is_dir():
        raise OutputRefused(out, "it is a directory")
    if out.exists() and not _reads(reader, out):
        raise OutputRefused(
            out, f"it exists and is not {words}; remove it or choose another name"
        )
    if not out.parent.is_dir():
        raise OutputRefused(out, f"its folder {out.parent} does not exist")
    return out

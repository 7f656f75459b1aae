"""Files that are either the old one or the whole new one: :func:`atomic_write`.

Every file skyscale writes (recordings, calibrations, the demo's tables and
figures, FMUs) goes through here, so that an interrupted or failed write
never leaves a half file in place of a good one.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **open_args) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success it replaces ``path``.

    The temporary file is flushed to disk and then renamed over ``path``
    (atomic on POSIX and Windows within one file system). If the block
    raises, the temporary file is removed and ``path`` is left as it was.

    Args:
        path: The file to (re)write.
        mode: ``"w"`` (text) or ``"wb"`` (bytes).
        **open_args: Passed to :func:`open` (e.g. ``newline=""``).

    Yields:
        The open temporary file.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent or ".")
    try:
        if mode == "w":
            open_args.setdefault("encoding", "utf-8")
        with os.fdopen(fd, mode, **open_args) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        # mkstemp makes the file private (0600); give it the usual mode
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise

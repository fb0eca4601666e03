"""Atomic file writes: a reader (or a resumed run) never sees a half-written file.

Examples:
    >>> import tempfile
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "note.txt"
    >>> atomic_write(path, lambda f: f.write(b"saved"))
    >>> path.read_bytes()
    b'saved'
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


def atomic_write(path: str | Path, write: Callable[[BinaryIO], object]) -> None:
    """Write through ``write(file)`` into a temporary file beside ``path``, then rename it into place.

    ``os.replace`` is atomic on one file system, so an interrupt leaves either the old file or the new one,
    never a torn one; the temporary file is removed if ``write`` fails.

    Args:
        path: the destination; its folder must exist.
        write: called with the open binary temporary file.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise

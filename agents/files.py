"""Where the repository lies, and files written so that a kill at any instant leaves either the
old or the new file (the ground floor of :mod:`agents`: the standard library only)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

__all__ = ["REPO_ROOT", "atomic_write"]

# Resolved from this file, not the working directory, so that results/, hyperparams/ and
# train.py are found whichever folder a command runs from.
REPO_ROOT = Path(__file__).resolve().parents[1]


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` then fsync and rename over ``path`` (POSIX rename is atomic)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)

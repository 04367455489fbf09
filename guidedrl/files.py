"""Files that are never seen half-written.

Everything a run or a study writes that a later process reads back (checkpoints, the
deployable policy, ``progress.csv`` when a resume trims it, a study's ``status.json``) is
written through :func:`atomic_write`: into a temporary file beside the target, flushed to
disk, then renamed over it. A process killed at any moment, or a machine that loses power,
leaves the old file or the new one, never a torn one — which matters most for
``policy.safetensors``, whose existence marks a run finished.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_write(path: str | Path) -> Iterator[Path]:
    """Yield the temporary path to write; on a clean exit it is fsynced and renamed onto
    ``path``. On an exception the temporary file is removed and ``path`` is untouched."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        tmp.replace(path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def fsync_dir(path: str | Path) -> None:
    """Flush a directory's entries (the renames into it) to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


__all__ = ["atomic_write", "fsync_dir"]

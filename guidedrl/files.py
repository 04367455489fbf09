"""Files that are never seen half-written.

Everything a run or a study writes that a later process reads back (checkpoints, the
deployable policy, ``progress.csv`` when a resume trims it, a study's ``status.json``) is
written through :func:`atomic_write`: into a temporary file beside the target, flushed to
disk, then renamed over it. A process killed at any moment, or a machine that loses power,
leaves the old file or the new one, never a torn one — which matters most for
``policy.safetensors``, whose existence marks a run finished.

Every safetensors file goes through :func:`save_safetensors`, which also makes it the same
bytes for the same tensors and metadata: the same seed and config give the same SHA-256.
"""

from __future__ import annotations

import contextlib
import json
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


def save_safetensors(path: str | Path, tensors: dict, metadata: dict[str, str]) -> None:
    """Write ``tensors`` (name -> C-contiguous NumPy array) and ``metadata`` to ``path`` as
    a safetensors file, atomically, and byte for byte the same for the same input.

    The safetensors library writes its header's metadata in a hash map's order, which
    changes from one call to the next; the header is rewritten here with sorted keys (each
    tensor's entry names its own offsets, so the order of the entries is free)."""
    from safetensors.numpy import save

    blob = save(tensors, metadata=metadata)
    n = int.from_bytes(blob[:8], "little")
    header = json.dumps(json.loads(blob[8 : 8 + n]), sort_keys=True, separators=(",", ":"))
    header = header.encode() + b" " * (-len(header) % 8)  # the data stays 8-byte aligned
    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        f.write(len(header).to_bytes(8, "little"))
        f.write(header)
        f.write(memoryview(blob)[8 + n :])


def fsync_dir(path: str | Path) -> None:
    """Flush a directory's entries (the renames into it) to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


__all__ = ["atomic_write", "fsync_dir", "save_safetensors"]

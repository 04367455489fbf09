"""One process at a time per run directory.

Two processes training into one run directory (two studies over the same ``--out``, a
``guidedrl train --resume`` beside the study that runs it) would interleave their
checkpoints and ``progress.csv`` rows: a wrong result nobody sees. :func:`hold_run`
takes an exclusive ``flock`` on ``.<name>.lock`` beside the run directory for as long as
the run trains (not inside it: starting a run over deletes the directory). The kernel
drops the lock when its process ends, however it ends (SIGKILL included), so a stale lock
cannot block a resume; the file says who holds it (pid and host) and is removed on
release. Studies use it to share work: a run another process holds is skipped
(``skipped (in use ...)``), so two study processes over one ``--out`` split its runs
between them. Where ``fcntl`` does not exist (Windows) runs are not locked. On a network
filesystem the lock is as good as that filesystem's ``flock``: NFSv4 (and NFSv3 with the
lock manager) hold it across hosts; NFS mounted ``nolock`` or ``local_lock=all``, and
some FUSE filesystems, hold it on one host only. There the study runner's claims
(:mod:`guidedrl.experiments.claims`) still keep one process per run. Where ``flock``
fails outright (``ENOLCK``) the error says so; ``GUIDEDRL_FLOCK=0`` in the environment
turns the lock off, leaving the claims.
"""

from __future__ import annotations

import contextlib
import errno
import os
import socket
from collections.abc import Iterator
from pathlib import Path

from guidedrl.errors import GuidedRLError

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None


class RunInUse(GuidedRLError):
    """Another process holds the run directory."""

    def __init__(self, run_dir: str | Path, holder: str):
        self.run_dir, self.holder = Path(run_dir), holder
        super().__init__(
            f"{run_dir} is in use by another process ({holder}); wait for it to end or "
            "stop it (SIGTERM: it checkpoints at the next episode end)"
        )


class RunFinished(GuidedRLError):
    """A resume asked of a run that has already finished (it has its policy)."""


def is_finished(run_dir: str | Path) -> bool:
    """A run has finished once its ``policy.safetensors`` exists (it is written last)."""
    return (Path(run_dir) / "policy.safetensors").is_file()


def beside(run_dir: str | Path, kind: str) -> Path:
    """``.<name>.<kind>`` beside ``run_dir``: where a run's lock and its study's claim live
    (not inside the run: starting a run over deletes its directory)."""
    run = Path(run_dir)
    return run.parent / f".{run.name}.{kind}"


def lock_path(run_dir: str | Path) -> Path:
    return beside(run_dir, "lock")


FLOCK_SWITCH = "GUIDEDRL_FLOCK"


def locking() -> bool:
    """Whether run locks are taken here (``fcntl`` exists and ``GUIDEDRL_FLOCK`` is not 0)."""
    return fcntl is not None and os.environ.get(FLOCK_SWITCH, "1") != "0"


@contextlib.contextmanager
def hold_run(run_dir: str | Path) -> Iterator[None]:
    """Hold ``run_dir`` for this process while inside; :class:`RunInUse` if another does."""
    if not locking():
        yield
        return
    path = lock_path(run_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise RunInUse(run_dir, holder) from None
        except OSError as e:
            os.close(fd)
            if e.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                raise
            raise GuidedRLError(
                f"cannot lock {path}: the filesystem does not support flock ({e.strerror}); "
                f"set {FLOCK_SWITCH}=0 to train without run locks"
            ) from None
        try:  # a holder that released between our open and flock unlinked this file
            current = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)  # while still holding it: a waiter then retries on a new file
        os.close(fd)


def holder(run_dir: str | Path) -> str | None:
    """Who holds ``run_dir`` now (``"pid N on HOST"``), or None when nobody does."""
    if not locking() or not lock_path(run_dir).exists():
        return None
    try:
        with hold_run(run_dir):
            return None
    except RunInUse as e:
        return e.holder


__all__ = [
    "FLOCK_SWITCH",
    "locking",
    "RunFinished",
    "RunInUse",
    "hold_run",
    "holder",
    "is_finished",
    "beside",
    "lock_path",
]

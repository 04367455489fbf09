"""The runner's own rule against training one run in two processes: a claim per run.

A run's ``flock`` (:mod:`guidedrl.lock`) is held by the process that trains it; it is as
good as the filesystem's ``flock``, which some network filesystems do not honour (NFS
mounted ``nolock``, or ``local_lock=all``, keeps every client's locks to itself). So the
driver of a study also *claims* each run before it starts it: it creates
``.<seed dir>.claim`` beside the run directory with ``O_CREAT | O_EXCL``, which is
atomic on local filesystems and on NFS (v3 and later), and holds it until the run
ends. A run another driver claims is skipped as ``skipped (in use by study pid N on
HOST)``, exactly as a run another process holds, so two studies over one ``--out`` —
on one machine or on two — split its runs between them whatever the filesystem's locks.

A driver refreshes its claims' modification time every minute (:data:`HEARTBEAT_S`). A
claim is *stale* — its driver is gone — when its driver ran on this host and that pid is
no longer alive, or when it has not been refreshed for :data:`STALE_S` seconds (a driver
on another host that was killed; clocks of the hosts must agree to within that); a stale
claim is taken over. A claim's file says who made it (JSON: study token, pid, host,
start time); deleting the file clears it by hand.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
import uuid
from pathlib import Path

from guidedrl.lock import beside

HEARTBEAT_S = 60.0
STALE_S = 600.0


def claim_path(run_dir: str | Path) -> Path:
    return beside(run_dir, "claim")


def _read(path: Path) -> dict | None:
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def describe(info: dict | None) -> str:
    """``study pid N on HOST`` for a claim's contents."""
    if not info:
        return "study (unreadable claim)"
    return f"study pid {info.get('pid', '?')} on {info.get('host', '?')}"


def is_stale(path: Path, info: dict | None, now: float | None = None) -> bool:
    """Whether the claim at ``path`` (with contents ``info``) belongs to a driver that is gone."""
    age = (time.time() if now is None else now) - _mtime(path)  # gone: 0, so stale
    if age > STALE_S:
        return True
    if info and info.get("host") == socket.gethostname() and isinstance(info.get("pid"), int):
        return not _alive(info["pid"])
    return False


class Claims:
    """The claims of one driver (one call of :func:`~guidedrl.experiments.runner.run_all`)."""

    def __init__(self) -> None:
        self.token = uuid.uuid4().hex
        self.info = {
            "token": self.token,
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "since": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        self.held: dict[str, Path] = {}
        self._refreshed = time.monotonic()

    def take(self, run_dir: str | Path) -> str | None:
        """Claim ``run_dir``; None when this driver holds it now, else who else does."""
        path = claim_path(run_dir)
        path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(5):
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                info = _read(path)
                if info is None and time.time() - _mtime(path) < 5.0:
                    time.sleep(0.2)  # a driver between its create and its write
                    continue
                if info and info.get("token") == self.token:
                    self.held[str(run_dir)] = path
                    return None
                if not is_stale(path, info):
                    return describe(info)
                self._clear(path, info)
                continue
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps(self.info) + "\n")
            self.held[str(run_dir)] = path
            return None
        return describe(_read(path))

    @staticmethod
    def _clear(path: Path, stale: dict | None) -> None:
        """Remove a stale claim; one of several drivers clearing it at once wins, and a
        fresh claim made meanwhile by another driver is put back, not removed."""
        aside = path.with_name(f"{path.name}.{uuid.uuid4().hex}")
        try:
            os.rename(path, aside)
        except FileNotFoundError:
            return
        if _read(aside) != stale:  # another driver's fresh claim: give it back
            with contextlib.suppress(FileExistsError):
                os.link(aside, path)
        aside.unlink(missing_ok=True)

    def release(self, run_dir: str | Path) -> None:
        path = self.held.pop(str(run_dir), None)
        if path is not None and (_read(path) or {}).get("token") == self.token:
            path.unlink(missing_ok=True)

    def refresh(self, force: bool = False) -> None:
        """Touch every held claim (the heartbeat), at most every :data:`HEARTBEAT_S`."""
        if not force and time.monotonic() - self._refreshed < HEARTBEAT_S:
            return
        self._refreshed = time.monotonic()
        for path in self.held.values():
            with contextlib.suppress(OSError):
                os.utime(path)

    def release_all(self) -> None:
        for run_dir in list(self.held):
            self.release(run_dir)


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except FileNotFoundError:
        return 0.0


__all__ = ["HEARTBEAT_S", "STALE_S", "Claims", "claim_path", "describe", "is_stale"]

"""Run many training runs: one fresh single-threaded process per run, here or on Ray.

Finished runs (their ``policy.safetensors`` exists; it is written last, atomically) are
skipped. An interrupted run (a run directory without it) continues from its latest
complete checkpoint when its saved config is the one asked for, and starts over
otherwise (no checkpoint yet, or another config). A failed run — an exception, or a
process that dies — is reported and does not stop the others. A run another process
is training (:mod:`guidedrl.lock`) is skipped, so several studies over one
output split its runs between them instead of writing into the same run. While runs go, one
progress bar counts the environment steps of all of them (read from each run's
``progress.csv``) and says how many are done, running and failed.

Backends:

- ``local``: at most ``workers`` spawned processes at a time, one per run. A run process
  dies with the process that started it (Linux ``PR_SET_PDEATHSIG``, and a watchdog
  thread elsewhere), so killing a study leaves no orphan writing into its run dirs.
- ``ray``: every run is a Ray task with one CPU and a fresh worker process, on the
  cluster at ``address`` or on a local Ray instance with ``workers`` CPUs; a run whose
  worker or node is lost is retried from its last checkpoint, a node that does not see
  the run directories as the driver does trains nothing (:mod:`.cluster`).

Before it starts a run the driver claims it (:mod:`.claims`): a run another driver
claims, or another process holds (:mod:`guidedrl.lock`), is skipped, so one run is
trained by one process even on a filesystem whose ``flock`` does not hold across hosts.

Runs are single-threaded (bit-reproducible); on a 2-core machine two of them side by
side were as fast as one two-threaded run after the other (``benchmarks/README.md`` has
the measurement), so ``workers`` should be the number of cores.
"""

from __future__ import annotations

import contextlib
import functools
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator
from multiprocessing.connection import wait
from pathlib import Path
from typing import Protocol

from guidedrl.config import SECTIONS, TrainConfig
from guidedrl.errors import ConfigError, GuidedRLError, check_count
from guidedrl.experiments.claims import Claims
from guidedrl.experiments.one_run import config_differences, from_portable, portable, train_one
from guidedrl.experiments.status import FINISHED, Kind, RunStatus, failed, in_use
from guidedrl.lock import holder, is_finished

BACKENDS = ("local", "ray")


class Pool(Protocol):
    """Where the runs of one :func:`run_all` train: the local processes here
    (:class:`_LocalPool`) or Ray's tasks (:class:`~guidedrl.experiments.cluster.RayPool`).
    ``slots`` runs train at once; :meth:`wait` gives the runs that ended since, with their
    status."""

    slots: int

    def free(self) -> bool: ...

    def start(self, cfg: TrainConfig) -> None: ...

    def wait(self, timeout: float) -> list[tuple[TrainConfig, RunStatus]]: ...

    def notes(self) -> list[str]: ...

    def close(self) -> None: ...


def _die_with_parent(parent_pid: int) -> None:
    """Make this process end when ``parent_pid`` does, even by SIGKILL."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        pr_set_pdeathsig = 1
        ctypes.CDLL(None).prctl(pr_set_pdeathsig, signal.SIGKILL)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(2.0)
        os._exit(1)

    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def _child(data: dict, conn, parent_pid: int) -> None:
    # Own process group: a Ctrl-C in the terminal reaches the study alone, which then
    # stops each run with one SIGTERM (train checkpoints at the next episode end).
    os.setpgrp()
    _die_with_parent(parent_pid)
    cfg = from_portable(data)
    conn.send(cfg if isinstance(cfg, RunStatus) else train_one(cfg))
    conn.close()


# How long a stopped study waits for its runs to write their checkpoints.
STOP_GRACE_S = 600.0


@contextlib.contextmanager
def _sigterm_as_ctrl_c() -> Iterator[None]:
    """SIGTERM (``kill``, the end of a session) stops a study as Ctrl-C does: each run
    at its next episode end with a checkpoint. By default it would end the driver at
    once, and its runs with it (they die with their parent) before they checkpoint."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: the caller handles signals
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class _LocalPool:
    """Fresh spawned interpreter per run (XLA flags apply per process), ``workers`` at once."""

    def __init__(self, workers: int):
        self.slots = workers
        self._ctx = mp.get_context("spawn")
        self._procs: dict[int, list] = {}  # pid -> [process, connection, config, status]

    def free(self) -> bool:
        return len(self._procs) < self.slots

    def start(self, cfg: TrainConfig) -> None:
        recv, send = self._ctx.Pipe(duplex=False)
        args = (portable(cfg), send, os.getpid())
        proc = self._ctx.Process(target=_child, args=args, daemon=True)
        proc.start()
        send.close()
        self._procs[proc.pid] = [proc, recv, cfg, None]

    def wait(self, timeout: float) -> list[tuple[TrainConfig, RunStatus]]:
        if not self._procs:
            return []
        handles = [h for p, conn, _, _ in self._procs.values() for h in (p.sentinel, conn)]
        wait(handles, timeout)
        finished = []
        for pid, entry in list(self._procs.items()):
            proc, conn, cfg, status = entry
            if status is None and conn.poll():
                try:
                    entry[3] = status = conn.recv()
                except EOFError:
                    pass
            if not proc.is_alive():
                proc.join()
                conn.close()
                if status is None:
                    code = proc.exitcode
                    how = f"killed by signal {-code}" if code < 0 else f"exit code {code}"
                    status = failed(f"the run's process died ({how})")
                finished.append((cfg, status))
                del self._procs[pid]
        return finished

    def notes(self) -> list[str]:
        return []  # nothing beyond the runs' statuses

    def close(self) -> None:
        # SIGTERM first: a run stops at its next episode end with a checkpoint to resume.
        # It is waited for up to STOP_GRACE_S (a slow machine's episode and a 1M-step
        # buffer's checkpoint take minutes); a second Ctrl-C or SIGTERM kills at once.
        if self._procs:
            print(
                f"stopping {len(self._procs)} running runs at their next episode end, "
                "with a checkpoint (Ctrl-C again: kill them now)",
                file=sys.stderr,
            )
        for proc, _, _, _ in self._procs.values():
            proc.terminate()
        deadline = time.monotonic() + STOP_GRACE_S
        try:
            for proc, _, _, _ in self._procs.values():
                proc.join(max(0.0, deadline - time.monotonic()))
        except KeyboardInterrupt:
            print("killing the runs: they resume from their last checkpoint", file=sys.stderr)
        for proc, conn, _, _ in self._procs.values():
            if proc.is_alive():
                proc.kill()
                proc.join()
            conn.close()
        self._procs.clear()


def _logged_step(cfg: TrainConfig, since: float) -> int | None:
    """The last step in a run's progress.csv if written after ``since`` (this study's
    start, so a stale interrupted run does not count), else None."""
    path = Path(cfg.run_dir) / "progress.csv"
    try:
        if path.stat().st_mtime < since:
            return None
        lines = path.read_bytes().splitlines()
        return int(lines[-1].split(b",")[0]) if len(lines) > 1 else 0
    except (OSError, ValueError):
        return None


@functools.cache
def _random_return(env_id: str) -> float | None:
    """A uniform random policy's mean return on ``env_id`` (the report's), or None where
    it cannot be rolled out here; once per process and id, a failure included (a study
    of many runs on an environment without a time limit rolls out to the limit once)."""
    from guidedrl.experiments.report.normalisation import random_policy_returns

    try:
        returns = random_policy_returns(env_id)
        return sum(returns) / len(returns)
    except Exception:  # a user's environment: the other findings still count
        return None


def _health(cfg: TrainConfig) -> list:
    """A finished run's health findings (:mod:`.health`), ``below-random`` included (its
    task's random return rolled out here); none where its directory cannot be read here
    (a cluster node's disk)."""
    from guidedrl.experiments.health import findings
    from guidedrl.experiments.runs import read_run

    try:
        run = read_run(cfg.run_dir)
    except (GuidedRLError, OSError):
        return []
    return findings(run, _random_return(cfg.env))


class _Monitor:
    """Live summary: one bar over all environment steps, and a line per finished run."""

    def __init__(self, todo: list[TrainConfig], log, progress: bool, slots: int):
        from tqdm import tqdm

        self.todo, self.log, self.slots = todo, log, slots
        self.t0 = time.time() - 1.0  # mtime resolution: a run's files are newer than this
        self.done = self.failed = self.skipped = 0
        self.steps: dict[str, int] = {}
        self.bar = tqdm(
            total=sum(c.steps for c in todo),
            unit="step",
            unit_scale=True,
            dynamic_ncols=True,
            disable=None if progress else True,  # None: off when not a terminal
            mininterval=1.0,
        )
        self._last_poll = 0.0

    def emit(self, line: str) -> None:
        if self.bar.disable:
            self.log(line)
        else:
            self.bar.write(line)

    def running(self, pending: list[TrainConfig]) -> int:
        return min(len(pending), self.slots)

    def finished(self, cfg: TrainConfig, status: RunStatus, pending: list[TrainConfig]) -> None:
        self.steps[cfg.run_dir] = cfg.steps
        if status.kind is Kind.DONE:
            self.done += 1
        elif status.skipped:
            self.skipped += 1
        else:
            self.failed += 1
        skipped = f", {self.skipped} skipped" if self.skipped else ""
        counts = (
            f"[{self.done + self.failed + self.skipped}/{len(self.todo)}: {self.done} done, "
            f"{self.running(pending)} running{skipped}, {self.failed} failed]"
        )
        self.emit(f"{counts} {cfg.run_dir}: {status.headline}")
        for finding in _health(cfg) if status.kind is Kind.DONE else []:
            self.emit(f"  {cfg.run_dir}: run health: {finding.kind}: {finding.text}")
        self.refresh(pending, force=True)

    def refresh(self, pending: list[TrainConfig], force: bool = False) -> None:
        now = time.time()
        if self.bar.disable or (not force and now - self._last_poll < 2.0):
            return
        self._last_poll = now
        for c in pending:
            step = _logged_step(c, self.t0)
            if step is not None:
                self.steps[c.run_dir] = step
        self.bar.n = sum(self.steps.values())
        self.bar.set_postfix_str(
            f"done {self.done}/{len(self.todo)}, running {self.running(pending)}, "
            f"failed {self.failed}",
            refresh=False,
        )
        self.bar.refresh()

    def close(self) -> None:
        self.bar.close()


def check_workers(workers: object) -> None:
    """ConfigError unless ``workers`` (runs at a time) is a positive integer."""
    check_count("--workers", workers)


def _check_arguments(configs, backend: str, workers: int, retries: int | None) -> None:
    if backend not in BACKENDS:
        raise GuidedRLError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    check_workers(workers)
    if retries is not None:
        check_count("--retries", retries, minimum=0)
    _check_distinct(configs)


def run_all(
    configs: list[TrainConfig],
    workers: int = 2,
    log=print,
    *,
    backend: str = "local",
    address: str | None = None,
    progress: bool = False,
    retries: int | None = None,
    notes: list[str] | None = None,
    on_end=None,
) -> dict[str, RunStatus]:
    """Train every config not yet finished; returns ``{run_dir: status}``, a
    :class:`~guidedrl.experiments.status.RunStatus`: done, finished before (``skipped
    (finished)``), in use (``skipped (in use by ...)``: another process trains it, or
    another study's driver claims it) or failed (``failed: <reason>``).

    ``retries``: how often the Ray backend submits a run again whose worker or node was
    lost (default :data:`~.cluster.DEFAULT_RETRIES`). ``notes`` gets a line for each
    thing the summary should say that no run's status does (a node that did not see the
    run directories). ``on_end(config, status)`` is called as each started run ends."""
    _check_arguments(configs, backend, workers, retries)
    status = {c.run_dir: FINISHED for c in configs if is_finished(c.run_dir)}
    todo = [c for c in configs if not is_finished(c.run_dir)]
    where = f"{workers} local workers" if backend == "local" else "Ray"
    log(f"{len(configs)} runs: {len(status)} finished, {len(todo)} to run on {where}")
    if not todo:
        return status
    # the pool's lines go through the monitor, made once the pool knows its slots
    pool = _open_pool(backend, workers, address, todo, retries, lambda line: monitor.emit(line))
    monitor = _Monitor(todo, log, progress, pool.slots)
    claims = Claims()
    code = _CodeWatch(monitor.emit, notes)
    pending: dict[str, TrainConfig] = {}

    def ended(cfg: TrainConfig, st: RunStatus) -> None:
        status[cfg.run_dir] = st
        pending.pop(cfg.run_dir, None)
        claims.release(cfg.run_dir)
        monitor.finished(cfg, st, list(pending.values()))
        if on_end is not None:
            on_end(cfg, st)

    queue = _Queue(todo, configs, status, ended)
    with _sigterm_as_ctrl_c():
        try:
            while queue or pending:
                while queue and pool.free():
                    cfg = queue.next(training=bool(pending))
                    if cfg is None:
                        break
                    # Another study process over the same runs may have claimed, finished
                    # or be training this one since the list was made: skip it.
                    try:
                        other = claims.take(cfg.run_dir)
                    except OSError as e:  # a file stands where its directory goes
                        ended(cfg, failed(f"{type(e).__name__}: {e}"))
                        continue
                    held = holder(cfg.run_dir) if other is None else other
                    if held is not None or is_finished(cfg.run_dir):
                        ended(cfg, FINISHED if held is None else in_use(held))
                        continue
                    code.check()
                    pool.start(cfg)
                    pending[cfg.run_dir] = cfg
                for cfg, st in pool.wait(timeout=1.0):
                    ended(cfg, st)
                claims.refresh()
                monitor.refresh(list(pending.values()))
        finally:
            if notes is not None:
                notes.extend(pool.notes())
            pool.close()
            claims.release_all()
            monitor.close()
    return status


class _CodeWatch:
    """Says once when the guidedrl source under this driver changed since it started:
    the runs it starts from then on import the new code (each run's config.json records
    its version; the config reaches them as :func:`~.one_run.portable` data, so a field
    added since loads at its default)."""

    NOTE = (
        "the guidedrl code changed since this study started; the runs started from now on "
        "train with the new code (restart the study to run all with one)"
    )

    def __init__(self, emit, notes: list[str] | None):
        from guidedrl.config.provenance import source_stamp

        self._stamp, self._emit, self._notes, self._said = source_stamp(), emit, notes, False

    def check(self) -> None:
        from guidedrl.config.provenance import source_stamp

        if not self._said and source_stamp() != self._stamp:
            self._said = True
            self._emit(f"note: {self.NOTE}")
            if self._notes is not None:
                self._notes.append(self.NOTE)


class _Queue:
    """The runs still to start, in order. :meth:`next` takes the first whose prerequisite
    (a student's teacher among this call's runs, :func:`prerequisite`) has finished; a
    run whose prerequisite ended otherwise ends failed, naming it (``ended``)."""

    def __init__(self, todo: list[TrainConfig], configs: list[TrainConfig], status, ended):
        self.runs = deque(todo)
        self.ours = {_key(c.run_dir): c.run_dir for c in configs}
        self.status, self.ended = status, ended

    def __bool__(self) -> bool:
        return bool(self.runs)

    def next(self, training: bool) -> TrainConfig | None:
        """The next run to start; None while every one waits (for a run ``training``;
        with none training the wait never ends, a cycle, and they all fail)."""
        for cfg in list(self.runs):
            pre = prerequisite(cfg)
            need = self.ours.get(_key(pre)) if pre else None
            st = self.status.get(need) if need is not None else None
            if need is None or (st is not None and st.kind in (Kind.DONE, Kind.FINISHED)):
                self.runs.remove(cfg)
                return cfg
            if st is not None:  # failed, or trained by another process
                self.runs.remove(cfg)
                self.ended(cfg, failed(f"its teacher {need} did not finish here: {st.headline}"))
        while self.runs and not training:
            self.ended(self.runs.popleft(), failed("its teacher waits for it in turn"))
        return None


def prerequisite(cfg: TrainConfig) -> str | None:
    """The run ``cfg`` needs finished before it starts: a distilled student's teacher."""
    if "distill" not in SECTIONS[cfg.algo]:
        return None
    return cfg.distill.teacher or None


def _key(run_dir: str | Path | None) -> str:
    """A run directory as one string however it is written (resolved; "" for none)."""
    return str(Path(run_dir).resolve()) if run_dir else ""


def _check_distinct(configs: list[TrainConfig]) -> None:
    """One run directory, one run: a list naming one twice is refused before any starts."""
    seen: set[str] = set()
    for c in configs:
        key = _key(c.run_dir)
        if key in seen:
            raise ConfigError(f"run directory {c.run_dir} is named by two runs of one call")
        seen.add(key)


def _open_pool(
    backend: str, workers: int, address, todo: list[TrainConfig], retries, notify
) -> Pool:
    if backend == "local":
        return _LocalPool(workers)
    from guidedrl.experiments.cluster import DEFAULT_RETRIES, RayPool

    if retries is None:
        retries = DEFAULT_RETRIES
    return RayPool(workers, address, todo, retries, notify)


__all__ = [
    "BACKENDS",
    "FINISHED",
    "Pool",
    "RunStatus",
    "check_workers",
    "config_differences",
    "in_use",
    "run_all",
]

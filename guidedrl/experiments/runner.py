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
- ``ray``: every run is a Ray task with one CPU and a fresh worker process
  (``max_calls=1``), on the cluster at ``address`` or on a local Ray instance with
  ``workers`` CPUs. Run directories must be on a filesystem the driver and every node
  share, and guidedrl must be installed on every node (and a user's environment module,
  unless the nodes share the driver's working directory, which workers search).

Runs are single-threaded (bit-reproducible); on a 2-core machine two of them side by
side were as fast as one two-threaded run after the other (``benchmarks/README.md`` has
the measurement), so ``workers`` should be the number of cores.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import os
import sys
import threading
import time
import traceback
from collections import deque
from multiprocessing.connection import wait
from pathlib import Path

from guidedrl.config import TrainConfig, results_of, without_provenance
from guidedrl.errors import GuidedRLError, check_count
from guidedrl.lock import RunFinished, RunInUse, holder, is_finished

BACKENDS = ("local", "ray")
_MAX_STATUS = 4000  # characters of a failure's traceback kept in its status


FINISHED = "skipped (finished)"
IN_USE = "skipped (in use by "  # + holder + ")": a run another process holds


def in_use(holder: str) -> str:
    """The status of a run another process holds (:mod:`guidedrl.lock`)."""
    return f"{IN_USE}{holder})"


def config_differences(cfg: TrainConfig) -> list[str] | None:
    """Keys (affecting results) where the run dir's saved config.json differs from
    ``cfg``, as ``"key saved -> wanted"``; None when there is no readable config.json."""
    try:
        saved = json.loads((Path(cfg.run_dir) / "config.json").read_text())
    except (OSError, ValueError):
        return None
    want = json.loads(json.dumps(cfg.results_dict()))  # tuples -> lists, as saved
    try:  # fields added since (absent from an older config.json) take their defaults
        known = TrainConfig.from_dict({**without_provenance(saved), "out": cfg.out})
        saved = json.loads(json.dumps(known.results_dict()))
    except (GuidedRLError, TypeError, ValueError):
        saved = results_of(saved)
    keys = sorted(set(saved) | set(want))
    return [f"{k} {saved.get(k)!r} -> {want.get(k)!r}" for k in keys if saved.get(k) != want.get(k)]


def _run_one(cfg: TrainConfig) -> str:
    import warnings

    from guidedrl.training import train

    # -v4 tasks are deliberate (cli.py filters the same notice).
    warnings.filterwarnings("ignore", message=r".*is out of date", category=DeprecationWarning)
    try:
        # An interrupted run of this very config continues from its last checkpoint
        # (train starts it over when it has none); anything else starts over.
        resume = config_differences(cfg) == []
        train(dataclasses.replace(cfg, overwrite=True, progress=False, threads=1), resume=resume)
        return "done"
    except RunInUse as e:  # another study process took it first
        return in_use(e.holder)
    except RunFinished:  # ... and finished it
        return FINISHED
    except Exception as e:  # reported per run; the study goes on
        status = f"failed: {type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}"
        return status[:_MAX_STATUS]


def _run_on_node(cfg: TrainConfig, cwd: str) -> str:
    """:func:`_run_one` on a Ray worker, with the driver's working directory (where a
    user's environment module usually is) on the module search path when this node has
    it, so that a ``module:id`` imports on the worker as it does in the driver. On
    other nodes the module must be installed, or shipped with Ray's ``runtime_env``."""
    if os.path.isdir(cwd) and cwd not in sys.path:
        sys.path.append(cwd)
    return _run_one(cfg)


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


def _child(cfg: TrainConfig, conn, parent_pid: int) -> None:
    # Own process group: a Ctrl-C in the terminal reaches the study alone, which then
    # stops each run with one SIGTERM (train checkpoints at the next episode end).
    os.setpgrp()
    _die_with_parent(parent_pid)
    conn.send(_run_one(cfg))
    conn.close()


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
        proc = self._ctx.Process(target=_child, args=(cfg, send, os.getpid()), daemon=True)
        proc.start()
        send.close()
        self._procs[proc.pid] = [proc, recv, cfg, None]

    def wait(self, timeout: float) -> list[tuple[TrainConfig, str]]:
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
                    status = f"failed: the run's process died ({how})"
                finished.append((cfg, status))
                del self._procs[pid]
        return finished

    def close(self) -> None:
        # SIGTERM first: a run stops at its next episode end with a checkpoint to resume.
        if self._procs:
            print(f"stopping {len(self._procs)} running runs", file=sys.stderr)
        for proc, _, _, _ in self._procs.values():
            proc.terminate()
        deadline = time.monotonic() + 60.0
        for proc, conn, _, _ in self._procs.values():
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join()
            conn.close()
        self._procs.clear()


def require_ray():
    """Import Ray or say how to install it."""
    try:
        import ray
    except ImportError:
        raise GuidedRLError(
            "the ray backend needs Ray, which is not installed: pip install 'guidedrl[ray]'"
        ) from None
    return ray


class _RayPool:
    """Every run a Ray task; Ray queues them by CPU, so every run is submitted at once."""

    def __init__(self, workers: int, address: str | None):
        ray = self._ray = require_ray()
        self._owned = not ray.is_initialized()
        if self._owned:
            try:
                if address is None:
                    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
                else:
                    ray.init(address=address, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as e:
                where = f"the Ray cluster at {address}" if address else "a local Ray instance"
                raise GuidedRLError(f"cannot start or join {where}: {e}") from None
        self.slots = int(ray.cluster_resources().get("CPU", workers))
        self._remote = ray.remote(num_cpus=1, max_calls=1, max_retries=0)(_run_on_node)
        self._refs: dict = {}  # ObjectRef -> config

    def free(self) -> bool:
        return True

    def start(self, cfg: TrainConfig) -> None:
        self._refs[self._remote.remote(cfg, os.getcwd())] = cfg

    def wait(self, timeout: float) -> list[tuple[TrainConfig, str]]:
        if not self._refs:
            return []
        ready, _ = self._ray.wait(
            list(self._refs), num_returns=len(self._refs), timeout=timeout, fetch_local=False
        )
        finished = []
        for ref in ready:
            cfg = self._refs.pop(ref)
            try:
                status = self._ray.get(ref)
            except Exception as e:  # a worker that died, a lost node
                status = f"failed: {type(e).__name__}: {str(e).splitlines()[0]}"
            finished.append((cfg, status))
        return finished

    def close(self) -> None:
        for ref in self._refs:
            self._ray.cancel(ref, force=True)
        self._refs.clear()
        if self._owned:
            self._ray.shutdown()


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

    def finished(self, cfg: TrainConfig, status: str, pending: list[TrainConfig]) -> None:
        self.steps[cfg.run_dir] = cfg.steps
        if status == "done":
            self.done += 1
        elif status.startswith("skipped"):
            self.skipped += 1
        else:
            self.failed += 1
        skipped = f", {self.skipped} skipped" if self.skipped else ""
        counts = (
            f"[{self.done + self.failed + self.skipped}/{len(self.todo)}: {self.done} done, "
            f"{self.running(pending)} running{skipped}, {self.failed} failed]"
        )
        self.emit(f"{counts} {cfg.run_dir}: {status.splitlines()[0]}")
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


def run_all(
    configs: list[TrainConfig],
    workers: int = 2,
    log=print,
    *,
    backend: str = "local",
    address: str | None = None,
    progress: bool = False,
) -> dict[str, str]:
    """Train every config not yet finished; returns ``{run_dir: status}`` where status is
    ``done``, ``skipped (finished)``, ``skipped (in use by ...)`` (another process trains
    it) or ``failed: <reason>``."""
    if backend not in BACKENDS:
        raise GuidedRLError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    check_workers(workers)
    status = {c.run_dir: FINISHED for c in configs if is_finished(c.run_dir)}
    todo = [c for c in configs if not is_finished(c.run_dir)]
    where = f"{workers} local workers" if backend == "local" else "Ray"
    log(f"{len(configs)} runs: {len(status)} finished, {len(todo)} to run on {where}")
    if not todo:
        return status
    pool = _LocalPool(workers) if backend == "local" else _RayPool(workers, address)
    monitor = _Monitor(todo, log, progress, pool.slots)
    queue = deque(todo)
    pending: dict[str, TrainConfig] = {}
    try:
        while queue or pending:
            while queue and pool.free():
                cfg = queue.popleft()
                # Another study process over the same runs may have finished or be
                # training this one since the list was made: skip it (it checks again).
                held = holder(cfg.run_dir)
                if is_finished(cfg.run_dir) or held is not None:
                    status[cfg.run_dir] = FINISHED if held is None else in_use(held)
                    monitor.finished(cfg, status[cfg.run_dir], list(pending.values()))
                    continue
                pool.start(cfg)
                pending[cfg.run_dir] = cfg
            for cfg, st in pool.wait(timeout=1.0):
                status[cfg.run_dir] = st
                del pending[cfg.run_dir]
                monitor.finished(cfg, st, list(pending.values()))
            monitor.refresh(list(pending.values()))
    finally:
        pool.close()
        monitor.close()
    return status

"""Run many training runs on this machine: one single-threaded process per worker.

Finished runs (their ``policy.safetensors`` exists) are skipped; an interrupted run
(a run directory without it) is restarted from scratch; a failed run is reported and
does not stop the others. Two single-threaded runs on this 2-core machine use it
better than one run with two XLA threads (the update does not parallelise).
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from guidedrl.config import TrainConfig


def is_finished(cfg: TrainConfig) -> bool:
    return (Path(cfg.run_dir) / "policy.safetensors").is_file()


def _run_one(cfg: TrainConfig) -> str:
    from guidedrl.train import train

    try:
        train(dataclasses.replace(cfg, overwrite=True, progress=False, threads=1))
        return "done"
    except Exception as e:  # reported per run; the study goes on
        return f"failed: {type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}"


def run_all(configs: list[TrainConfig], workers: int = 2, log=print) -> dict[str, str]:
    """Train every config not yet finished; returns ``{run_dir: status}``."""
    status = {c.run_dir: "skipped (finished)" for c in configs if is_finished(c)}
    todo = [c for c in configs if not is_finished(c)]
    log(f"{len(configs)} runs: {len(status)} finished, {len(todo)} to run on {workers} workers")
    ctx = mp.get_context("spawn")  # fresh interpreters: XLA flags apply per process
    with ProcessPoolExecutor(workers, mp_context=ctx, max_tasks_per_child=1) as pool:
        futures = {pool.submit(_run_one, c): c for c in todo}
        for fut in as_completed(futures):
            cfg = futures[fut]
            status[cfg.run_dir] = fut.result()
            done = sum(s == "done" for s in status.values())
            log(f"[{done}/{len(todo)}] {cfg.run_dir}: {status[cfg.run_dir].splitlines()[0]}")
    return status

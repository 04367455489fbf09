"""What a study costs before it runs: ``guidedrl study FILE --plan``.

For every run of the study (its budget, seeds and slices as given), the time from its
algorithm's reference rate (``AlgorithmRow.reference_rate``: end-to-end environment steps
per second of one single-threaded run at the default sizes, measured on the 2-core
machine of ``benchmarks/README.md``), and its replay buffer's memory from the task's
dimensions (the buffer stores each transition once, whatever the history length:
histories are gathered when a batch is drawn). The totals are core-hours, hours on this
machine with ``--workers`` runs side by side, and hours on a cluster of ``--nodes`` nodes
with ``--cores`` single-threaded runs each. Estimates, not measurements — so where runs
of the study have finished (in its ``out``, or its ``publish`` directory), the plan says
so, counts only the runs left, and estimates each of them by the median measured
training time (``time_elapsed`` of progress.csv's last row) of the finished runs of its
row and cell, the machine's own rate under its own load; a row or cell with no finished
run by its reference estimate times the machine's factor (the median of measured /
reference estimate over the finished runs).
"""

from __future__ import annotations

import statistics
from collections import Counter
from pathlib import Path

from guidedrl.config.algorithms import ALGORITHMS
from guidedrl.experiments.runs import last_progress_row
from guidedrl.experiments.study import finished_in_publish, published, stale_in_publish
from guidedrl.lock import is_finished


def buffer_bytes(capacity: int, obs_dim: int, state_dim: int, act_dim: int) -> int:
    """The replay buffer's arrays for ``capacity`` transitions: a one-row buffer's bytes
    (``ReplayBuffer.nbytes``, the one account of its columns) times ``capacity``."""
    from guidedrl.history import HistorySpec
    from guidedrl.training.buffer import ReplayBuffer

    row = ReplayBuffer(1, obs_dim, state_dim, act_dim, HistorySpec(obs_dim, act_dim, 0))
    return capacity * row.nbytes


def _dims(env_id: str) -> tuple[int, int, int]:
    from guidedrl.envs import make

    env = make(env_id)
    try:
        _, info = env.reset(seed=0)
        state = len(info.get("state", ())) or env.observation_space.shape[0]
        return env.observation_space.shape[0], state, env.action_space.shape[0]
    finally:
        env.close()


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:,.1f} h" if seconds >= 3600 else f"{seconds / 60:,.0f} min"


def training_seconds(run_dir: Path) -> float | None:
    """A run's training time in seconds (``time_elapsed`` of its progress.csv's last
    row); None where it says none."""
    try:
        return float(last_progress_row(run_dir)["time_elapsed"])
    except (OSError, IndexError, KeyError, ValueError):
        return None


def _finished(study, run) -> tuple[bool, float | None]:
    """Whether ``run`` finished — in the study's out, or published only (which the study
    skips as well) — and its measured time (None where it says none)."""
    run_dir = Path(run.config.run_dir)
    if is_finished(run_dir):
        return True, training_seconds(run_dir)
    if finished_in_publish(study, run):
        return True, training_seconds(published(study, run_dir))
    return False, None


def plan_lines(study, workers: int, nodes: int, cores: int) -> list[str]:
    """The plan of ``study`` (a loaded :class:`~guidedrl.experiments.study_file.Study`)."""
    reference: dict[str, float] = {}
    measured: dict[tuple[str, str], list[float]] = {}  # (row, cell): finished runs' seconds
    todo, ratios, peak = [], [], 0
    dims: dict[str, tuple[int, int, int]] = {}
    for r in study.runs:
        cfg = r.config
        reference.setdefault(f"{r.algorithm} ({cfg.algo})", cfg.steps / _rate(cfg.algo))
        finished, seconds = _finished(study, r)
        if not finished:
            todo.append(r)
        elif seconds is not None:  # a finished run that says no time is done, unmeasured
            measured.setdefault((r.algorithm, r.cell), []).append(seconds)
            ratios.append(seconds / (cfg.steps / _rate(cfg.algo)))
        if cfg.env not in dims:
            dims[cfg.env] = _dims(cfg.env)
        capacity = min(cfg.buffer_size, cfg.steps)
        peak = max(peak, buffer_bytes(capacity, *dims[cfg.env]))
    median = {k: statistics.median(v) for k, v in measured.items()}
    # this machine against the reference: the median of measured / reference time
    factor = statistics.median(ratios) if ratios else 1.0

    def estimate(r) -> float:
        fallback = factor * r.config.steps / _rate(r.config.algo)
        return median.get((r.algorithm, r.cell), fallback)

    total = sum(estimate(r) for r in todo)
    n = len(study.runs)
    counts = Counter(r.algorithm for r in study.runs)
    runs = ", ".join(f"{k} x{v}" for k, v in counts.items())
    lines = [
        f"{study.path}: {n} runs at {study.budget:,} steps, seeds {list(study.seeds)} ({runs})",
        "per run, at the reference rates of benchmarks/README.md (one core each):",
        *(f"  {name}: {_hours(s)}" for name, s in reference.items()),
    ]
    if len(todo) < n:
        lines += [
            f"finished: {n - len(todo)} of {n} runs, "
            f"{_hours(sum(map(sum, measured.values())))} of training, {factor:.1f}x their "
            "reference estimates (median); each run left is estimated by the median "
            "measured time of its row and cell where one finished, else by its reference "
            f"estimate x {factor:.1f} (this machine, its load as it was):",
            *(
                f"  {row} on {cell}: {_hours(median[row, cell])} measured "
                f"({len(measured[row, cell])} run{'s' * (len(measured[row, cell]) > 1)})"
                for row, cell in measured
            ),
        ]
    if not todo:
        return [*lines, "nothing left to run"]
    longest = max(estimate(r) for r in todo)
    left = f"the {len(todo)} runs left" if len(todo) < n else "in all"
    if stale := [r for r in todo if stale_in_publish(study, r)]:
        versions = ", ".join(sorted({str(r.retrain_before) for r in stale}))
        left += f" ({len(stale)} of them published by a guidedrl older than {versions})"
    mem = peak * min(workers, len(todo))
    lines += [
        f"{left}: {total / 3600:,.0f} core-hours",
        f"this machine, --workers {workers}: {_hours(total / workers)}",
        f"a cluster of {nodes} nodes x {cores} runs each: "
        f"{_hours(max(total / (nodes * cores), longest))} (no shorter than its longest run)",
        f"memory: the largest replay buffer {peak / 2**20:,.0f} MiB per run, "
        f"{_bytes(mem)} for --workers {workers}, plus about 0.8 GB of process (JAX, the "
        "simulator, the agent) per run (progress.csv's peak_rss_mib measures a run's)",
    ]
    return lines


def _rate(algo: str) -> float:
    return ALGORITHMS[algo].reference_rate


def _bytes(n: int) -> str:
    return f"{n / 2**30:,.1f} GiB" if n >= 2**30 else f"{n / 2**20:,.0f} MiB"

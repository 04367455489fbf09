"""What a study costs before it runs: ``guidedrl study FILE --plan``.

For every run of the study (its budget, seeds and slices as given), the time from its
algorithm's reference rate (``AlgorithmRow.reference_rate``: end-to-end environment steps
per second of one single-threaded run at the default sizes, measured on the 2-core
machine of ``benchmarks/README.md``), and its replay buffer's memory from the task's
dimensions (the buffer stores each transition once, whatever the history length:
histories are gathered when a batch is drawn). The totals are core-hours, hours on this
machine with ``--workers`` runs side by side, and hours on a cluster of ``--nodes`` nodes
with ``--cores`` single-threaded runs each. Estimates, not measurements: a measured
per-run time (``time_elapsed`` in progress.csv) is what to plan the rest by.
"""

from __future__ import annotations

import math
from collections import Counter

from guidedrl.config.algorithms import ALGORITHMS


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


def plan_lines(study, workers: int, nodes: int, cores: int) -> list[str]:
    """The plan of ``study`` (a loaded :class:`~guidedrl.experiments.study_file.Study`)."""
    per_algo: dict[str, float] = {}
    total, peak = 0.0, 0
    dims: dict[str, tuple[int, int, int]] = {}
    for r in study.runs:
        cfg = r.config
        seconds = cfg.steps / ALGORITHMS[cfg.algo].reference_rate
        per_algo.setdefault(f"{r.algorithm} ({cfg.algo})", seconds)
        total += seconds
        if cfg.env not in dims:
            dims[cfg.env] = _dims(cfg.env)
        capacity = min(cfg.buffer_size, cfg.steps)
        peak = max(peak, buffer_bytes(capacity, *dims[cfg.env]))
    n = len(study.runs)
    counts = Counter(r.algorithm for r in study.runs)
    runs = ", ".join(f"{k} x{v}" for k, v in counts.items())
    lines = [
        f"{study.path}: {n} runs at {study.budget:,} steps, seeds {list(study.seeds)} ({runs})",
        "per run, at the reference rates of benchmarks/README.md (one core each):",
        *(f"  {name}: {_hours(s)}" for name, s in per_algo.items()),
        f"in all: {total / 3600:,.0f} core-hours",
        f"this machine, --workers {workers}: {_hours(total / workers)}",
        f"a cluster of {nodes} nodes x {cores} runs each: "
        f"{_hours(max(total / (nodes * cores), max(per_algo.values())))} "
        f"(no shorter than its longest run)",
        f"memory: the largest replay buffer {peak / 2**20:,.0f} MiB per run, "
        f"{math.ceil(peak * min(workers, n) / 2**30)} GiB for --workers {workers}, plus about "
        "0.8 GB of process (JAX, the simulator, the agent) per run",
    ]
    return lines

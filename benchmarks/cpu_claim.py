"""One run per core: each run on a CPU of its own (guidedrl.runtime.claim_cpu) against
runs free to use every CPU (GUIDEDRL_CLAIM_CPU=0), as a study with --workers N trains.

XLA's CPU client sizes its thread pool by the CPUs a process may use, whatever
XLA_FLAGS say, so on a 2-core machine each of two unpinned runs keeps two pool threads
busy and the four wait for each other. This starts N identical `guidedrl train`
processes at once (N = the CPUs this process may use, by default), twice per mode and
alternating the modes, and prints each mode's median wall time per run, its
env-steps/s per run, and their ratio. It also checks that a run's results do not depend
on where it ran: every progress.csv column but the machine's own (time, memory) must be
equal across the runs and the modes.

    python benchmarks/cpu_claim.py [--steps 6000] [--runs N] [--repeats 2]

Run it on an otherwise idle machine: the result is a ratio of two modes measured in the
same run, but another job on the cores changes both.
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MACHINE = {"steps_per_second", "time_elapsed", "peak_rss_mib"}


def batch(mode: str, runs: int, steps: int, root: Path) -> tuple[float, list[dict]]:
    """Start ``runs`` identical runs at once; (median wall seconds, their last rows)."""
    env = {**os.environ, "GUIDEDRL_CLAIM_CPU": "1" if mode == "claimed" else "0"}
    procs, outs = [], []
    for i in range(runs):
        out = root / f"{mode}-{time.monotonic_ns()}-{i}"
        outs.append(out)
        cmd = [
            sys.executable, "-m", "guidedrl", "train", "--algo", "sac",
            "--env", "guidedrl/POMDP-HalfCheetah-v4", "--steps", str(steps),
            "--start-steps", "1000", "--update-after", "1000", "--eval-every", str(steps),
            "--eval-episodes", "1", "--seed", "0", "--out", str(out), "--no-tensorboard",
        ]  # fmt: skip
        procs.append((time.perf_counter(), subprocess.Popen(cmd, env=env, **QUIET)))
    walls = []
    for start, p in procs:
        if p.wait() != 0:
            sys.exit(f"cpu_claim: a {mode} run failed (exit code {p.returncode})")
        walls.append(time.perf_counter() - start)
    rows = [list(csv.DictReader(open(o / "progress.csv")))[-1] for o in outs]
    return statistics.median(walls), rows


QUIET = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=6000)
    p.add_argument("--runs", type=int, default=len(os.sched_getaffinity(0)))
    p.add_argument("--repeats", type=int, default=2)
    args = p.parse_args()
    walls: dict[str, list[float]] = {"free": [], "claimed": []}
    rates: dict[str, list[float]] = {"free": [], "claimed": []}
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for mode in ("free", "claimed"):
                wall, rows = batch(mode, args.runs, args.steps, Path(tmp))
                walls[mode].append(wall)
                rates[mode] += [float(r["steps_per_second"]) for r in rows]
                results += [{k: v for k, v in r.items() if k not in MACHINE} for r in rows]
    print(f"{args.runs} runs at once, {args.steps:,} steps of SAC on POMDP-HalfCheetah each, "
          f"{args.repeats} batches per mode, {os.cpu_count()} CPUs")  # fmt: skip
    for mode in walls:
        wall, rate = statistics.median(walls[mode]), statistics.median(rates[mode])
        print(f"  {mode:8s} wall per run {wall:6.1f} s (median), "
              f"env-steps/s per run over the last window {rate:6.1f}")  # fmt: skip
    ratio = statistics.median(walls["free"]) / statistics.median(walls["claimed"])
    print(f"  claimed / free speed (wall): {ratio:.2f}x")
    same = all(r == results[0] for r in results)
    print(f"  results identical across runs and modes: {same}")
    if not same:
        sys.exit("cpu_claim: a run's results depended on where it ran")


if __name__ == "__main__":
    main()

"""Cost of a resumable checkpoint with a full 1,000,000-transition replay buffer.

guidedrl/POMDP-HalfCheetah-v4 sizes with H = 4 and a guided-SAC agent (the largest
agent). Prints the median write and verify time over 3 writes, the size on disk, and
the write time as a share of the training time between two checkpoints at the default
interval (50,000 steps at the measured end-to-end rate, ``--sps``; the SAC figure from
benchmarks/throughput.py on this machine by default). Target: < 2 %. The buffer is saved
incrementally, so a checkpoint writes the 50,000 new rows, not all 1,000,000.

    python benchmarks/checkpoint_cost.py --sps 380
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import jax  # noqa: E402
import numpy as np  # noqa: E402

from guidedrl.algos import make_algorithm  # noqa: E402
from guidedrl.config import TrainConfig  # noqa: E402
from guidedrl.history import HistorySpec  # noqa: E402
from guidedrl.training.buffer import ReplayBuffer  # noqa: E402
from guidedrl.training.checkpoint import check_run_checkpoint, write_run_checkpoint  # noqa: E402

N, OBS, ACT, H = 1_000_000, 17, 6, 4


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sps", type=float, default=380.0, help="training env-steps/s")
    p.add_argument("--interval", type=int, default=50_000)
    a = p.parse_args()
    spec = HistorySpec(OBS, ACT, H, True)
    buf = ReplayBuffer(N, OBS, OBS, ACT, spec)
    rng = np.random.default_rng(0)
    for arr in (buf.obs, buf.next_obs, buf.state, buf.next_state, buf.action):
        arr[:] = rng.standard_normal(arr.shape, dtype=np.float32)
    buf.episode_step[:] = np.arange(N) % 1000
    buf.time[:] = np.arange(N)
    buf.ptr, buf.size, buf.total = 0, N, N
    algo = make_algorithm(TrainConfig(algo="guided-sac", env="guidedrl/POMDP-HalfCheetah-v4"), ACT)
    agent = algo.init(jax.random.key(0), spec.dim, OBS)

    def write(d: Path, step: int) -> float:
        t = time.perf_counter()
        write_run_checkpoint(d, step, agent, buf, {})
        return time.perf_counter() - t

    with tempfile.TemporaryDirectory(dir=".") as tmp:
        d = Path(tmp)
        first = write(d, N)  # the first checkpoint holds every stored row
        steady = []
        for k in range(1, 4):  # later ones add only the rows since the previous one
            buf.set_counters(N + k * a.interval)
            steady.append(write(d, N + k * a.interval))
        ckpt = sorted(d.glob("checkpoints/step-*"))[-1]
        t = time.perf_counter()
        check_run_checkpoint(ckpt)
        verify = time.perf_counter() - t
        size = sum(f.stat().st_size for f in (d / "checkpoints").rglob("*") if f.is_file())
    w = statistics.median(steady)
    train_time = a.interval / a.sps
    print(
        f"{N:,} transitions (HalfCheetah, H=4) + guided-SAC agent; 2 checkpoints kept: "
        f"{size / 1e6:.0f} MB on disk"
    )
    print(
        f"first checkpoint (all rows): {first:.2f} s; each later one (+{a.interval:,} rows, "
        f"incl. fsync and SHA-256): median {w:.2f} s over 3; verify on resume: {verify:.2f} s"
    )
    print(
        f"share of training time at one checkpoint per {a.interval:,} steps at "
        f"{a.sps:.0f} steps/s ({train_time:.0f} s): {100 * w / train_time:.2f} % "
        f"(target < 2 %); the first: {100 * first / train_time:.2f} %"
    )


if __name__ == "__main__":
    main()

"""What recurrence costs here: recurrent SAC's jitted update against MLP SAC with H = 4.

At HalfCheetah's sizes (17 observations, 6 actions, [256, 256] heads), for recurrent SAC
with windows of ``B x L`` steps (Ni et al.'s 64 x 64 and smaller ones) and for SAC on a
4-step history (batch 100): the FLOPs of one gradient step (XLA's cost analysis of the
compiled update), gradient steps/s of the jitted 50-step update, the GFLOP/s that makes
against a chain of batch-100 [256, 256] matmuls measured in the same run, and the
env-steps/s this allows at one gradient step per environment step. With ``--end-to-end``
it also trains each on guidedrl/POMDP-HalfCheetah-v4 for 2,000 steps with updates and
reads the measured env-steps/s from progress.csv.

    python benchmarks/recurrent_cost.py [--repeats 3] [--end-to-end]
"""

from __future__ import annotations

import os

os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"

import argparse  # noqa: E402
import csv  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from update_ceiling import matmul_rate  # noqa: E402

from guidedrl.algos import make_algorithm  # noqa: E402
from guidedrl.batches import Batch, SequenceBatch  # noqa: E402
from guidedrl.config import RecurrentConfig, TrainConfig  # noqa: E402

OBS, ACT, STEPS = 17, 6, 50


def timed(algo, agent, batches, repeats: int) -> float:
    agent, m = algo.update(agent, batches[0])  # compile
    jax.block_until_ready(m)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        for b in batches:
            agent, m = algo.update(agent, b)
        jax.block_until_ready(m)
        times.append((time.perf_counter() - t) / (len(batches) * STEPS))
    return 1.0 / float(np.median(times))


def flops_of(algo, agent, one) -> float:
    cost = jax.jit(algo._update).lower(agent, one).compile().cost_analysis()
    return (cost[0] if isinstance(cost, list) else cost)["flops"]


def recurrent(b: int, length: int, repeats: int) -> tuple[float, float]:
    rc = RecurrentConfig(seq_len=length, seq_batch=b)
    cfg = TrainConfig(algo="recurrent-sac", env="HalfCheetah-v4", recurrent=rc)
    algo = make_algorithm(cfg, ACT)
    agent = algo.init(jax.random.key(0, impl="rbg"), OBS, OBS)
    rng = np.random.default_rng(0)

    def batch(g):
        def f(*s):
            return jnp.asarray(rng.standard_normal((g, b, length, *s), dtype=np.float32))

        ones = jnp.ones((g, b, length))
        return SequenceBatch(f(OBS), f(ACT), f(), jnp.tanh(f(ACT)), f(), f(OBS), 0 * ones, ones)

    flops = flops_of(algo, agent, batch(1))
    return timed(algo, agent, [batch(STEPS) for _ in range(2)], repeats), flops


def mlp_h4(repeats: int) -> tuple[float, float]:
    cfg = TrainConfig(algo="sac", env="HalfCheetah-v4", history=4)
    algo = make_algorithm(cfg, ACT)
    x = OBS + 4 * (OBS + ACT + 1)
    agent = algo.init(jax.random.key(0, impl="rbg"), x, OBS)
    rng = np.random.default_rng(0)

    def batch(g):
        def f(*s):
            return jnp.asarray(rng.standard_normal((g, 100, *s), dtype=np.float32))

        return Batch(f(x), jnp.tanh(f(ACT)), f(), f(x), jnp.zeros((g, 100)), f(OBS), f(OBS))

    flops = flops_of(algo, agent, batch(1))
    return timed(algo, agent, [batch(STEPS) for _ in range(4)], repeats), flops


def end_to_end(args: list[str]) -> float:
    from guidedrl.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        common = ["--env", "guidedrl/POMDP-HalfCheetah-v4", "--steps", "3000"]
        common += ["--start-steps", "1000", "--update-after", "1000", "--eval-every", "1000"]
        common += ["--eval-episodes", "1", "--no-progress", "--no-tensorboard"]
        assert main(["train", *args, *common, "--out", str(out)]) == 0
        with open(out / "progress.csv", newline="") as f:
            last = list(csv.DictReader(f))[-1]  # steps 2,001-3,000: updates and one eval
        return float(last["steps_per_second"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--end-to-end", action="store_true")
    a = p.parse_args()
    peer = matmul_rate(100, a.repeats)
    print(f"peer: 100 x 256 @ 256 x 256 matmuls at {peer:.1f} GFLOP/s (one thread)")
    rows = [("sac, H = 4, batch 100", *mlp_h4(a.repeats))]
    for b, length in ((64, 64), (32, 32), (16, 32), (16, 16)):
        rows.append((f"recurrent-sac, {b} x {length} windows", *recurrent(b, length, a.repeats)))
    base = rows[0][1]
    for name, rate, flops in rows:
        gf = rate * flops / 1e9
        print(
            f"{name:>34}: {flops / 1e9:6.2f} GFLOP/step, {rate:7.1f} gradient steps/s "
            f"({rate / base:.3f}x sac H=4), {gf:6.1f} GFLOP/s = {gf / peer:.2f}x the matmuls"
        )
    if a.end_to_end:
        sac = end_to_end(["--algo", "sac", "--history", "4"])
        rec = end_to_end(["--algo", "recurrent-sac"])
        print(
            f"end to end, env-steps/s: sac H=4 {sac:.1f}, recurrent-sac {rec:.1f} "
            f"({rec / sac:.3f}x)"
        )


if __name__ == "__main__":
    main()

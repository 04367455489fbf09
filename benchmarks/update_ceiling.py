"""How close the jitted update is to this CPU's matmul speed, and what the PRNG costs.

For SAC, TD3 and guided SAC at HalfCheetah's sizes (batch 100, [256, 256]) it prints
the FLOPs of one gradient step (XLA's own cost analysis of the compiled update), the
gradient steps/s of the jitted 50-step update alone, and the GFLOP/s that makes. The peer,
measured in the same run on one thread: a chain of float32 matmuls of the networks' hidden
shape, 100 x 256 @ 256 x 256 (what the update is made of), 200 rows (one network on two
batches at once, as guided SAC's critic scores both actors) and 1000 rows (a large
batch). Their ratio is how far the update is from the ceiling of its own matmuls.
Last, SAC's update with the default threefry PRNG against rbg (guidedrl.runtime.PRNG_IMPL).

    python benchmarks/update_ceiling.py [--repeats 5]
"""

from __future__ import annotations

import os

os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"

import argparse  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from guidedrl.algos import make_algorithm  # noqa: E402
from guidedrl.batches import Batch  # noqa: E402
from guidedrl.config import TrainConfig  # noqa: E402

OBS, ACT, STEPS, BATCH = 17, 6, 50, 100  # HalfCheetah; one 50-step update phase


def update_rate(algo_name: str, impl: str, repeats: int) -> tuple[float, float]:
    """(gradient steps/s of the jitted update, FLOPs per gradient step)."""
    history = 4 if algo_name == "guided-sac" else 0
    cfg = TrainConfig(algo=algo_name, env="HalfCheetah-v4", history=history)
    algo = make_algorithm(cfg, ACT)
    x_dim = OBS + history * (OBS + ACT + 1)
    state = algo.init(jax.random.key(0, impl=impl), x_dim, OBS)
    rng = np.random.default_rng(0)

    def batch(g: int) -> Batch:
        def f(*shape):
            return jnp.asarray(rng.standard_normal((g, BATCH, *shape), dtype=np.float32))

        return Batch(
            f(x_dim), jnp.tanh(f(ACT)), f(), f(x_dim), jnp.zeros((g, BATCH)), f(OBS), f(OBS)
        )

    cost = jax.jit(algo._update).lower(state, batch(1)).compile().cost_analysis()
    flops = (cost[0] if isinstance(cost, list) else cost)["flops"]
    batches = [batch(STEPS) for _ in range(4)]
    state, m = algo.update(state, batches[0])  # compile
    jax.block_until_ready(m)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        for i in range(8):
            state, m = algo.update(state, batches[i % 4])
        jax.block_until_ready(m)
        times.append((time.perf_counter() - t) / (8 * STEPS))
    return 1.0 / float(np.median(times)), flops


def matmul_rate(rows: int, repeats: int, width: int = 256, chain: int = 200) -> float:
    """GFLOP/s of ``chain`` dependent (rows x width) @ (width x width) float32 matmuls."""
    x = jnp.ones((rows, width), jnp.float32)
    w = jnp.eye(width, dtype=jnp.float32) * 0.999

    @jax.jit
    def run(x, w):
        return jax.lax.scan(lambda c, _: (c @ w, None), x, None, length=chain)[0]

    run(x, w).block_until_ready()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        run(x, w).block_until_ready()
        times.append(time.perf_counter() - t)
    return 2.0 * rows * width * width * chain / float(np.median(times)) / 1e9


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    small, double, large = (matmul_rate(rows, a.repeats) for rows in (BATCH, 2 * BATCH, 1000))
    print(
        f"matmul N x 256 @ 256 x 256, GFLOP/s: N=100 {small:6.1f}, N=200 {double:6.1f}, "
        f"N=1000 {large:6.1f}"
    )
    for name in ("sac", "td3", "guided-sac"):
        rate, flops = update_rate(name, "rbg", a.repeats)
        gf = rate * flops / 1e9
        print(
            f"{name:>10}: {flops / 1e6:6.1f} MFLOP/step, {rate:6.1f} steps/s = {gf:6.1f} GFLOP/s "
            f"= {gf / small:.2f}x the batch-100 matmul rate ({gf / large:.2f}x the large one)"
        )
    threefry, _ = update_rate("sac", "threefry2x32", a.repeats)
    rbg, _ = update_rate("sac", "rbg", a.repeats)
    print(
        f"sac update, threefry {threefry:.1f} vs rbg {rbg:.1f} steps/s: rbg {rbg / threefry:.2f}x"
    )


if __name__ == "__main__":
    main()

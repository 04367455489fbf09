"""The arm of a gradient-step cost benchmark (``remedy_cost.py``, ``belief_cost.py``): an
algorithm built from a config, its agent, two stacks of random batches (or windows) at
HalfCheetah's sizes, and the seconds per gradient step of its jitted update."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from guidedrl.algos import make_algorithm
from guidedrl.batches import Batch, SequenceBatch

OBS, ACT, STEPS, BATCH, HISTORY = 17, 6, 50, 100, 4  # HalfCheetah; one update phase


RECURRENT_STEPS = 5  # a recurrent update's phase: its windows cost ~100x a batch's


class Arm:
    """``cfg``'s algorithm on random batches (a recurrent algorithm's: windows of its
    length, with the state where it asks); :meth:`seconds_per_step` times it."""

    def __init__(self, cfg):
        from guidedrl.algos.recurrent import RecurrentAlgorithm

        self.algo = make_algorithm(cfg, ACT)
        recurrent = isinstance(self.algo, RecurrentAlgorithm)
        x_dim = OBS if recurrent else OBS + HISTORY * (OBS + ACT + 1)
        self.steps = RECURRENT_STEPS if recurrent else STEPS
        self.state = self.algo.init(jax.random.key(0), x_dim, OBS)
        rng = np.random.default_rng(0)
        lead = (self.algo.window_batch, self.algo.window) if recurrent else (BATCH,)

        def f(*shape):
            shape = (self.steps, *lead, *shape)
            return jnp.asarray(rng.standard_normal(shape, dtype=np.float32))

        def batch():
            if recurrent:
                state = f(OBS) if self.algo.needs_state else None
                ones = jnp.ones((self.steps, *lead))
                return SequenceBatch(f(OBS), f(ACT), f(), jnp.tanh(f(ACT)), f(), f(OBS),
                                     jnp.zeros_like(ones), ones, state)  # fmt: skip
            zeros = jnp.zeros((self.steps, *lead))
            return Batch(f(x_dim), jnp.tanh(f(ACT)), f(), f(x_dim), zeros, f(OBS), f(OBS))

        self.batches = [batch() for _ in range(2)]
        self.state, m = self.algo.update(self.state, self.batches[0])  # compile
        jax.block_until_ready(m)

    def seconds_per_step(self, phases: int = 6) -> float:
        t = time.perf_counter()
        for i in range(phases):
            self.state, m = self.algo.update(self.state, self.batches[i % 2])
        jax.block_until_ready(m)
        return (time.perf_counter() - t) / (phases * self.steps)


def halfcheetah_arm(algo: str, sac: dict, **fields) -> Arm:
    """An arm of ``algo`` at HalfCheetah's sizes on the 4-step history, tuned temperature
    (SAC's section ``sac`` plus ``fields``; ``guided=GuidedSACConfig(...)`` for guided SAC)."""
    from guidedrl.config import RECURRENT_ALGOS, SACConfig, TrainConfig

    config = SACConfig(tune_alpha=True, **sac)
    history = 0 if algo in RECURRENT_ALGOS else HISTORY  # an encoder reads the episode
    return Arm(TrainConfig(algo=algo, env="HalfCheetah-v4", history=history, sac=config, **fields))


def median_seconds(arms: dict, repeats: int) -> dict:
    """Each arm's median seconds per gradient step over ``repeats`` rounds, the arms
    interleaved within a round (a machine's drift reaches them all alike)."""
    times = {key: [] for key in arms}
    for _ in range(repeats):
        for key, arm in arms.items():
            times[key].append(arm.seconds_per_step())
    return {key: float(np.median(t)) for key, t in times.items()}

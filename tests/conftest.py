import os
from pathlib import Path

import numpy as np
import pytest

# One XLA thread: bit-reproducible results (set before anything imports JAX).
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)
os.environ.setdefault("MUJOCO_GL", "egl")
# One persistent XLA compilation cache for the whole suite, shared by its xdist workers,
# the training processes the CLI tests start and the Ray workers: a program compiled once
# is loaded, not compiled again, by every later process (it roughly halves the time of the
# tests that start processes; the results are the same, bit for bit). In the checkout,
# ignored by git; a fresh clone starts with it empty. JAX's cache key names the platform
# ("cpu"), not the CPU's instruction set, and XLA compiles for the host's (AVX2 and AVX-512
# code differ in the last bits, and one does not run on the other): one folder per CPU.


def _cpu_id() -> str:
    import hashlib
    import platform

    try:
        with open("/proc/cpuinfo") as f:
            lines = [ln for ln in f if ln.startswith(("model name", "flags"))]
        text = "".join(sorted(set(lines)))
    except OSError:
        text = platform.processor()
    return hashlib.sha256(f"{platform.machine()} {text}".encode()).hexdigest()[:12]


os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR",
    str(Path(__file__).resolve().parent.parent / ".jax-cache" / _cpu_id()),
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")


def small_config(out, **fields):
    """The small, quiet run that most tests train: POMDP-Hopper, 300 steps, one
    16-unit layer, 100 warm-up steps, one evaluation episode at the end; ``fields``
    override any of it."""
    from guidedrl.config import TrainConfig

    base = dict(
        env="guidedrl/POMDP-Hopper-v4",
        steps=300,
        start_steps=100,
        update_after=100,
        eval_every=300,
        eval_episodes=1,
        hidden_sizes=(16,),
        out=str(out),
        progress=False,
        tensorboard=False,
    )
    return TrainConfig(**{**base, **fields})


def small_rnn(**fields):
    """The small recurrent core the tests train (a 16-unit GRU, 8-dim embeddings, windows
    of 8, 8 of them a batch); ``fields`` override any of it (``rnn="lstm"``, say)."""
    from guidedrl.config import RecurrentConfig

    return RecurrentConfig(**{**dict(rnn_hidden=16, embed_dim=8, seq_len=8, seq_batch=8), **fields})


def random_batch(rng, n, history_dim, state_dim, act_dim, lead=(), terminated=None):
    """A Batch of standard-normal histories, states and rewards, tanh actions."""
    from guidedrl.algos import Batch

    f = lambda *s: rng.standard_normal(lead + (n,) + s).astype(np.float32)  # noqa: E731
    if terminated is None:
        terminated = np.zeros(lead + (n,), np.float32)
    return Batch(
        history=f(history_dim),
        action=np.tanh(f(act_dim)),
        reward=f(),
        next_history=f(history_dim),
        terminated=terminated,
        state=f(state_dim),
        next_state=f(state_dim),
    )


@pytest.fixture
def small(tmp_path):
    """``small("name", **fields)``: :func:`small_config` writing to ``tmp_path / name``."""
    return lambda name="run", **fields: small_config(tmp_path / name, **fields)


def guidedrl_cli(*args, cwd=None, timeout=600, **kw):
    """``python -m guidedrl ARGS`` in a subprocess, its output captured as text: what a
    user's shell sees (the exit status, the one-line error on stderr)."""
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "guidedrl", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        **kw,
    )


def resumed_from_first_checkpoint(whole: Path, cut: Path) -> Path:
    """A copy of the finished run ``whole`` at ``cut``, cut back to its first checkpoint
    (the later ones and the final policy and agent files removed, as if killed just after
    it) and resumed: equal to ``whole`` where resuming is exact."""
    import shutil

    from guidedrl.training import resume

    shutil.copytree(whole, cut)
    steps = sorted((cut / "checkpoints").glob("step-*"))
    assert len(steps) >= 2, steps
    for later in steps[1:]:
        shutil.rmtree(later)
    for f in ("policy.safetensors", "agent.safetensors"):
        (cut / f).unlink()
    resume(cut)
    return cut

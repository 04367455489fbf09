"""Process-level settings that must happen before JAX is imported."""

from __future__ import annotations

import os
import sys

# PRNG of the training keys (jax.random.key(seed, impl=PRNG_IMPL)). XLA's RngBitGenerator
# ("rbg") draws the update's Gaussian noise for a fraction of what the default threefry
# costs on CPU, where threefry is computed element by element: the whole SAC gradient
# step runs ~11 % faster (benchmarks/README.md). Splitting stays threefry-quality;
# streams are deterministic per seed on one backend and JAX version.
PRNG_IMPL = "rbg"


def configure_threads(threads: int) -> None:
    """Limit XLA's CPU threads; with 1 thread identical runs are bit-identical.

    Has effect only before ``jax`` is first imported; afterwards it does nothing.
    """
    if "jax" in sys.modules:
        return
    flags = os.environ.get("XLA_FLAGS", "")
    if "intra_op_parallelism_threads" in flags:
        return  # the user chose
    if threads == 1:
        extra = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    else:  # every XLA flag needs its leading dashes, or XLA reads the string as a file
        extra = f"--xla_cpu_multi_thread_eigen=true intra_op_parallelism_threads={threads}"
    os.environ["XLA_FLAGS"] = f"{flags} {extra}".strip()

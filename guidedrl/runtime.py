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


# --- warnings held off the one-line error path -----------------------------------------

_held: list | None = None
_shown = None  # warnings.showwarning while held


def _hold(message, category, filename, lineno, file=None, line=None) -> None:
    _held.append((message, category))


def hold_warnings() -> None:
    """Keep warnings back (the CLI's set-up: a user's ``-v4`` MuJoCo task makes Gymnasium
    say it is out of date while the config is checked); :func:`release_warnings` prints
    them, one line each, once a run starts or the command ends; a command that fails
    first drops them, so that its error stays one line."""
    global _held, _shown
    import warnings

    if _held is None:
        _held, _shown = [], warnings.showwarning
        warnings.showwarning = _hold


def release_warnings(drop: bool = False) -> None:
    """Print the held warnings as ``guidedrl: warning (Category): first line`` (or drop
    them) and show later ones as Python does."""
    global _held
    import re
    import warnings

    if _held is None:
        return
    held, _held = _held, None
    warnings.showwarning = _shown
    if drop:
        return
    for message, category in held:
        text = re.sub(r"\x1b\[[0-9;]*m", "", str(message)).strip().splitlines()
        first = text[0] if text else ""
        print(f"guidedrl: warning ({category.__name__}): {first}", file=sys.stderr)

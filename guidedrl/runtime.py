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

    With 1 thread the process also takes a CPU of its own (:func:`claim_cpu`): XLA's CPU
    client sizes its thread pool by the CPUs the process may use, whatever the flags say,
    and a pool of two threads per run, on a machine that trains a run per core, makes
    them wait for each other (``benchmarks/cpu_claim.py``). Has effect only before
    ``jax`` is first imported; afterwards it does nothing.
    """
    if "jax" in sys.modules:
        return
    flags = os.environ.get("XLA_FLAGS", "")
    if "intra_op_parallelism_threads" in flags:
        return  # the user chose
    if threads == 1:
        extra = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        claim_cpu()
    else:  # every XLA flag needs its leading dashes, or XLA reads the string as a file
        extra = f"--xla_cpu_multi_thread_eigen=true intra_op_parallelism_threads={threads}"
    os.environ["XLA_FLAGS"] = f"{flags} {extra}".strip()


# The open lock file of the CPU this process holds (held until the process ends).
_cpu_lock = None
# GUIDEDRL_CLAIM_CPU=0 leaves the process free to run on every CPU it may use.
CLAIM_CPU_ENV = "GUIDEDRL_CLAIM_CPU"


def claim_cpu(lock_dir: str | None = None) -> int | None:
    """Pin this process to one of the CPUs it may use that no other guidedrl process
    holds (a lock file per CPU in ``lock_dir``, the temporary directory by default,
    released when the process ends); the CPU, or None when the process may use one CPU
    only, every CPU is held (the machine is oversubscribed: nothing is pinned), or
    ``GUIDEDRL_CLAIM_CPU=0`` is set. Where to run changes no result, only speed."""
    global _cpu_lock
    import fcntl
    import tempfile

    if _cpu_lock is not None or os.environ.get(CLAIM_CPU_ENV, "1") == "0":
        return None
    try:
        allowed = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return None
    if len(allowed) < 2:
        return None
    where = lock_dir or tempfile.gettempdir()
    for cpu in allowed:
        try:
            f = open(os.path.join(where, f"guidedrl-cpu{cpu}.lock"), "a")  # noqa: SIM115
        except OSError:
            return None
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        try:  # every thread the process has so far (those it starts later inherit it)
            for task in os.listdir("/proc/self/task"):
                os.sched_setaffinity(int(task), {cpu})
        except OSError:
            f.close()
            return None
        _cpu_lock = f
        return cpu
    return None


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

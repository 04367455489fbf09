"""Record the golden progress.csv files that tests/test_golden.py replays.

Run only for an intended change of results; the test fails on any other change.

    python scripts/record_goldens.py [NAME ...]
    python scripts/record_goldens.py --variant [NAME ...]

XLA compiles for the host CPU's vector instructions, so the same run gives other last bits
on an AVX-512 CPU than on an AVX2-only one. ``tests/golden/*.csv`` were recorded on the
first development machine (Intel Xeon); ``--variant`` records, with the code that passes
them, the same runs on this machine into ``tests/golden/<isa>/`` (``guidedrl.config.cpu``),
and the test accepts a run that matches any recorded variant digit for digit.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

GOLDEN = Path(__file__).resolve().parent.parent / "tests" / "golden"
# Shared by every golden run: a few thousand steps of small networks.
COMMON = [
    "--steps", "2000", "--seed", "3", "--start-steps", "600", "--update-after", "500",
    "--eval-every", "500", "--eval-episodes", "2", "--hidden-sizes", "32", "32",
    "--checkpoint-every", "0", "--no-progress", "--no-tensorboard",
]  # fmt: skip


def golden_argv(name: str, out: str) -> list[str]:
    """``guidedrl train`` argv of golden run ``name`` into ``out``; an argument
    ``{run:OTHER}`` is the directory of golden run OTHER beside ``out`` (a teacher), which
    :func:`prerequisites` trains first."""
    commands = json.loads((GOLDEN / "commands.json").read_text())
    args = [_beside(a, out) for a in commands[name]]
    return ["train", *args, *COMMON, "--out", out]


def prerequisites(name: str) -> list[str]:
    """The golden runs that ``name``'s command names as ``{run:OTHER}``, in order."""
    commands = json.loads((GOLDEN / "commands.json").read_text())
    return [a[5:-1] for a in commands[name] if a.startswith("{run:") and a.endswith("}")]


def _beside(arg: str, out: str) -> str:
    if arg.startswith("{run:") and arg.endswith("}"):
        return str(Path(out).parent / arg[5:-1])
    return arg


def names() -> list[str]:
    return [k for k in json.loads((GOLDEN / "commands.json").read_text()) if not k.startswith("_")]


def variants(name: str) -> list[Path]:
    """The recorded golden files of run ``name``: the first machine's, then per CPU."""
    return [GOLDEN / f"{name}.csv", *sorted(GOLDEN.glob(f"*/{name}.csv"))]


def main(argv: list[str]) -> int:
    from guidedrl.cli import main as cli
    from guidedrl.config import cpu

    into = GOLDEN
    if argv[:1] == ["--variant"]:
        argv, into = argv[1:], GOLDEN / cpu()["isa"]
        into.mkdir(exist_ok=True)
    for name in argv or names():
        with tempfile.TemporaryDirectory() as tmp:
            out = str(Path(tmp) / name)
            for other in prerequisites(name):  # a teacher, trained first beside it
                if cli(golden_argv(other, str(Path(tmp) / other))) != 0:
                    return 1
            if cli(golden_argv(name, out)) != 0:
                return 1
            shutil.copy(Path(out) / "progress.csv", into / f"{name}.csv")
        print(f"recorded {into / name}.csv")
    return 0


if __name__ == "__main__":
    import os

    os.environ.setdefault(
        "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    )
    sys.exit(main(sys.argv[1:]))

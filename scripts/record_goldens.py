"""Record the golden progress.csv files that tests/test_golden.py replays.

Run only for an intended change of results; the test fails on any other change.

    python scripts/record_goldens.py [NAME ...]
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
    commands = json.loads((GOLDEN / "commands.json").read_text())
    return ["train", *commands[name], *COMMON, "--out", out]


def names() -> list[str]:
    return [k for k in json.loads((GOLDEN / "commands.json").read_text()) if not k.startswith("_")]


def main(argv: list[str]) -> int:
    from guidedrl.cli import main as cli

    for name in argv or names():
        with tempfile.TemporaryDirectory() as tmp:
            out = str(Path(tmp) / name)
            if cli(golden_argv(name, out)) != 0:
                return 1
            shutil.copy(Path(out) / "progress.csv", GOLDEN / f"{name}.csv")
        print(f"recorded {GOLDEN / name}.csv")
    return 0


if __name__ == "__main__":
    import os

    os.environ.setdefault(
        "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    )
    sys.exit(main(sys.argv[1:]))

"""Golden runs: the same command gives the same progress.csv, digit for digit.

The files in tests/golden/ were recorded before the 0.3 redesign (scripts/record_goldens.py);
a refactoring that changes any number but the wall-clock columns fails here.
"""

import csv
import sys
from pathlib import Path

import pytest

from guidedrl.cli import main
from guidedrl.training.logger import TIMING_COLUMNS

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
from record_goldens import GOLDEN, golden_argv, names  # noqa: E402


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in csv.DictReader(f)]


@pytest.mark.parametrize("name", names())
def test_golden_progress(tmp_path, name):
    out = tmp_path / name
    assert main(golden_argv(name, str(out))) == 0
    want = rows(GOLDEN / f"{name}.csv")
    assert len(want) == 4
    assert rows(out / "progress.csv") == want

"""Golden runs: the same command gives the same progress.csv, digit for digit.

The files in tests/golden/ were recorded before the 0.3 redesign (scripts/record_goldens.py);
a refactoring that changes any number but the wall-clock columns fails here. They hold for
the library versions pinned in constraints.txt (a MuJoCo release moves the physics in the
last bits), so those are checked first, to fail with the reason rather than a float diff.
XLA compiles for the host CPU's vector instructions, and an AVX2-only CPU gives other last
bits than the AVX-512 one they were recorded on: tests/golden/<isa>/ holds the same runs
recorded on such a CPU by code that passed the originals (scripts/record_goldens.py
--variant), and a run must match one recorded variant digit for digit. Runs added later
were recorded by the code that introduced them on one CPU only (no file in tests/golden/
itself): on a CPU of another instruction set they are skipped, naming the command that
records them there.
"""

import csv
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from guidedrl.cli import main
from guidedrl.config import PROVENANCE_PACKAGES, cpu
from guidedrl.training.logger import MACHINE_COLUMNS

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
from record_goldens import golden_argv, names, prerequisites, variants  # noqa: E402


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in MACHINE_COLUMNS} for r in csv.DictReader(f)]


CONSTRAINTS = Path(__file__).resolve().parent.parent / "constraints.txt"


def pinned() -> dict[str, str]:
    lines = [ln.split("#")[0].strip() for ln in CONSTRAINTS.read_text().splitlines()]
    return dict(ln.split("==") for ln in lines if ln)


def test_the_installed_libraries_are_the_pinned_ones():
    pins = pinned()
    assert set(PROVENANCE_PACKAGES) <= set(pins)  # what config.json records is what is pinned
    wrong = [f"{k} {version(k)} (pinned {v})" for k, v in pins.items() if version(k) != v]
    assert not wrong, (
        f"installed {', '.join(wrong)}: the goldens hold for constraints.txt's versions; "
        "install with `pip install -e '.[test]' -c constraints.txt`"
    )


@pytest.mark.parametrize("name", names())
def test_golden_progress(tmp_path, name):
    test_the_installed_libraries_are_the_pinned_ones()
    recorded = {path: rows(path) for path in variants(name) if path.is_file()}
    isa = cpu()["isa"]
    if not variants(name)[0].is_file() and not any(p.parent.name == isa for p in recorded):
        # before training: a run that nothing recorded here can be compared with is not run
        pytest.skip(
            f"{name} is recorded for {', '.join(p.parent.name for p in recorded)} only, not "
            f"this CPU's {isa}: python scripts/record_goldens.py --variant {name}"
        )
    for other in prerequisites(name):  # a distilled student's teacher, trained first
        assert main(golden_argv(other, str(tmp_path / other))) == 0
    out = tmp_path / name
    assert main(golden_argv(name, str(out))) == 0
    got = rows(out / "progress.csv")
    assert recorded and all(len(want) == 4 for want in recorded.values())
    if got not in recorded.values():  # diff against this CPU's variant, else the original
        mine = [path for path in recorded if path.parent.name == cpu()["isa"]]
        closest = (mine or list(recorded))[0]
        assert got == recorded[closest], (
            f"{name} matches none of {len(recorded)} recorded variants on this CPU ({cpu()}); "
            f"compared with {closest.relative_to(closest.parents[1])}"
        )

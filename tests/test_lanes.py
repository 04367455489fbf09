"""``scripts/lanes.sh``, the training lanes of this machine: every study it names loads
with its flags (a typo would cost a session's core, found hours after the start), and
the script itself parses."""

import re
import shlex
import subprocess
from pathlib import Path

import pytest

from guidedrl.cli import build_parser
from guidedrl.experiments.study_file import load_study

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "lanes.sh"


def lane_entries() -> list[str]:
    """Each ``LANE_<name>=( "..." )`` entry of the script: a study file and its flags."""
    text = SCRIPT.read_text()
    lanes = re.findall(r"^LANE_\w+=\(\n(.*?)^\)", text, flags=re.S | re.M)
    return [e for body in lanes for e in re.findall(r'^\s+"([^"]+)"\s*$', body, re.M)]


def test_the_script_parses_and_names_its_lanes():
    subprocess.run(["bash", "-n", str(SCRIPT)], check=True)
    assert len(lane_entries()) >= 2
    usage = subprocess.run(["bash", str(SCRIPT)], capture_output=True, text=True)
    assert usage.returncode == 2 and "usage: bash scripts/lanes.sh" in usage.stderr


@pytest.mark.parametrize("entry", lane_entries())
def test_every_lane_entry_is_a_study_that_loads_with_its_flags(entry, monkeypatch):
    monkeypatch.chdir(ROOT)  # the studies' out and publish are the repository's
    ns = build_parser().parse_args(["study", *shlex.split(entry), "--workers", "1"])
    study = load_study(
        ns.file, ns.out, ns.budget, ns.seeds, tasks=ns.tasks, algorithms=ns.algorithms,
        observability=ns.observability,
    )  # fmt: skip
    assert study.runs

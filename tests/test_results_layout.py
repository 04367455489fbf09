"""results/ has one layout (results/README.md, "The layout"): every committed run is
``results/<study>/<cell>-<observability>/<algorithm>/seed<k>``, its cell the task or the
environment id it trained on, its seed the one it trained with; and the map of
results/README.md names no file that is not there."""

import json
import re
from pathlib import Path

import pytest

from guidedrl.envs.ids import STUDY_OBSERVABILITIES, VERSIONS, env_dir, task_id

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
RUNS = sorted(
    p.parent
    for p in RESULTS.glob("**/config.json")
    if not {"tb", "driving-eval", "checkpoints"} & set(p.relative_to(RESULTS).parts)
)


def test_there_are_runs_to_check():
    assert len(RUNS) > 250


@pytest.mark.parametrize("run", RUNS, ids=lambda p: str(p.relative_to(RESULTS)))
def test_every_run_lives_in_the_layout(run):
    seed_dir, algorithm, cell_dir = run.name, run.parent.name, run.parent.parent.name
    config = json.loads((run / "config.json").read_text())
    assert seed_dir == f"seed{config['seed']}"
    assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.+-]*", algorithm)
    cell, _, observability = cell_dir.rpartition("-")
    assert observability in STUDY_OBSERVABILITIES, cell_dir
    env = config["env"]
    ids = {env_dir(env)}
    if observability != "custom":
        ids |= {cell for version in VERSIONS if task_id(cell, observability, version) == env}
    assert cell in ids, f"{cell_dir} holds a run of {env}"


PATH = re.compile(r"[A-Za-z0-9_.+<>-]+(?:/[A-Za-z0-9_.+<>-]*)+")


def test_the_map_names_only_what_is_there():
    """Each path of results/README.md exists: under results/, the repository or examples/,
    or, in a row of the map, under that row's directory."""
    missing, named = [], 0
    for line in (RESULTS / "README.md").read_text().splitlines():
        row = re.match(r"\| `([^`]+/)` \|", line)
        bases = [RESULTS, ROOT, ROOT / "examples", *([RESULTS / row.group(1)] if row else [])]
        for quoted in re.findall(r"`([^`]+)`", line):
            if "git show" in quoted:
                continue
            for p in PATH.findall(quoted):
                if "<" in p or p.startswith("guidedrl/"):
                    continue  # a pattern, or an environment id
                named += 1
                if not any((base / p.rstrip("/")).exists() for base in bases):
                    missing.append(p)
    assert named > 20
    assert missing == []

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


def lanes_of() -> list[list[str]]:
    """Each lane's ``LANE_<name>=( "..." )`` entries: a study file and its flags."""
    text = SCRIPT.read_text()
    lanes = re.findall(r"^LANE_\w+=\(\n(.*?)^\)", text, flags=re.S | re.M)
    return [re.findall(r'^\s+"([^"]+)"\s*$', body, re.M) for body in lanes]


def lane_entries() -> list[str]:
    return [entry for lane in lanes_of() for entry in lane]


def test_the_script_parses_and_names_its_lanes():
    subprocess.run(["bash", "-n", str(SCRIPT)], check=True)
    assert len(lanes_of()) == 2 and all(lanes_of())
    assert re.search(r"^LANES=\(a b\)$", SCRIPT.read_text(), re.M)  # one LANE_x each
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


FAKE = """#!/usr/bin/env bash
echo "$$ $*" >> "$FAKE_LOG"
trap 'echo "$$ TERM" >> "$FAKE_LOG"; exit 130' TERM
while true; do sleep 0.1; done
"""


@pytest.fixture
def fake_lanes(tmp_path):
    """The script run with a fake ``guidedrl`` that logs each call and waits for SIGTERM:
    ``(lanes, calls)`` — run ``lanes.sh ARGS``, and the fake's calls so far; every fake
    left is killed after the test."""
    import os

    fake = tmp_path / "fake-guidedrl"
    fake.write_text(FAKE)
    fake.chmod(0o755)
    log = tmp_path / "fake.log"
    env = {
        **os.environ, "GUIDEDRL": str(fake), "FAKE_LOG": str(log),
        "LANES_STATE": str(tmp_path / "state"), "LANES_LOGS": str(tmp_path),
    }  # fmt: skip

    def lanes(*args):
        return subprocess.run(
            ["bash", str(SCRIPT), *args], env=env, capture_output=True, text=True, timeout=60
        )

    def calls():
        return (log.read_text() if log.exists() else "").splitlines()

    yield lanes, calls
    subprocess.run(["pkill", "-f", str(fake)], check=False)


def wait_for_studies(calls, n: int) -> None:
    import time

    deadline = time.monotonic() + 30
    while sum(" study " in c for c in calls()) < n and time.monotonic() < deadline:
        time.sleep(0.1)


def test_start_status_and_a_graceful_stop(fake_lanes):
    """``start`` runs each lane's first study; a second ``start`` starts nothing; ``stop``
    sends each study one SIGTERM (its runs then stop with a checkpoint), waits for it, and
    no lane goes on to its next study."""
    lanes, calls = fake_lanes
    assert lanes("start").returncode == 0
    wait_for_studies(calls, 2)
    studies = [c.split(" ", 1)[1] for c in calls() if " study " in c]
    firsts = [lane[0].split()[0] for lane in lanes_of()]
    assert sorted(s.split()[1] for s in studies) == sorted(firsts)
    assert all(s.endswith("--workers 1") for s in studies)
    assert lanes("status").stdout.count(": running;") == 2
    assert "already running" in lanes("start").stdout
    stopped = lanes("stop")
    assert stopped.returncode == 0 and stopped.stdout.count(": stopped") == 2
    assert sum(c.endswith(" TERM") for c in calls()) == 2  # one SIGTERM each
    assert sum(" study " in c for c in calls()) == 2  # and no next study
    assert lanes("status").stdout.count(": not running") == 2


def test_one_lane_stops_alone_and_start_starts_just_it(fake_lanes):
    """``stop b`` stops lane b only (lane a trains on); a ``start`` then starts lane b
    again and leaves a alone; an unknown lane is a one-line error, nothing stopped."""
    lanes, calls = fake_lanes
    assert lanes("start").returncode == 0
    wait_for_studies(calls, 2)
    wrong = lanes("stop", "c")
    assert wrong.returncode == 2
    assert wrong.stderr.strip() == "lanes.sh: no lane 'c' (the lanes: a b)"
    stopped = lanes("stop", "b")
    assert stopped.returncode == 0 and stopped.stdout.strip() == "lane b: stopped"
    status = lanes("status").stdout
    assert "lane a: running;" in status and "lane b: not running" in status
    started = lanes("start").stdout
    assert "lane a: already running" in started and "lane b: started" in started
    wait_for_studies(calls, 3)
    assert sum(" study " in c for c in calls()) == 3  # a's first study, b's twice: no other
    assert lanes("stop").stdout.count(": stopped") == 2


def test_status_says_each_locked_runs_last_row_and_time_to_go(tmp_path):
    """``status`` lists the runs whose lock a live process holds: the last progress row
    (its columns found by name), the minutes left at the row's rate ("at most" for a run
    that ends by episodes first), and "no evaluation yet" for a header alone; a lock a dead
    process left is skipped."""
    import json
    import os

    header = "step,episodes,eval_return_mean,steps_per_second,critic_loss"

    def run(name, rows, episodes=None, pid=None):
        pid = os.getpid() if pid is None else pid
        seed = tmp_path / "runs" / name / "seed0"
        seed.mkdir(parents=True)
        (seed / "config.json").write_text(json.dumps({"steps": 100_000, "episodes": episodes}))
        (seed / "progress.csv").write_text("\n".join([header, *rows]) + "\n")
        (seed.parent / ".seed0.lock").write_text(f"pid {pid} on here\n")

    run("mujoco", ["10000,10,5.5,300,1.0", "40000,40,1154.04,250,2.0"])
    run("driving", ["40000,600,-3.26,100,2.0"], episodes=10_000)
    run("fresh", [])
    dead = 2**22 + 1  # above the largest pid Linux hands out: no such process
    run("stale", ["40000,40,9.0,250,2.0"], pid=dead)
    env = {**os.environ, "LANES_STATE": str(tmp_path / "state"), "LANES_RUNS": str(tmp_path)}
    lines = subprocess.run(
        ["bash", str(SCRIPT), "status"], env=env, capture_output=True, text=True, timeout=60
    ).stdout.splitlines()
    runs = {
        Path(line.split(": ", 1)[0].strip()).parent.name: line.split(": ", 1)[1]
        for line in lines[2:]
    }
    assert runs == {
        "mujoco": "step 40000, eval return 1154.0, ~4 min to go at 250 steps/s",
        "driving": "step 40000, eval return -3.3, at most ~10 min to go at 100 steps/s",
        "fresh": "no evaluation yet",
    }

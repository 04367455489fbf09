"""One process at a time per run directory: a second trainer is refused with who holds
it, a killed holder frees it, and two studies over one output split its runs."""

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from guidedrl.config import TrainConfig
from guidedrl.experiments.study import run_study
from guidedrl.lock import RunFinished, RunInUse, hold_run, holder, lock_path
from guidedrl.training import resume, train

HOLD = """\
import sys, time
from guidedrl.lock import hold_run
with hold_run(sys.argv[1]):
    print("held", flush=True)
    time.sleep(600)
"""


@pytest.fixture
def held():
    """``held(run_dir)``: another process holds ``run_dir`` until the test ends (or is
    killed); returns that process."""
    procs = []

    def start(run_dir: Path) -> subprocess.Popen:
        p = subprocess.Popen(
            [sys.executable, "-c", HOLD, str(run_dir)], stdout=subprocess.PIPE, text=True
        )
        procs.append(p)
        assert p.stdout.readline().strip() == "held"
        return p

    yield start
    for p in procs:
        p.kill()
        p.wait()


def test_a_run_directory_is_held_by_one_process_at_a_time(tmp_path, held):
    run = tmp_path / "runs" / "sac"
    p = held(run)
    who = f"pid {p.pid} on {socket.gethostname()}"
    assert holder(run) == who
    with pytest.raises(RunInUse, match=f"is in use by another process \\({who}\\)"):
        with hold_run(run):
            pass
    cfg = TrainConfig(env="Pendulum-v1", steps=300, out=str(run), hidden_sizes=(8,))
    with pytest.raises(RunInUse):
        train(cfg)
    assert not run.exists()  # refused before anything was written
    p.send_signal(signal.SIGKILL)  # the kernel drops the lock of a killed holder
    p.wait()
    assert holder(run) is None
    with hold_run(run):
        assert holder(run) is not None or os.name == "nt"
    assert not lock_path(run).exists()  # released: no lock file left beside the run


def test_cli_refuses_to_resume_a_run_another_process_trains(tmp_path, held):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"env": "Pendulum-v1", "steps": 300}))
    p = held(run)
    r = subprocess.run(
        [sys.executable, "-m", "guidedrl", "train", "--resume", str(run)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode != 0
    assert r.stderr.strip().count("\n") == 0, r.stderr  # one line
    assert f"{run} is in use by another process (pid {p.pid}" in r.stderr


def test_a_finished_run_is_not_resumed(tmp_path):
    run = tmp_path / "r"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"env": "Pendulum-v1", "steps": 300}))
    (run / "policy.safetensors").write_bytes(b"")  # written last: the run has finished
    with pytest.raises(RunFinished, match="has already finished \\(300 steps\\)"):
        resume(run)


def test_two_studies_over_one_output_split_its_runs(tmp_path, held):
    from test_study import CELL, SMOKE, write_study

    path = write_study(tmp_path, SMOKE)
    out = tmp_path / "out"
    taken = out / CELL / "sac-h2" / "seed0"
    (out).mkdir()
    (out / "status.json").write_text(json.dumps({f"{CELL}/sac-h2/seed0": "failed: earlier"}))
    p = held(taken)  # as another study process would while training it
    summary = run_study(path, out=out, algorithms=["sac-h2"], workers=1, progress=False)
    assert {k: str(v) for k, v in summary.status.items()} == {
        str(taken): f"skipped (in use by pid {p.pid} on {socket.gethostname()})",
        str(out / CELL / "sac-h2" / "seed1"): "done",
    }
    assert summary.ok and summary.elsewhere == [str(taken)]
    assert "1 done, 0 finished before, 1 in use by another process, 0 failed" in str(summary)
    assert not taken.exists()
    # the other process's status is its to record, not overwritten by this one's skip
    assert json.loads((out / "status.json").read_text()) == {
        f"{CELL}/sac-h2/seed0": "failed: earlier",
        f"{CELL}/sac-h2/seed1": "done",
    }

"""The study runner's own rule against training one run twice (claims), the Ray
backend's path map, and the switches around run locks: claims are exclusive, released
by their owner only, taken over when their driver is gone (dead here, or silent for
``STALE_S``) and respected otherwise."""

import json
import os
import socket
import subprocess
import sys
import time

import pytest

from guidedrl.errors import ConfigError, GuidedRLError
from guidedrl.experiments import claims as claims_mod
from guidedrl.experiments.claims import Claims, claim_path, is_stale
from guidedrl.experiments.cluster import map_path
from guidedrl.lock import hold_run, holder, locking


def test_a_claim_is_exclusive_until_its_driver_releases_it(tmp_path):
    run = tmp_path / "cell" / "sac" / "seed0"
    a, b = Claims(), Claims()
    assert a.take(run) is None and a.take(run) is None  # taking one's own claim again
    assert b.take(run) == f"study pid {os.getpid()} on {socket.gethostname()}"
    b.release(run)  # not b's: it stays
    assert claim_path(run).is_file() and b.take(run) is not None
    a.release(run)
    assert not claim_path(run).exists() and b.take(run) is None
    info = json.loads(claim_path(run).read_text())
    assert info["token"] == b.token and info["pid"] == os.getpid()
    b.release_all()
    assert not claim_path(run).exists()


def test_a_dead_drivers_claim_is_taken_over_and_a_live_ones_is_not(tmp_path):
    run = tmp_path / "seed0"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    host = socket.gethostname()
    claim_path(run).write_text(json.dumps({"token": "x", "pid": int(dead.stdout), "host": host}))
    assert is_stale(claim_path(run), json.loads(claim_path(run).read_text()))
    c = Claims()
    assert c.take(run) is None and json.loads(claim_path(run).read_text())["token"] == c.token
    # a live driver on another host: respected, until it has been silent for STALE_S
    other = {"token": "y", "pid": 1, "host": "elsewhere"}
    run2 = tmp_path / "seed1"
    claim_path(run2).write_text(json.dumps(other))
    assert c.take(run2) == "study pid 1 on elsewhere"
    old = time.time() - claims_mod.STALE_S - 5
    os.utime(claim_path(run2), (old, old))
    assert c.take(run2) is None


def test_a_drivers_heartbeat_keeps_its_claims_fresh(tmp_path):
    c = Claims()
    c.take(tmp_path / "seed0")
    old = time.time() - 100
    os.utime(claim_path(tmp_path / "seed0"), (old, old))
    c.refresh()  # within HEARTBEAT_S of the last: nothing
    assert claim_path(tmp_path / "seed0").stat().st_mtime == pytest.approx(old)
    c.refresh(force=True)
    assert time.time() - claim_path(tmp_path / "seed0").stat().st_mtime < 5


def test_path_map_maps_prefixes_whole_components_only():
    m = os.pathsep.join(["/shared=/mnt/nfs", "/data/x=/scratch"])
    assert map_path("/shared/results/a", m) == "/mnt/nfs/results/a"
    assert map_path("/shared", m) == "/mnt/nfs"
    assert map_path("/sharedother/a", m) == "/sharedother/a"  # not a component prefix
    assert map_path("/data/x/y", m) == "/scratch/y"
    assert map_path("/home/u", "") == "/home/u"
    with pytest.raises(GuidedRLError, match="GUIDEDRL_PATH_MAP entry '/shared'"):
        map_path("/shared/a", "/shared")


def test_flock_can_be_turned_off_and_runs_of_one_call_are_distinct(tmp_path, monkeypatch):
    from guidedrl.config import TrainConfig
    from guidedrl.experiments.runner import run_all

    monkeypatch.setenv("GUIDEDRL_FLOCK", "0")
    assert not locking()
    with hold_run(tmp_path / "seed0"), hold_run(tmp_path / "seed0"):  # no lock: no refusal
        assert holder(tmp_path / "seed0") is None
    cfg = TrainConfig(env="Pendulum-v1", steps=100, out=str(tmp_path / "seed0"))
    with pytest.raises(ConfigError, match="seed0 is named by two runs of one call"):
        run_all([cfg, cfg])
    with pytest.raises(ConfigError, match="--retries must be an integer >= 0, got -1"):
        run_all([cfg], retries=-1)


def test_retries_need_the_ray_backend(tmp_path):
    from guidedrl.experiments.study import run_study

    path = tmp_path / "s.toml"
    path.write_text('tasks = ["Hopper"]\n[algorithms.sac]\nalgo = "sac"\n')
    with pytest.raises(ConfigError, match="--retries needs --backend ray"):
        run_study(path, out=tmp_path / "out", retries=1)


def test_a_filesystem_without_flock_is_one_line_naming_the_switch(tmp_path, monkeypatch):
    import errno

    from guidedrl import lock

    def no_locks(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(lock.fcntl, "flock", no_locks)
    with pytest.raises(GuidedRLError, match=r"does not support flock .*GUIDEDRL_FLOCK=0"):
        with hold_run(tmp_path / "seed0"):
            pass

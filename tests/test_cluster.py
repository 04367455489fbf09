"""Studies on a multi-node Ray cluster, simulated on this machine with Ray's own
``ray.cluster_utils.Cluster``: a head with no CPUs (no run lands on it) and worker nodes
of one CPU each, each a raylet of its own, joined through ``--address`` as a user's
cluster is. A node removed while its run trains costs nothing (the run is retried on
another node and resumes from its checkpoint, exactly); a worker that dies every time
fails after the retries; a run that fails by itself is not retried; a node that does
not see the output directory trains nothing; a user's environment module reaches
workers that cannot import it; two drivers over one output train each run once even with
``flock`` turned off."""

import csv
import json
import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import psutil
import pytest

from guidedrl.experiments.study import run_study
from guidedrl.training.logger import MACHINE_COLUMNS

pytestmark = [
    pytest.mark.slow,  # a simulated cluster: a few minutes in all
    pytest.mark.xdist_group("ray"),  # one Ray at a time: --address auto finds this one
    pytest.mark.skipif(
        __import__("importlib").util.find_spec("ray") is None, reason="ray is not installed"
    ),
]

ROOT = Path(__file__).resolve().parent.parent
CELL = "InvertedDoublePendulum-partial"
SMALL = """\
tasks = ["InvertedDoublePendulum"]
observability = ["partial"]
seeds = 2
budget = {budget}

[eval]
every = 500
episodes = 2

[defaults]
start-steps = 200
update-after = 200
hidden-sizes = [32, 32]
tensorboard = false
checkpoint-every = 500
keep-checkpoints = true

[algorithms.sac]
algo = "sac"
"""
# Two runs, one per worker node: enough for a node to be lost mid-run and for two drivers
# to overlap (most of a run is its worker's start and JAX compile, so each run more is
# most of a minute on a loaded 2-core machine). TD3's exact resume is test_resume.py's.
RUNS = [f"sac/seed{s}" for s in (0, 1)]
# A user's module: one task that trains, one whose worker process exits hard in its first
# step (every time), one that raises there. Each start is counted in a file beside it.
MODULE = textwrap.dedent(
    """
    import os
    from pathlib import Path

    import gymnasium as gym

    STARTS = Path("STARTS_DIR")  # not beside this file: workers import a shipped copy


    class Pendulum(gym.Wrapper):
        how = None

        def __init__(self):
            super().__init__(gym.make("Pendulum-v1"))

        def step(self, action):
            if self.how is not None:
                with open(STARTS / self.how, "a") as f:
                    f.write("start\\n")
                if self.how == "exit":
                    os._exit(3)
                raise ValueError("this simulator diverged")
            return self.env.step(action)


    class Exits(Pendulum):
        how = "exit"


    class Raises(Pendulum):
        how = "raise"


    gym.register("userpend/Ok-v0", entry_point=Pendulum, max_episode_steps=100)
    gym.register("userpend/Exits-v0", entry_point=Exits, max_episode_steps=100)
    gym.register("userpend/Raises-v0", entry_point=Raises, max_episode_steps=100)
    """
)
USER = """\
env = ["userpend:userpend/Ok-v0", "userpend:userpend/Exits-v0", "userpend:userpend/Raises-v0"]
seeds = 1
budget = 300

[eval]
every = 300
episodes = 1

[defaults]
start-steps = 100
update-after = 100
hidden-sizes = [16]
tensorboard = false

[algorithms.sac]
algo = "sac"
"""


def progress_rows(run_dir: Path) -> list[dict]:
    with open(run_dir / "progress.csv", newline="") as f:
        return [
            {k: v for k, v in row.items() if k not in MACHINE_COLUMNS} for row in csv.DictReader(f)
        ]


@pytest.fixture(scope="module")
def cluster():
    from ray.cluster_utils import Cluster

    # A lost node is found dead in a few seconds, not Ray's default half minute: the head
    # checks each node every second and gives it up after 5 missed checks of 3 s at most.
    health = {
        "health_check_initial_delay_ms": 1000,
        "health_check_period_ms": 1000,
        "health_check_timeout_ms": 3000,
        "health_check_failure_threshold": 5,
    }
    c = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 0, "include_dashboard": False, "_system_config": health},
    )
    c.add_node(num_cpus=1)
    c.add_node(num_cpus=1)
    c.wait_for_nodes()
    yield c
    c.shutdown()


@pytest.fixture(scope="module")
def local_reference(tmp_path_factory):
    """The small study on the local backend: what every cluster run must equal."""
    tmp = tmp_path_factory.mktemp("local")
    path = tmp / "small.toml"
    path.write_text(SMALL.format(budget=2000))
    summary = run_study(path, out=tmp / "out", backend="local", workers=2, progress=False)
    assert summary.ok and len(summary.done) == len(RUNS), summary
    return path, tmp / "out"


def node_of(cluster, pid: int):
    """The cluster node whose raylet started the worker process ``pid``."""
    ancestors = {p.pid for p in psutil.Process(pid).parents()}
    for node in cluster.worker_nodes:
        raylet = node.all_processes["raylet"][0].process.pid
        if raylet in ancestors:
            return node
    raise AssertionError(f"no worker node started process {pid}")


def first_checkpoint(out: Path, timeout: float = 300.0) -> tuple[Path, Path]:
    """Wait for a run's first complete checkpoint; (the run, its manifest)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for manifest in sorted(out.glob(f"{CELL}/*/seed*/checkpoints/step-*/manifest.json")):
            return manifest.parents[2], manifest
        time.sleep(0.05)
    raise AssertionError(f"no checkpoint under {out} in {timeout:.0f} s")


def test_a_node_lost_mid_study_costs_nothing(cluster, local_reference, tmp_path):
    """The study ends complete without a rerun by hand, every progress.csv equal digit for
    digit (wall-clock columns aside) to the local backend's; the run whose node died was
    retried on the other node and resumed from its checkpoint, not started over."""
    path, local_out = local_reference
    out = tmp_path / "out"
    lines: list[str] = []
    result = {}

    def drive():
        result["summary"] = run_study(
            path, out=out, backend="ray", address=cluster.address, progress=False,
            log=lines.append,
        )  # fmt: skip

    driver = threading.Thread(target=drive)
    driver.start()
    run, manifest = first_checkpoint(out)
    (chunk,) = json.loads(manifest.read_text())["buffer_chunks"]  # the buffer's first rows
    chunk = run / "checkpoints" / "buffer" / chunk["file"]
    before = chunk.stat()
    pid = int((run.parent / f".{run.name}.lock").read_text().split()[1])
    doomed = node_of(cluster, pid)
    cluster.remove_node(doomed, allow_graceful=False)
    driver.join(600)
    assert not driver.is_alive()
    cluster.add_node(num_cpus=1)  # the next tests have two worker nodes again
    summary = result["summary"]
    assert summary.ok and len(summary.done) == len(RUNS), summary
    retried = [line for line in lines if "lost its worker or node" in line]
    assert len(retried) == 1 and str(run) in retried[0] and "NodeDiedError" in retried[0]
    for r in RUNS:
        assert progress_rows(out / CELL / r) == progress_rows(local_out / CELL / r), r
    # resumed, not started over (which deletes the run directory): the buffer chunk the
    # lost node wrote is still the one the finished run's checkpoints list
    after = chunk.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    assert not list(out.rglob(".guidedrl-driver-*"))  # the driver's token is cleaned up


def test_retries_are_for_lost_workers_only_and_capped(cluster, tmp_path):
    """``guidedrl study --backend ray --address auto --retries 1``, as the README has it:
    a worker that exits hard every time ends failed after 2 tries; a run that raises is
    failed at once; the user's module, on the driver's path only, reaches the workers."""
    mods = tmp_path / "mods"
    (mods / "starts").mkdir(parents=True)
    (mods / "userpend.py").write_text(MODULE.replace("STARTS_DIR", str(mods / "starts")))
    (tmp_path / "user.toml").write_text(USER)
    env = {**os.environ, "PYTHONPATH": str(mods)}  # the driver's; workers have the raylet's
    # --address auto, as the README: the newest cluster started on this machine (this one)
    cmd = [sys.executable, "-m", "guidedrl", "study", "user.toml", "--backend", "ray",
           "--address", "auto", "--retries", "1", "--out", "out"]  # fmt: skip
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 1, r.stderr[-3000:]  # failed runs: exit status 1
    assert "lost its worker or node (try 1 of 2" in r.stdout + r.stderr
    status = json.loads((tmp_path / "out" / "status.json").read_text())
    status = {k.split("/")[0]: v for k, v in status.items()}
    assert status["userpend-Ok-v0-custom"] == "done"
    assert status["userpend-Exits-v0-custom"].startswith(
        "failed: lost its worker or node on each of 2 tries; last: WorkerCrashedError"
    )
    assert status["userpend-Raises-v0-custom"].startswith("failed: ValueError")
    assert "this simulator diverged" in status["userpend-Raises-v0-custom"]
    starts = {f.name: f.read_text().count("start") for f in (mods / "starts").iterdir()}
    assert starts == {"exit": 2, "raise": 1}


def test_a_node_that_does_not_see_the_output_trains_nothing(cluster, tmp_path):
    """A third node that maps the output directory to a directory of its own (a mount
    missing there): its run is refused in one line naming the node and the path, trained
    on a node that sees it, and the summary says so; nothing is written on its side."""
    from guidedrl.experiments.cluster import PATH_MAP

    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    elsewhere.mkdir()
    blind = cluster.add_node(num_cpus=1, env_vars={PATH_MAP: f"{out}={elsewhere}"})
    cluster.wait_for_nodes()
    path = tmp_path / "study.toml"
    # three runs at once on three nodes of one CPU: one of them lands on the blind node
    three = '[algorithms.td3]\nalgo = "td3"\n[algorithms.sac-h2]\nalgo = "sac"\nhistory = 2\n'
    path.write_text(SMALL.format(budget=600) + three)
    try:
        summary = run_study(
            path, out=out, backend="ray", address=cluster.address, progress=False,
            seeds=1, log=lambda line: None,
        )  # fmt: skip
    finally:
        cluster.remove_node(blind)
    assert summary.ok and len(summary.done) == 3, summary
    (note,) = summary.notes
    assert note.startswith(f"node {blind.node_id} on ")
    assert f"does not see {out / CELL}" in note and str(elsewhere) in note
    assert "1 run refused there" in note and note in str(summary)
    assert list(elsewhere.iterdir()) == []


DRIVER = """\
import json, sys
import ray
from guidedrl.experiments.study import run_study
from guidedrl.lock import locking

ray.init(address=sys.argv[1], runtime_env={"env_vars": {"GUIDEDRL_FLOCK": "0"}})
assert not locking()
assert not ray.get(ray.remote(num_cpus=0)(locking).remote()), "workers still lock"
summary = run_study(sys.argv[2], out=sys.argv[3], backend="ray", progress=False,
                    log=lambda line: None)
print(json.dumps({run: str(status) for run, status in summary.status.items()}))
"""


def test_two_drivers_train_each_run_once_without_flock(cluster, tmp_path):
    """Two studies over one output, started together, with flock off in the drivers and
    on every worker: the drivers' claims alone keep each run to one process."""
    path = tmp_path / "study.toml"
    path.write_text(SMALL.format(budget=600))
    script = tmp_path / "driver.py"
    script.write_text(DRIVER)
    env = {**os.environ, "GUIDEDRL_FLOCK": "0"}
    cmd = [sys.executable, str(script), cluster.address, str(path), str(tmp_path / "out")]
    procs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        for _ in range(2)
    ]
    results = [p.communicate(timeout=600) for p in procs]
    for p, (_, stderr) in zip(procs, results, strict=True):
        assert p.returncode == 0, stderr[-3000:]
    statuses = [json.loads(stdout.splitlines()[-1]) for stdout, _ in results]
    claimed = 0
    for run in statuses[0]:
        both = sorted(s[run] for s in statuses)
        assert both[0] == "done", both  # trained by one driver ...
        assert both[1] == "skipped (finished)" or both[1].startswith(
            "skipped (in use by study pid "
        ), both  # ... and skipped by the other, seeing it finished or claimed
        claimed += both[1] != "skipped (finished)"
    assert claimed, "the drivers did not overlap"
    for r in RUNS:
        steps = [int(row["step"]) for row in progress_rows(tmp_path / "out" / CELL / r)]
        assert steps == sorted(set(steps)) and steps[-1] == 600, r  # one writer
        assert not (tmp_path / "out" / CELL / r.split("/")[0] / f".{r[-5:]}.claim").exists()

"""Studies: a TOML file becomes validated runs (the Ray backend's runs equal these:
``test_cluster.py``); an interrupted study completes only what is missing; a failing run is reported
without stopping the others; bad files are rejected before any run directory exists."""

import csv
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import psutil
import pytest

from guidedrl.errors import ConfigError, GuidedRLError
from guidedrl.experiments.status import DONE, FINISHED, Kind, RunStatus
from guidedrl.experiments.study import read_status, run_study
from guidedrl.experiments.study_file import load_study
from guidedrl.experiments.toml_keys import find_line
from guidedrl.training.logger import MACHINE_COLUMNS

STUDIES = Path(__file__).resolve().parent.parent / "studies"
CELL = "InvertedDoublePendulum-partial"

SMOKE = """\
tasks = ["InvertedDoublePendulum"]
observability = ["partial"]
seeds = 2
budget = 600

[eval]
every = 300
episodes = 2

[defaults]
start-steps = 200
update-after = 200
hidden-sizes = [32, 32]
tensorboard = false

[algorithms.sac-h2]
algo = "sac"
history = 2

[algorithms.td3]
algo = "td3"
"""
# An algorithm whose runs fail at run time: a file stands where its run directories go.
BLOCKED = """
[algorithms.blocked]
algo = "sac"
"""
GOOD_RUNS = [f"{alg}/seed{s}" for alg in ("sac-h2", "td3") for s in (0, 1)]


def write_study(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def block(out: Path) -> None:
    (out / CELL).mkdir(parents=True)
    (out / CELL / "blocked").write_text("not a directory\n")


def progress_rows(run_dir: Path) -> list[dict]:
    with open(run_dir / "progress.csv", newline="") as f:
        return [
            {k: v for k, v in row.items() if k not in MACHINE_COLUMNS} for row in csv.DictReader(f)
        ]


@pytest.fixture(scope="module")
def local_study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("local")
    path = write_study(tmp, SMOKE + BLOCKED)
    out = tmp / "out"
    block(out)
    summary = run_study(path, out=out, backend="local", workers=2, progress=False)
    return path, out, summary


def test_local_study_trains_every_run_and_reports_the_failing_ones(local_study):
    path, out, summary = local_study
    assert sorted(Path(d).relative_to(out / CELL).as_posix() for d in summary.done) == GOOD_RUNS
    assert sorted(summary.failed) == [str(out / CELL / "blocked" / f"seed{s}") for s in (0, 1)]
    for status in summary.failed.values():
        assert status.kind is Kind.FAILED and "Error" in status.headline
        assert str(status).startswith("failed: ") and status.reason in str(status)
    assert not summary.ok
    for run in GOOD_RUNS:
        run_dir = out / CELL / run
        assert (run_dir / "policy.safetensors").is_file()
        cfg = json.loads((run_dir / "config.json").read_text())
        assert cfg["env"] == "guidedrl/POMDP-InvertedDoublePendulum-v4"
        assert (cfg["steps"], cfg["eval_every"], cfg["eval_episodes"]) == (600, 300, 2)
        assert (cfg["start_steps"], cfg["hidden_sizes"], cfg["threads"]) == (200, [32, 32], 1)
        assert cfg["seed"] == int(run[-1])
        assert cfg["history"] == (2 if run.startswith("sac-h2") else 0)
        assert [r["step"] for r in progress_rows(run_dir)] == ["300", "600"]
    # status.json names the runs relative to OUT: it is committed with the results
    status = json.loads((out / "status.json").read_text())
    assert status == {str(Path(k).relative_to(out)): str(v) for k, v in summary.status.items()}
    assert read_status(out) == {str(Path(k).relative_to(out)): v for k, v in summary.status.items()}
    assert (out / "study.toml").read_text() == path.read_text()


@pytest.mark.xdist_group("ray")  # names the Ray backend: kept with the tests that start it
def test_ray_backend_without_ray_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    path = write_study(tmp_path, SMOKE)
    with pytest.raises(GuidedRLError, match=r"pip install 'guidedrl\[ray\]'"):
        run_study(path, out=tmp_path / "out", backend="ray")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("workers", [0, -2])
def test_a_study_without_workers_is_refused_not_left_waiting(tmp_path, workers):
    with pytest.raises(GuidedRLError, match=f"--workers must be a positive integer, got {workers}"):
        run_study(write_study(tmp_path, SMOKE), out=tmp_path / "out", workers=workers)
    assert not (tmp_path / "out").exists()
    from guidedrl.experiments.runner import run_all  # scripts call the runner directly

    with pytest.raises(ConfigError, match="--workers must be a positive integer"):
        run_all([], workers)


def test_killed_study_reruns_only_the_missing_runs(tmp_path):
    path = write_study(tmp_path, SMOKE.replace('\n[algorithms.td3]\nalgo = "td3"\n', ""))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "guidedrl", "study", str(path), "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--workers", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    first = out / CELL / "sac-h2" / "seed0"
    try:
        deadline = time.monotonic() + 120
        for line in proc.stdout:  # the driver reports each finished run on its own line
            if f"{first}: done" in line or time.monotonic() > deadline:
                break
        assert (first / "policy.safetensors").is_file(), "the first run did not finish"
        children = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    # The second run's process dies with the study; nothing goes on writing into it.
    gone, alive = psutil.wait_procs(children, timeout=15)
    assert not alive
    assert not (out / CELL / "sac-h2" / "seed1" / "policy.safetensors").exists()
    mtimes = {f.name: f.stat().st_mtime_ns for f in first.iterdir() if f.is_file()}

    summary = run_study(path, out=out, workers=1, progress=False)
    assert summary.status == {str(first): FINISHED, str(out / CELL / "sac-h2" / "seed1"): DONE}
    assert {k: str(v) for k, v in summary.status.items()} == {  # as users read them
        str(first): "skipped (finished)",
        str(out / CELL / "sac-h2" / "seed1"): "done",
    }
    assert {f.name: f.stat().st_mtime_ns for f in first.iterdir() if f.is_file()} == mtimes
    assert (out / CELL / "sac-h2" / "seed1" / "policy.safetensors").is_file()
    # The CLI call left its command line; the status file covers both runs.
    cli = shlex.join(["guidedrl", "study", str(path), "--out", str(out), "--workers", "1"])
    assert (out / "commands.txt").read_text() == cli + "\n"
    status = json.loads((out / "status.json").read_text())
    # seed 0: "done" where the killed call recorded it before its kill, which a later
    # call keeps; else this call's "skipped (finished)"
    assert status.pop(f"{CELL}/sac-h2/seed0") in ("done", "skipped (finished)")
    assert status == {f"{CELL}/sac-h2/seed1": "done"}


@pytest.mark.parametrize("changed", ["checkpoint_every", "threads"])
def test_interrupted_run_resumes_after_a_change_that_keeps_results(tmp_path, changed):
    """A run interrupted under another checkpoint_every or threads is the same run: the
    study resumes it from its checkpoint (it used to fail on the fingerprint)."""
    import dataclasses

    from guidedrl.training import train

    text = SMOKE.replace("[defaults]\n", "[defaults]\ncheckpoint-every = 200\n")
    path = write_study(tmp_path, text if changed == "threads" else SMOKE)
    study = load_study(path, out=tmp_path / "out", algorithms=["sac-h2"], seeds=1)
    cfg = study.runs[0].config
    before = {"checkpoint_every": 100} if changed == "checkpoint_every" else {"threads": 2}
    run = train(dataclasses.replace(cfg, keep_checkpoints=True, **before))
    (run / "policy.safetensors").unlink()  # as if killed after its last checkpoint
    newest = sorted((run / "checkpoints").glob("step-*"))[-1]
    resumed_from = sorted((run / "checkpoints").glob("step-*"))[-2]
    import shutil

    shutil.rmtree(newest)
    summary = run_study(path, out=tmp_path / "out", algorithms=["sac-h2"], seeds=1, progress=False)
    assert summary.status == {str(run): DONE}, summary.status
    rows = list(csv.DictReader(open(run / "progress.csv")))
    assert [int(r["step"]) for r in rows] == [300, 600]
    assert int(resumed_from.name.removeprefix("step-")) < 600


def test_finished_run_with_another_config_is_not_skipped_silently(tmp_path):
    path = write_study(tmp_path, SMOKE)
    study = load_study(path, out=tmp_path / "out")
    run = Path(study.runs[0].config.run_dir)
    run.mkdir(parents=True)
    saved = {**study.runs[0].config.to_dict(), "steps": 999}
    (run / "config.json").write_text(json.dumps(saved))
    (run / "policy.safetensors").write_bytes(b"")
    with pytest.raises(ConfigError, match=r"holds a finished run with another config \(steps"):
        run_study(path, out=tmp_path / "out")


@pytest.mark.parametrize(
    ("old", "new", "key", "reason"),
    [
        ('["InvertedDoublePendulum"]', '["InvertedPendulm"]', "tasks", "unknown task"),
        ('algo = "td3"', 'algo = "td4"', "algorithms.td3.algo", "unknown algorithm 'td4'"),
        ("history = 2", "histroy = 2", "algorithms.sac-h2.histroy", "unknown flag"),
        ("history = 2", 'history = "two"', "algorithms.sac-h2.history", "expected an integer"),
        ("history = 2", "actor-lr = -1", "algorithms.sac-h2.actor-lr", "--actor-lr must be"),
        ("history = 2", "policy-delay = 3", "algorithms.sac-h2.policy-delay", "applies to --algo"),
        ("history = 2", "seed = 3", "algorithms.sac-h2.seed", "not a study flag"),
        ("hidden-sizes = [32, 32]", "hidden-sizes = 32", "defaults.hidden-sizes", "a list"),
        ("every = 300", "every = 0", "eval.every", "expected a positive integer"),
        ("budget = 600", "budgte = 600", "budgte", "unknown study key"),
        ("budget = 600", "budget = 600 600", "", "invalid TOML"),
    ],
)
def test_bad_study_file_is_rejected_before_any_run(tmp_path, old, new, key, reason):
    assert old in SMOKE
    path = write_study(tmp_path, SMOKE.replace(old, new, 1))
    out = tmp_path / "out"
    with pytest.raises(ConfigError) as e:
        run_study(path, out=out)
    message = str(e.value)
    assert "\n" not in message and reason in message
    line = next(i for i, t in enumerate(path.read_text().splitlines(), 1) if new in t)
    assert message.startswith(f"{path}:{line}:"), message
    if key:
        assert f": {key}: " in message
    assert not out.exists()


def test_cli_reports_a_bad_file_on_one_line(tmp_path, capsys):
    from guidedrl.cli import main

    path = write_study(tmp_path, SMOKE.replace('algo = "td3"', 'algo = "td4"'))
    assert main(["study", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"guidedrl study: error: {path}:") and "td4" in err and "\n" not in err
    assert main(["study", str(path), "--seeds", "0"]) == 2
    capsys.readouterr()
    good = write_study(tmp_path, SMOKE, name="good.toml")
    out = tmp_path / "sliced"
    assert main(["study", str(good), "--out", str(out), "--tasks", "Ant,Hopper"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--tasks Ant: not in" in err and "\n" not in err and not out.exists()


def test_presets_derive_every_run():
    thesis = load_study(STUDIES / "thesis.toml")
    cells = {(r.task, r.observability, r.algorithm) for r in thesis.runs}
    assert len(thesis.runs) == 250 and len(cells) == 25 and thesis.seeds == tuple(range(10))
    assert not [c for c in cells if c[1] == "full" and c[2] == "guided-sac"]
    assert "guided-sac" in thesis.skipped[0] and "fully observable" in thesis.skipped[0]
    hopper = {
        (r.observability, r.algorithm): r.config
        for r in thesis.runs
        if r.task == "Hopper" and r.seed == 3
    }
    assert hopper[("partial", "sac")].env == "guidedrl/POMDP-Hopper-v4"
    assert hopper[("full", "td3")].env == "Hopper-v4"
    cfg = hopper[("partial", "guided-sac")]
    assert (cfg.steps, cfg.eval_every, cfg.eval_episodes, cfg.history) == (1_000_000, 10_000, 10, 4)
    assert cfg.run_dir.endswith("results/thesis/Hopper-partial/guided-sac/seed3")

    ablations = {r.algorithm: r.config for r in load_study(STUDIES / "ablations.toml").runs}
    assert ablations["sac-h4"].history == ablations["td3-h4"].history == 4
    assert ablations["guided-no-imitation"].guided.imitation == "none"
    assert ablations["guided-critic-state"].guided.critic_input == "state"
    assert ablations["guided-imitation-normalize"].guided.imitation_normalize is True
    assert ablations["asym-sac"].algo == "asym-sac"
    # The -dim(A)/2 target, for guided SAC and for SAC at the same temperature.
    for name in (
        "guided-alpha-after-random-target-half",
        "sac-tuned-alpha-after-random-target-half",
    ):
        sac = ablations[name].sac
        assert (sac.target_entropy_scale, sac.tune_alpha_from) == (0.5, "start-steps")
    assert ablations["sac-tuned-alpha-after-random-target-half"].sac.tune_alpha is True

    smoke = load_study(STUDIES / "smoke.toml")
    assert len(smoke.runs) == 4 and smoke.budget <= 5_000

    pilot = {r.algorithm: r.config for r in load_study(STUDIES / "temperature.toml").runs}
    assert {c.sac.tune_alpha_from for c in pilot.values()} == {"start-steps"}
    assert pilot["guided-alpha-after-random-entropy-3"].sac.target_entropy == -3.0
    assert pilot["guided-alpha-after-random-alpha-1"].sac.alpha == 1.0

    # Issue 26's stage 2: the pilot seeds, not the result set's, and TGRL at its defaults.
    stage2 = load_study(STUDIES / "imitation-pilot.toml")
    assert {r.config.seed for r in stage2.runs} == {100, 101, 102}
    assert {r.config.steps for r in stage2.runs} == {100_000}
    tgrl = [r.config for r in stage2.runs if r.algorithm == "tgrl"]
    assert len(tgrl) == 6 and all(c.guided.tgrl and c.history == 4 for c in tgrl)

    # Issue 26's result set: the chosen arm as the pilot trained it, on other seeds.
    assert ablations["guided-tgrl"].guided.tgrl is True and ablations["guided-tgrl"].history == 4
    gap = load_study(STUDIES / "imitation-gap.toml").runs
    cells = sorted({(r.algorithm, r.observability) for r in gap})
    assert cells == [
        ("guided-no-imitation", "partial"),
        ("guided-tgrl", "full"),
        ("guided-tgrl", "partial"),
    ]
    assert {r.config.seed for r in gap} == {1, 2, 3}
    chosen = next(r.config for r in gap if r.algorithm == "guided-tgrl" and r.seed == 1)
    pilot = ROOT / "results/driving/v2/pilot/guidedrl-PedestrianCrossing-PO-v2-partial"
    pilot_run = pilot / "tgrl/seed0/config.json"
    trained = json.loads(pilot_run.read_text())
    assert chosen.guided.tgrl and chosen.sac.tune_alpha and chosen.episodes == trained["episodes"]
    assert asdict(chosen.guided) == trained["guided"]


def test_overrides_and_defaults(tmp_path):
    text = SMOKE.replace("tensorboard = false", "tensorboard = false\nalpha = 0.1")
    study = load_study(write_study(tmp_path, text), out=tmp_path / "o", budget=900, seeds=1)
    assert study.seeds == (0,) and len(study.runs) == 2
    by_alg = {r.algorithm: r.config for r in study.runs}
    assert by_alg["sac-h2"].steps == by_alg["td3"].steps == 900
    assert by_alg["sac-h2"].sac.alpha == 0.1  # a [defaults] section flag reaches sac...
    assert by_alg["td3"].sac.alpha == 0.2  # ...and not td3, which does not read it
    with pytest.raises(ConfigError, match="have at most 2 seeds"):
        load_study(tmp_path / "study.toml", seeds=3)


def test_find_line():
    text = 'a = 1\n\n[algorithms.x]\nalgo = "sac"\n"history" = 2\n[algorithms."y.z"]\n'
    assert find_line(text, ("a",)) == 1
    assert find_line(text, ("algorithms", "x")) == 3
    assert find_line(text, ("algorithms", "x", "history")) == 5
    assert find_line(text, ("algorithms", "x", "nothing")) == 3  # the closest parent
    assert find_line(text, ("algorithms", "y.z")) == 6


def test_slices_of_a_study(tmp_path):
    thesis = STUDIES / "thesis.toml"
    part = load_study(
        thesis, seeds=3, tasks=["Walker2d", "Hopper"], algorithms=["td3"], observability=["partial"]
    )
    cells = {(r.task, r.observability, r.algorithm, r.seed) for r in part.runs}
    assert cells == {(t, "partial", "td3", s) for t in ("Hopper", "Walker2d") for s in range(3)}
    whole = {r.config.run_dir: r.config for r in load_study(thesis).runs}
    assert all(whole[r.config.run_dir] == r.config for r in part.runs)  # same dirs, configs
    for kwargs, message in (
        ({"tasks": ["Ant"]}, "--tasks Ant: not in"),
        ({"algorithms": ["sac-h4"]}, "--algorithms sac-h4: not in"),
        ({"observability": ["none"]}, "--observability none: not in"),
        ({"tasks": []}, "--tasks needs at least one"),
    ):
        with pytest.raises(ConfigError, match=message):
            load_study(thesis, **kwargs)
    # a slice of a bad file is refused all the same
    path = write_study(tmp_path, SMOKE.replace('algo = "td3"', 'algo = "td4"'))
    with pytest.raises(ConfigError, match="td4"):
        load_study(path, algorithms=["sac-h2"])


def test_finished_run_from_an_older_version_is_recognised(tmp_path):
    """A finished run whose config.json predates a field that does not shape results
    (here keep_checkpoints) is still the same run: skipped, not refused."""
    from guidedrl.experiments.runner import config_differences

    cfg = load_study(write_study(tmp_path, SMOKE), out=tmp_path / "o").runs[0].config
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True)
    saved = json.loads(json.dumps(cfg.to_dict()))
    del saved["keep_checkpoints"]
    (run_dir / "config.json").write_text(json.dumps(saved))
    assert config_differences(cfg) == []
    saved["history"] = 3
    (run_dir / "config.json").write_text(json.dumps(saved))
    assert config_differences(cfg) == ["history 3 -> 2"]


def test_a_run_from_other_library_releases_is_the_same_run(tmp_path):
    """config.json's provenance (guidedrl and library versions) says where a run ran, not
    what it is: the study's "same run?" check still finds it the same, so it is skipped
    or resumed, not refused."""
    from guidedrl.config import provenance
    from guidedrl.experiments.runner import config_differences

    cfg = load_study(write_study(tmp_path, SMOKE), out=tmp_path / "o").runs[0].config
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True)
    here = provenance()
    assert here["versions"]["mujoco"] and here["versions"]["jax"]
    other = {"guidedrl_version": "0.1.0", "versions": {**here["versions"], "mujoco": "9.9"}}
    saved = {**other, **json.loads(json.dumps(cfg.to_dict()))}
    (run_dir / "config.json").write_text(json.dumps(saved))
    assert config_differences(cfg) == []


ROOT = Path(__file__).resolve().parents[1]


def test_an_algorithm_may_run_on_some_tasks_and_cells_with_its_own_seeds(tmp_path):
    """``tasks`` and ``seeds`` in an algorithm's table: the task names or cells
    (``<task>-<observability>``) it runs on, and its seeds (a count, a list, or a table by
    cell, task and ``default``); a name the file does not have is one line naming it."""
    text = (
        'tasks = ["Hopper", "Swimmer"]\nobservability = ["partial", "full"]\n'
        "seeds = 2\nbudget = 1000\n"
        '[algorithms.sac]\nalgo = "sac"\ntasks = ["Hopper", "Swimmer-full"]\n'
        'seeds = { default = 3, "Hopper-full" = [7] }\n'
        '[algorithms.td3]\nalgo = "td3"\ntasks = ["Swimmer"]\n'
    )
    study = load_study(write_study(tmp_path, text), out=tmp_path / "out")
    runs = sorted((r.algorithm, r.task, r.observability, r.seed) for r in study.runs)
    assert runs == [
        *[("sac", "Hopper", "full", 7)],
        *[("sac", "Hopper", "partial", s) for s in range(3)],
        *[("sac", "Swimmer", "full", s) for s in range(3)],
        *[("td3", "Swimmer", o, s) for o in ("full", "partial") for s in range(2)],
    ]
    assert len(load_study(write_study(tmp_path, text), out=tmp_path / "o", seeds=1).runs) == 5
    bad = write_study(tmp_path, text.replace('"Swimmer-full"', '"Swimer"'), "bad.toml")
    with pytest.raises(ConfigError, match=r"bad.toml:7: algorithms.sac.tasks: .*'Swimer'"):
        load_study(bad, out=tmp_path / "out")
    bad = write_study(tmp_path, text.replace('"Hopper-full" = [7]', "Hopper = -1"), "bad.toml")
    with pytest.raises(ConfigError, match=r"bad.toml:8: algorithms.sac.seeds.Hopper: .*-1"):
        load_study(bad, out=tmp_path / "out")
    nowhere = text.replace(
        'tasks = ["Swimmer"]', 'tasks = ["Swimmer-full"]\nobservability = ["partial"]'
    )
    with pytest.raises(ConfigError, match=r"bad.toml:9: algorithms.td3: runs nowhere"):
        load_study(write_study(tmp_path, nowhere, "bad.toml"), out=tmp_path / "out")
    empty = text.replace('tasks = ["Swimmer"]', "tasks = []")
    with pytest.raises(ConfigError, match=r"bad.toml:11: algorithms.td3.tasks: expected a non"):
        load_study(write_study(tmp_path, empty, "bad.toml"), out=tmp_path / "out")


@pytest.mark.parametrize(
    "order, first",
    [
        ("algorithm", [("sac", "Hopper", 0), ("sac", "Hopper", 1), ("sac", "Swimmer", 0)]),
        ("task", [("sac", "Hopper", 0), ("sac", "Hopper", 1), ("td3", "Hopper", 0)]),
        ("seed", [("sac", "Hopper", 0), ("sac", "Swimmer", 0), ("td3", "Hopper", 0)]),
    ],
)
def test_the_order_says_which_runs_train_first(tmp_path, order, first):
    text = (
        f'tasks = ["Hopper", "Swimmer"]\nseeds = 2\nbudget = 1000\norder = "{order}"\n'
        '[algorithms.sac]\nalgo = "sac"\n[algorithms.td3]\nalgo = "td3"\n'
    )
    study = load_study(write_study(tmp_path, text), out=tmp_path / "out")
    assert [(r.algorithm, r.task, r.seed) for r in study.runs[:3]] == first
    bad = write_study(tmp_path, text.replace(f'"{order}"', '"random"'), "bad.toml")
    with pytest.raises(ConfigError, match=r"bad.toml:4: order: unknown order 'random'"):
        load_study(bad, out=tmp_path / "out")


def test_an_algorithm_may_limit_itself_to_some_observabilities(tmp_path):
    """``observability = [...]`` in an algorithm's table keeps it to those cells; a value
    that is no observability is one line naming file, line and key."""
    text = (
        'tasks = ["Hopper"]\nobservability = ["partial", "full"]\nbudget = 1000\n'
        '[algorithms.sac]\nalgo = "sac"\nobservability = ["full"]\n'
        '[algorithms.td3]\nalgo = "td3"\n'
    )
    study = load_study(write_study(tmp_path, text), out=tmp_path / "out")
    cells = sorted((r.algorithm, r.observability) for r in study.runs)
    assert cells == [("sac", "full"), ("td3", "full"), ("td3", "partial")]
    bad = write_study(tmp_path, text.replace('["full"]\n[', '["blurry"]\n['), "bad.toml")
    with pytest.raises(ConfigError, match=r"bad.toml:6: algorithms.sac.observability: .*'blurry'"):
        load_study(bad, out=tmp_path / "out")


def test_a_study_marks_its_output_before_its_first_run_ends(tmp_path, monkeypatch):
    """A study killed during its first call leaves status.json, so that a report of the
    directory above leaves its runs out (a pilot kept under results/pomdp/pilots/)."""
    import guidedrl.experiments.runner as runner

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run_all", killed)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_study(write_study(tmp_path, SMOKE), out=out, backend="local", progress=False)
    assert json.loads((out / "status.json").read_text()) == {}


def test_status_json_says_what_became_of_each_run_as_it_ends(tmp_path, monkeypatch):
    """A run's status is in status.json as soon as the run ends, not when the whole call
    does: a 1M-step study's call lasts days, and one killed before its end keeps the
    statuses of the runs that ended (issue 41's stale published status)."""
    import guidedrl.experiments.runner as runner

    def one_then_killed(configs, *args, on_end=None, **kwargs):
        on_end(configs[0], DONE)
        on_end(configs[1], RunStatus(Kind.FAILED, "RuntimeError: boom"))
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run_all", one_then_killed)
    out, published = tmp_path / "out", tmp_path / "published"
    head = f'out = "{out}"\npublish = "{published}"\n'
    with pytest.raises(KeyboardInterrupt):
        run_study(write_study(tmp_path, head + SMOKE), backend="local", progress=False)
    want = {f"{CELL}/sac-h2/seed0": "done", f"{CELL}/sac-h2/seed1": "failed: RuntimeError: boom"}
    assert json.loads((out / "status.json").read_text()) == want
    assert json.loads((published / "status.json").read_text()) == want  # its copy too


def test_the_hopper_check_is_a_study_whose_runs_are_the_committed_ones():
    """scripts/hopper_guided_check.py became studies/hopper-guided.toml: the same runs."""
    from guidedrl.experiments.study import check_finished_runs

    study = load_study(STUDIES / "hopper-guided.toml", out=STUDIES.parent / "results" / "pomdp")
    assert {r.algorithm for r in study.runs} == {"guided-sac", "asym-sac", "sac-h4", "sac"}
    check_finished_runs(study)  # each committed run is the same run as the study's
    assert all((Path(r.config.run_dir) / "policy.safetensors").is_file() for r in study.runs)


def test_plan_prints_the_cost_and_trains_nothing(tmp_path):
    out = tmp_path / "o"
    r = subprocess.run(
        [sys.executable, "-m", "guidedrl", "study", str(STUDIES / "thesis.toml"), "--budget",
         "1000000", "--seeds", "10", "--out", str(out), "--plan", "--nodes", "4", "--cores",
         "8"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "250 runs at 1,000,000 steps" in r.stdout and "core-hours" in r.stdout
    assert "a cluster of 4 nodes x 8 runs each" in r.stdout and "MiB per run" in r.stdout
    assert not out.exists()  # nothing trained, nothing written
    from guidedrl.experiments.plan import buffer_bytes

    # float32 obs, next obs, state, next state, action, reward, terminated; int32 episode
    # step, int64 time, int8 actor (the buffer's own account, ReplayBuffer.nbytes)
    assert buffer_bytes(1_000_000, 17, 17, 6) == 1_000_000 * (4 * (34 + 34 + 6 + 2) + 4 + 8 + 1)


def test_plan_counts_what_finished_and_estimates_the_rest_by_it(tmp_path):
    """Where runs finished, the plan counts only the runs left: each by the median (not
    the mean) measured time of its row and cell, and a row with none by its reference
    estimate x this machine's measured factor; a finished run that says no time is done."""
    from guidedrl.config.algorithms import ALGORITHMS
    from guidedrl.experiments.plan import plan_lines

    text = SMOKE.replace("seeds = 2\n", "seeds = 5\n")
    study = load_study(write_study(tmp_path, text), out=tmp_path / "o")
    ref_sac, ref_td3 = (600 / ALGORITHMS[a].reference_rate for a in ("sac", "td3"))
    for seed, seconds in ((0, 100.0), (1, 100.0), (2, 700.0), (3, None)):  # sac-h2
        run = tmp_path / "o" / CELL / "sac-h2" / f"seed{seed}"
        run.mkdir(parents=True)
        time = "" if seconds is None else seconds
        (run / "progress.csv").write_text(f"step,time_elapsed\n600,{time}\n")
        (run / "policy.safetensors").write_bytes(b"")
    lines = "\n".join(plan_lines(study, workers=1, nodes=1, cores=1))
    factor = 100.0 / ref_sac  # the median of 100, 100, 700 over sac's reference
    assert f"finished: 4 of 10 runs, 15 min of training, {factor:.1f}x" in lines
    assert "sac-h2 on InvertedDoublePendulum-partial: 2 min measured (3 runs)" in lines
    left = 100.0 + 5 * factor * ref_td3  # sac-h2 seed 4 by its median; td3 by the factor
    assert "the 6 runs left" in lines
    assert f"this machine, --workers 1: {left / 60:,.0f} min" in lines
    assert f"{(300.0 + 5 * factor * ref_td3) / 60:,.0f} min" not in lines  # not the mean


def test_a_study_publishes_each_finished_run_without_its_checkpoints(tmp_path):
    """``publish``: the unfinished runs' checkpoints stay in OUT (outside a work tree,
    where any checkout resumes them); each finished run is copied to the published
    directory without checkpoints or whole-agent files, with the study's status."""
    text = SMOKE.replace("seeds = 2\n", "seeds = 1\n")
    text = text.replace("[defaults]\n", "[defaults]\nkeep-checkpoints = true\n")
    head = f'out = "{tmp_path / "runs"}"\npublish = "{tmp_path / "results"}"\n'
    summary = run_study(write_study(tmp_path, head + text), workers=1, progress=False,
                        algorithms=["sac-h2"], command="first")  # fmt: skip
    assert summary.ok
    run = tmp_path / "runs" / CELL / "sac-h2" / "seed0"
    published = tmp_path / "results" / CELL / "sac-h2" / "seed0"
    assert (run / "agent.safetensors").is_file() and (run / "checkpoints").is_dir()
    kept = sorted(
        p.name for p in run.iterdir() if p.name not in ("agent.safetensors", "checkpoints")
    )
    assert sorted(p.name for p in published.iterdir()) == kept
    assert (published / "policy.safetensors").read_bytes() == (
        run / "policy.safetensors"
    ).read_bytes()
    status = json.loads((tmp_path / "results" / "status.json").read_text())
    assert status == {f"{CELL}/sac-h2/seed0": "done"}
    # a published run of another config is never overwritten; one of this config that
    # changed is replaced whole (no stale file of the old copy stays)
    from guidedrl.experiments.study import publish_runs

    study = load_study(write_study(tmp_path, head + text), algorithms=["sac-h2"])
    (published / "stale.txt").write_text("from an older copy\n")
    (run / "progress.csv").write_text((run / "progress.csv").read_text())  # newer mtime
    assert publish_runs(study) == [published] and not (published / "stale.txt").exists()
    other = json.loads((published / "config.json").read_text())
    (published / "config.json").write_text(json.dumps({**other, "steps": 5}))
    notes = []
    assert publish_runs(study, notes=notes) == []
    assert notes == [f"not published: {published} holds a run with another config"]
    assert json.loads((published / "config.json").read_text())["steps"] == 5
    # a run finished where it is published only (its OUT gone: a fresh machine) is done
    published_config = published / "config.json"
    published_config.write_text(json.dumps(other))
    shutil.rmtree(tmp_path / "runs")
    earlier = {**status, f"{CELL}/td3/seed0": "done"}  # a run of another slice's call
    (tmp_path / "results" / "status.json").write_text(json.dumps(earlier))
    again = run_study(write_study(tmp_path, head + text), workers=1, progress=False,
                      algorithms=["sac-h2"], command="second")  # fmt: skip
    assert again.finished_before == [str(run)] and not run.exists()  # not trained again
    # ... and the fresh OUT took up the published history, which publishing it kept
    assert json.loads((tmp_path / "results" / "status.json").read_text()) == {
        f"{CELL}/sac-h2/seed0": "done",  # the first call's word for it, kept
        f"{CELL}/td3/seed0": "done",
    }
    assert (tmp_path / "results" / "commands.txt").read_text() == "first\nsecond\n"
    inside = head.replace(str(tmp_path / "results"), str(tmp_path / "runs" / "results"))
    with pytest.raises(ConfigError, match=r"in.toml:2: publish: .* must lie outside out"):
        load_study(write_study(tmp_path, inside + text, "in.toml"))


def test_retrain_before_trains_an_older_published_run_again_and_replaces_it(tmp_path):
    """``retrain-before``: a published run that an older guidedrl trained counts as not
    finished; it trains in OUT while the old copy stays published, and the new run
    replaces it when it finishes. A row's own key overrides the file's; a current run is
    skipped; a stale finished run in OUT is refused in one line; a bad version too."""
    from guidedrl.experiments.plan import plan_lines

    text = SMOKE.replace("seeds = 2\n", "seeds = 1\n")
    head = f'out = "{tmp_path / "runs"}"\npublish = "{tmp_path / "results"}"\n'
    path = write_study(tmp_path, head + text)
    assert run_study(path, workers=1, progress=False).ok
    shutil.rmtree(tmp_path / "runs")  # a fresh machine: the runs are published only
    old = {alg: tmp_path / "results" / CELL / alg / "seed0" for alg in ("sac-h2", "td3")}
    for run in old.values():  # both trained by "0.1.0"
        saved = json.loads((run / "config.json").read_text())
        (run / "config.json").write_text(json.dumps({**saved, "guidedrl_version": "0.1.0"}))
        (run / "old.txt").write_text("the 0.1.0 run\n")
    # the file says 0.5.0; td3's own table keeps its 0.1.0 run (0.1 is not older than 0.1)
    stale = text.replace('algo = "td3"\n', 'algo = "td3"\nretrain-before = "0.1"\n')
    path = write_study(tmp_path, head + 'retrain-before = "0.5.0"\n' + stale)
    study = load_study(path)
    assert [r.retrain_before for r in study.runs] == ["0.5.0", "0.1"]
    plan = "\n".join(plan_lines(study, workers=1, nodes=1, cores=1))
    assert "the 1 runs left (1 of them published by a guidedrl older than 0.5.0)" in plan
    summary = run_study(path, workers=1, progress=False)
    assert summary.ok and summary.done == [str(tmp_path / "runs" / CELL / "sac-h2" / "seed0")]
    assert summary.finished_before == [str(tmp_path / "runs" / CELL / "td3" / "seed0")]
    import guidedrl

    now = json.loads((old["sac-h2"] / "config.json").read_text())["guidedrl_version"]
    assert now == guidedrl.__version__ and not (old["sac-h2"] / "old.txt").exists()
    assert (old["td3"] / "old.txt").exists()  # not retrained
    # a stale finished run in OUT itself: refused, naming it
    run = tmp_path / "runs" / CELL / "sac-h2" / "seed0"
    saved = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**saved, "guidedrl_version": "0.4.9"}))
    with pytest.raises(ConfigError, match=r"seed0 hold finished runs older than .* 0\.5\.0"):
        run_study(path, workers=1, progress=False)
    with pytest.raises(ConfigError, match=r"retrain-before: expected a guidedrl version .*'new'"):
        load_study(write_study(tmp_path, head + 'retrain-before = "new"\n' + text, "v.toml"))
    with pytest.raises(ConfigError, match=r"retrain-before: needs publish"):
        load_study(write_study(tmp_path, 'retrain-before = "0.5"\n' + text, "p.toml"))
    with pytest.raises(ConfigError, match=r"retrain-before: needs publish"):  # any slice
        load_study(write_study(tmp_path, stale, "s.toml"), algorithms=["sac-h2"])
    with pytest.raises(ConfigError, match=r"td3.retrain-before: 999.0 is newer than"):
        load_study(write_study(tmp_path, head + stale.replace('"0.1"', '"999.0"'), "n.toml"))
    from guidedrl.experiments.study_file import version_key

    assert version_key("0.5") == version_key("0.5.0") < version_key("0.5.1")
    assert version_key(None) < version_key("0.0.1") and version_key("0.10") > version_key("0.9")


TEACHER_STUDY = """\
tasks = ["Hopper"]
observability = ["partial"]
seeds = 1
budget = 400

[eval]
every = 400
episodes = 1

[defaults]
start-steps = 100
update-after = 100
hidden-sizes = [16]
tensorboard = false

[algorithms.student]
algo = "distilled-sac"
teacher = "{row:teacher}"
dagger-steps = 200

[algorithms.teacher]
algo = "sac"
policy-input = "state"
"""


def test_one_study_trains_a_students_teacher_first(tmp_path):
    """``teacher = "{row:NAME}"``: each student's teacher is that row's run on its cell
    and seed, trained first by the same call though the student comes first in the file
    and a worker is free; a student whose teacher failed fails too, naming it."""
    out = tmp_path / "o"
    study = load_study(write_study(tmp_path, TEACHER_STUDY), out=out)
    student, teacher = study.runs
    assert student.config.distill.teacher == teacher.config.run_dir
    summary = run_study(study.path, out=out, workers=2, progress=False)
    assert summary.ok, summary.failed
    ends = {
        r.algorithm: json.loads((Path(r.config.run_dir) / "config.json").read_text())
        for r in study.runs
    }
    assert ends["student"]["distill"]["teacher"] == teacher.config.run_dir
    # the student started after its teacher had finished: its first row is later
    first = {
        r.algorithm: (Path(r.config.run_dir) / "config.json").stat().st_mtime for r in study.runs
    }
    assert first["teacher"] < first["student"]
    assert (Path(teacher.config.run_dir) / "policy.safetensors").stat().st_mtime < first["student"]
    # a teacher that fails takes its student with it, by name
    other = tmp_path / "o2"
    (other / "Hopper-partial").mkdir(parents=True)
    (other / "Hopper-partial" / "teacher").write_text("not a directory\n")
    summary = run_study(study.path, out=other, workers=2, progress=False)
    reasons = {Path(d).parent.name: st.headline for d, st in summary.failed.items()}
    assert set(reasons) == {"teacher", "student"}
    assert reasons["student"].startswith(f"failed: its teacher {other / 'Hopper-partial'}")


@pytest.mark.parametrize(
    "old,new,reason",
    [
        ('"{row:teacher}"', '"{row:nobody}"', r"\{row:nobody\} names no other algorithm"),
        ('policy-input = "state"\n', 'policy-input = "state"\nseeds = [5]\n',
         r"\{row:teacher\} has no run on Hopper-partial seed 0"),
    ],
)  # fmt: skip
def test_a_row_teacher_that_cannot_teach_is_one_line(tmp_path, old, new, reason):
    with pytest.raises(ConfigError, match=reason):
        load_study(write_study(tmp_path, TEACHER_STUDY.replace(old, new)), out=tmp_path / "o")


def test_a_worker_with_newer_code_rebuilds_the_config_a_driver_sent(tmp_path):
    """A study's driver sends each run's config as JSON data, not a pickle of its class:
    a worker importing code with a field the driver did not know loads it at its
    default, and data it cannot load is one failed status that names why."""
    from guidedrl.experiments.one_run import from_portable, portable
    from guidedrl.experiments.status import Kind

    cfg = load_study(write_study(tmp_path, SMOKE), out=tmp_path / "o").runs[0].config
    data = portable(cfg)
    assert from_portable(data) == cfg
    assert from_portable(cfg) is cfg  # what a driver older than portable() sends
    older = json.loads(json.dumps(data))
    del older["sac"]["belief_weight"]  # what a driver of 0.5 sent
    assert from_portable(older) == cfg
    newer = {**data, "warp_drive": True}  # a field this worker does not know
    status = from_portable(newer)
    assert status.kind is Kind.FAILED and "warp_drive" in status.reason


def test_the_driver_says_once_when_the_code_under_it_changed(monkeypatch):
    import importlib

    from guidedrl.experiments.runner import _CodeWatch

    provenance = importlib.import_module("guidedrl.config.provenance")  # the module

    said, notes = [], []
    watch = _CodeWatch(said.append, notes)
    watch.check()
    assert said == [] and notes == []
    monkeypatch.setattr(provenance, "source_stamp", lambda: "edited")
    watch.check()
    watch.check()
    assert len(said) == 1 and said[0].startswith("note: the guidedrl code changed")
    assert notes == [_CodeWatch.NOTE]

"""Bad input, everywhere: one line naming the bad value, a non-zero exit, no traceback,
and nothing half-written. CLI cases run in-process through ``guidedrl.cli.main`` (what
the console script calls); a few also run as real subprocesses."""

import io
import json
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout

import gymnasium as gym
import numpy as np
import pytest

import guidedrl  # noqa: F401
from guidedrl.cli import main


def run_cli(args):
    err, out = io.StringIO(), io.StringIO()
    with redirect_stderr(err), redirect_stdout(out):
        try:
            code = main(args)
        except SystemExit as e:  # argparse's own errors
            code = e.code
    return code, err.getvalue().strip()


CLI = [
    (["train", "--env", "Hoper-v4"], "did you mean Hopper-v4"),
    (["train", "--env", "guidedrl/POMDP-Hoper-v4"], "guidedrl/POMDP-Hopper-v4"),
    (["train", "--algo", "ppo"], "ppo"),
    (["train", "--actor-lr", "-0.001"], "-0.001"),
    (["train", "--critic-lr", "0"], "--critic-lr"),
    (["train", "--alpha-lr", "-1"], "--alpha-lr"),
    (["train", "--batch-size", "0"], "--batch-size"),
    (["train", "--batch-size", "-5"], "-5"),
    (["train", "--batch-size", "2000000"], "--buffer-size"),
    (["train", "--steps", "0"], "--steps"),
    (["train", "--steps", "-100"], "-100"),
    (["train", "--steps", "ten"], "ten"),
    (["train", "--history", "-1"], "--history"),
    (["train", "--gamma", "1.5"], "1.5"),
    (["train", "--tau", "nan"], "nan"),
    (["train", "--tau", "0"], "--tau"),
    (["train", "--hidden-sizes", "0"], "--hidden-sizes"),
    (["train", "--policy-delay", "0"], "--policy-delay"),
    (["train", "--alpha", "-1"], "--alpha"),
    (["train", "--eval-every", "0"], "--eval-every"),
    (["train", "--eval-episodes", "-2"], "-2"),
    (["train", "--checkpoint-every", "-1"], "--checkpoint-every"),
    (["train", "--seed", "-3"], "-3"),
    (["train", "--no-such-flag"], "--no-such-flag"),
    (["train", "--policy-input", "state", "--history", "4"], "--history 4"),
    (["train", "--algo", "guided-sac", "--env", "Hopper-v4"], "info['state']"),
    (["train", "--algo", "guided-sac", "--guide-prob", "0.3"], "--schedule guide-prob"),
    (["train", "--algo", "sac", "--imitation", "kl"], "guided-sac"),
    (["train", "--algo", "td3", "--tune-alpha"], "--tune-alpha"),
    (["train", "--algo", "sac", "--policy-delay", "3"], "--policy-delay"),
    (["train", "--algo", "guided-sac", "--imitation-weight", "-1"], "-1"),
    (["train", "--algo", "guided-sac", "--schedule", "sometimes"], "sometimes"),
    (["train", "--algo", "guided-sac", "--schedule", "guide-prob", "--guide-prob", "2"], "2"),
    (["train", "--algo", "asym-sac", "--policy-input", "state"], "--policy-input"),
    (["train", "--policy-input", "pixels"], "pixels"),
    (["eval", "/nonexistent/run"], "/nonexistent/run"),
    (["eval", ".", "--episodes", "0"], "--episodes"),
    (["eval", ".", "--eval-episodes", "-2"], "--eval-episodes"),
    (["train", "--resume", "/nonexistent/run"], "/nonexistent/run"),
    (["plot", "/nonexistent/run"], "/nonexistent/run"),
    (["eval-driving", "--policy", "brake-maybe"], "brake-maybe"),
    # registered, but the mujoco-py tasks cannot be made here: a one-line answer too
    (["train", "--env", "Hopper-v3"], "cannot make 'Hopper-v3' here (ImportError: The mujoco"),
    (
        ["train", "--histroy", "4"],
        "train: error: unrecognized flag --histroy; did you mean --history",
    ),
    (["train", "--batchsize=5"], "did you mean --batch-size"),
    (["report", ".", "--ot", "x"], "report: error: unrecognized flag --ot; did you mean --out?"),
    (["eval", "a", "b"], "eval: error: unrecognized arguments: b"),
    (["video", "/nonexistent/run", "--out", "v.gif"], "/nonexistent/run"),
    (["video", ".", "--out", "v.mp4"], "v.mp4"),
    (["video", ".", "--out", "v.gif", "--size", "big"], "'big'"),
    (["video", ".", "--out", "v.gif", "--steps", "0"], "--steps"),
    (["video", ".", "--out", "v.gif", "--every", "-1"], "--every"),
]


@pytest.mark.parametrize("args,named", CLI, ids=[" ".join(a) for a, _ in CLI])
def test_cli_rejects_with_one_line(args, named, tmp_path):
    out = tmp_path / "x"
    if args[0] == "train" and "--resume" not in args:
        args = [*args, "--out", str(out)]
    code, err = run_cli(args)
    assert code == 2, err
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert named in err
    assert not out.exists()  # no run directory left behind


@pytest.mark.parametrize("args,named", [CLI[0], CLI[25], CLI[34]])
def test_console_entry_point_exits_non_zero(args, named, tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "guidedrl",
            *args,
            *(["--out", str(tmp_path / "x")] if args[0] == "train" else []),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and named in r.stderr


@pytest.mark.parametrize(
    "typed", ["Hoper-v4", "Hopper-v3", "Hopper", "walker2d-v4", "PedestrianCrossing-v0"]
)
def test_suggested_ids_can_be_made(typed, tmp_path):
    code, err = run_cli(["train", "--env", typed, "--out", str(tmp_path / "x")])
    assert code == 2 and err.startswith("guidedrl train: error: ") and "did you mean" in err
    suggested = err.split("did you mean ")[1].rstrip("?").split(", ")
    assert 1 <= len(suggested) <= 3
    for env_id in suggested:
        gym.make(env_id).close()  # every suggestion works here
    if "opper" in typed:  # the project's own id is offered, the mujoco-py ones are not
        assert "guidedrl/POMDP-Hopper-v4" in suggested and "Hopper-v3" not in suggested
        assert suggested[0] == "Hopper-v4"


def test_make_failures_are_one_line_errors():
    from guidedrl.envs import make
    from guidedrl.errors import ConfigError

    with pytest.raises(ConfigError, match=r"^cannot make 'Hopper-v2' here \(ImportError: "):
        make("Hopper-v2")
    with pytest.raises(ConfigError, match="with mask='vel' .*unknown mask 'vel'") as e:
        make("guidedrl/POMDP-Hopper-v4", mask="vel")  # the id is fine: no other offered
    assert "did you mean" not in str(e.value) and "\n" not in str(e.value)


ENV = [
    ("guidedrl/PedestrianCrossing-v0", {"ego_speedkmh": 30.0}, "ego_speedkmh"),
    ("guidedrl/PedestrianCrossing-v0", {"ego_speed_kmh": 500.0}, "ego_speed_kmh"),
    ("guidedrl/PedestrianCrossing-v0", {"spawn_side": "middle"}, "spawn_side"),
    ("guidedrl/PedestrianCrossing-v0", {"spawn_index": 7}, "spawn_index"),
    (
        "guidedrl/PedestrianCrossing-PO-v0",
        {"pedestrian_behaviour": "dance"},
        "pedestrian_behaviour",
    ),
    ("guidedrl/PedestrianCrossing-PO-v0", {"pedestrian_speed_mps": -1.0}, "pedestrian_speed_mps"),
    ("guidedrl/PedestrianCrossing-PO-v0", {"distance_m": float("nan")}, "distance_m"),
]


@pytest.mark.parametrize("env_id,options,named", ENV)
def test_env_options_rejected_naming_the_key(env_id, options, named):
    env = gym.make(env_id)
    with pytest.raises(ValueError, match=named):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize(
    "env_id,action",
    [
        ("guidedrl/POMDP-Hopper-v4", [np.nan, 0.0, 0.0]),
        ("guidedrl/POMDP-Swimmer-v5", [np.inf, 0.0]),
        ("guidedrl/PedestrianCrossing-v0", [0.0, np.nan]),
    ],
)
def test_nan_actions_rejected(env_id, action):
    env = gym.make(env_id, disable_env_checker=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="(?i)nan|inf"):
        env.step(np.array(action, np.float32))


def test_env_kwargs_rejected():
    with pytest.raises(ValueError, match="vel"):
        gym.make("guidedrl/POMDP-Hopper-v4", mask="vel")
    with pytest.raises(ValueError, match="2.0"):
        gym.make("guidedrl/POMDP-Hopper-v4", obs_dropout=2.0)
    with pytest.raises(ValueError, match="r_crashh"):
        gym.make("guidedrl/PedestrianCrossing-v0", r_crashh=-1.0)


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    from conftest import small_config

    from guidedrl.training import train

    out = tmp_path_factory.mktemp("r") / "run"
    return train(small_config(out, env="Pendulum-v1", hidden_sizes=(8,)))


def test_a_task_that_cannot_render_is_one_line(finished_run, tmp_path):
    """``video`` of a run whose task cannot render here (Pendulum without pygame; a MuJoCo
    task without its OpenGL backend) says so in one line, exit 2, and writes nothing."""
    try:
        import pygame  # noqa: F401

        pytest.skip("pygame is installed: Pendulum renders here")
    except ImportError:
        pass
    gif = tmp_path / "v.gif"
    code, err = run_cli(["video", str(finished_run), "--out", str(gif), "--steps", "3"])
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "cannot render Pendulum-v1 (DependencyNotInstalled" in err and not gif.exists()


def corrupt_policy(run, how):
    p = run / "policy.safetensors"
    data = p.read_bytes()
    if how == "truncated":
        p.write_bytes(data[: len(data) // 3])
    elif how == "pickle":
        import pickle

        p.write_bytes(pickle.dumps({"weights": [1, 2, 3]}))
    elif how == "foreign":
        from safetensors.numpy import save_file

        save_file({"w": np.zeros(2, np.float32)}, str(p), metadata={"format": "other"})
    elif how == "version":
        from safetensors import safe_open
        from safetensors.numpy import load_file, save_file

        with safe_open(str(p), "numpy") as f:
            meta = dict(f.metadata())
        save_file(load_file(str(p)), str(p), metadata={**meta, "format_version": "99"})
    elif how == "shapes":
        from safetensors import safe_open
        from safetensors.numpy import load_file, save_file

        with safe_open(str(p), "numpy") as f:
            meta = dict(f.metadata())
        t = load_file(str(p))
        t["hidden_0.kernel"] = np.zeros((5, 8), np.float32)
        save_file(t, str(p), metadata=meta)


@pytest.mark.parametrize(
    "how,named",
    [
        ("truncated", "policy.safetensors"),
        ("pickle", "not a valid safetensors"),
        ("foreign", "not a guidedrl policy"),
        ("version", "version '99'"),
        ("shapes", "hidden_0"),
    ],
)
def test_bad_policy_files_refused(finished_run, tmp_path, how, named):
    import shutil

    run = tmp_path / "copy"
    shutil.copytree(finished_run, run)
    corrupt_policy(run, how)
    code, err = run_cli(["eval", str(run), "--episodes", "1"])
    assert code == 2 and len(err.splitlines()) == 1 and named in err, err


@pytest.mark.parametrize(
    "content,named",
    [
        ("{not json", "not valid JSON"),
        ('{"algo": "sac", "lr": 1}', "lr"),
        ('{"algo": "sac", "steps": -5}', "--steps"),
    ],
)
def test_bad_run_config_on_resume(tmp_path, content, named):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(content)
    code, err = run_cli(["train", "--resume", str(run)])
    assert code == 2 and len(err.splitlines()) == 1 and named in err, err


def test_nan_loss_stops_the_run_naming_it(tmp_path, monkeypatch, small):
    """A NaN in a loss stops the run with its name and step; the last checkpoint stays."""
    import guidedrl.algos as algos
    from guidedrl.errors import GuidedRLError
    from guidedrl.training import train

    real = algos.make_algorithm

    def poisoned(cfg, act_dim):
        algo = real(cfg, act_dim)
        update, calls = algo.update, []

        def bad_update(state, batches):
            calls.append(1)
            state, m = update(state, batches)
            if len(calls) >= 8:
                m = {**m, "critic_loss": m["critic_loss"] * np.nan}
            return state, m

        algo.update = bad_update
        return algo

    monkeypatch.setattr(algos, "make_algorithm", poisoned)
    cfg = small(
        env="Pendulum-v1", steps=2000, eval_every=1000, hidden_sizes=(8,), checkpoint_every=200
    )
    with pytest.raises(GuidedRLError, match=r"critic_loss became nan at step 450"):
        train(cfg)
    manifests = sorted((tmp_path / "run" / "checkpoints").glob("step-*/manifest.json"))
    assert manifests and json.loads(manifests[-1].read_text())["step"] == 400
    assert not (tmp_path / "run" / "policy.safetensors").exists()


@pytest.mark.parametrize(
    "text,named",
    [
        (
            'tasks = ["Hopperr"]\nseeds = 1\nbudget = 100\n[algorithms.sac]\nalgo = "sac"\n',
            "Hopperr",
        ),
        ('tasks = ["Hopper"]\nseeds = 1\nbudget = -5\n[algorithms.sac]\nalgo = "sac"\n', "budget"),
        (
            'tasks = ["Hopper"]\nseeds = 1\nbudget = 100\n[algorithms.x]\nalgo = "sac"\nlr = 1\n',
            "algorithms.x.lr",
        ),
        ("tasks = [\n", "invalid TOML"),
    ],
)
def test_study_files_rejected_through_the_cli(tmp_path, text, named):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code, err = run_cli(["study", str(path), "--out", str(tmp_path / "out")])
    assert code == 2 and len(err.splitlines()) == 1 and named in err and str(path) in err, err
    assert not (tmp_path / "out").exists()


def test_missing_study_file_and_report_dir(tmp_path):
    code, err = run_cli(["study", str(tmp_path / "none.toml")])
    assert code == 2 and "none.toml" in err and len(err.splitlines()) == 1
    code, err = run_cli(["report", str(tmp_path / "nowhere")])
    assert code == 2 and "nowhere" in err and len(err.splitlines()) == 1

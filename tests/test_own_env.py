"""A user's own simulator: Gymnasium's ``module:id`` from the command line and Python,
recorded in the run so that ``eval`` re-imports it in a fresh process; one-line errors
for a module that cannot be imported or does not register its id; every algorithm the
CLI offers starts with the progress bar on."""

import csv
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from guidedrl.config import ALGOS, ConfigError
from guidedrl.envs import import_env_module

MODULE = textwrap.dedent(
    '''
    """Pendulum with the angular velocity hidden; the full observation in info["state"]."""
    import gymnasium as gym
    import numpy as np


    class HiddenVelPendulum(gym.Wrapper):
        def __init__(self):
            super().__init__(gym.make("Pendulum-v1"))

        def reset(self, **kw):
            obs, info = self.env.reset(**kw)
            return self._hide(obs), {**info, "state": obs.astype(np.float32)}

        def step(self, a):
            obs, r, term, trunc, info = self.env.step(a)
            return self._hide(obs), r, term, trunc, {**info, "state": obs.astype(np.float32)}

        @staticmethod
        def _hide(obs):
            return np.array([obs[0], obs[1], 0.0], np.float32)


    gym.register("mypend/HiddenVelPendulum-v0", entry_point=HiddenVelPendulum)
    '''
)
ID = "mypend:mypend/HiddenVelPendulum-v0"
TINY = ["--steps", "300", "--start-steps", "100", "--update-after", "100", "--eval-every",
        "300", "--eval-episodes", "1", "--hidden-sizes", "16", "--no-tensorboard",
        "--checkpoint-every", "0"]  # fmt: skip


from conftest import guidedrl_cli as guidedrl  # noqa: E402


@pytest.fixture
def user_dir(tmp_path):
    (tmp_path / "mypend.py").write_text(MODULE)
    (tmp_path / "nothing.py").write_text("x = 1\n")
    (tmp_path / "broken.py").write_text("raise RuntimeError('no licence server')\n")
    return tmp_path


def test_module_id_trains_from_the_cli_and_evaluates_in_a_fresh_process(user_dir):
    r = guidedrl("train", "--algo", "guided-sac", "--env", ID, *TINY, "--no-progress",
                 "--out", "run", cwd=user_dir)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads((user_dir / "run" / "config.json").read_text())["env"] == ID
    r = guidedrl("eval", "run", "--episodes", "2", cwd=user_dir)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"{ID}: mean return")
    # from another directory: one line naming the file it trained with and what finds it
    elsewhere = user_dir / "elsewhere"
    elsewhere.mkdir()
    run = str(user_dir / "run")
    r = guidedrl("eval", run, "--episodes", "1", cwd=elsewhere)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "cannot import module 'mypend'" in lines[0]
    assert f"trained with {user_dir / 'mypend.py'}: run from {user_dir}" in lines[0]
    assert f"PYTHONPATH={user_dir}" in lines[0] and "changed" not in lines[0]
    env = {**os.environ, "PYTHONPATH": str(user_dir)}
    ok = subprocess.run([sys.executable, "-m", "guidedrl", "eval", run, "--episodes", "1"],
                        capture_output=True, text=True, cwd=elsewhere, env=env)  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    (user_dir / "mypend.py").write_text(MODULE + "\n# edited\n")
    r = guidedrl("eval", run, "--episodes", "1", cwd=elsewhere)
    assert r.returncode == 2 and "(that file has changed since)" in r.stderr, r.stderr


@pytest.mark.parametrize(
    "env,message",
    [
        ("nosuchmodule:x/Y-v0", "cannot import module 'nosuchmodule' (ModuleNotFoundError"),
        ("broken:x/Y-v0", "cannot import module 'broken' (RuntimeError: no licence server)"),
        ("nothing:x/Y-v0", "module 'nothing' does not register 'x/Y-v0'"),
        ("mypend:mypend/Hidden-v0", "it registers mypend/HiddenVelPendulum-v0"),
        # the bare id of a run trained after `import mypend`: the module is named for it
        ("mypend/Other-v0", "write it as module:id (mypend:mypend/Other-v0?)"),
    ],
)
def test_a_module_that_fails_is_one_line_and_exit_2(user_dir, env, message):
    r = guidedrl("train", "--env", env, *TINY, "--out", "run", cwd=user_dir)
    assert r.returncode == 2
    assert message in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


HOPPER_MODULE = textwrap.dedent(
    """
    import gymnasium as gym
    from guidedrl.envs import PrivilegedState

    def make():
        env = gym.make("Hopper-v4")
        return PrivilegedState(env)

    gym.register("myhop/Hopper-v0", entry_point=make)
    """
)


def test_gymnasium_s_v4_notice_stays_out_of_a_one_line_error(user_dir):
    """A user's own -v4 MuJoCo task: Gymnasium's "out of date" notice is theirs to see
    (guidedrl silences it for its own -v4 ids only) once the run starts, never in front
    of a one-line error."""
    (user_dir / "myhop.py").write_text(HOPPER_MODULE)
    (user_dir / "taken").mkdir()
    (user_dir / "taken" / "x").write_text("")
    args = ("train", "--env", "myhop:myhop/Hopper-v0", *TINY, "--no-progress")
    r = guidedrl(*args, "--out", "taken", cwd=user_dir)
    assert r.returncode == 2 and "already exists" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    r = guidedrl(*args, "--out", "run", "--steps", "100", "--eval-every", "100", cwd=user_dir)
    assert r.returncode == 0, r.stderr
    notice = [ln for ln in r.stderr.splitlines() if "out of date" in ln]
    assert len(notice) == 1 and notice[0].startswith("guidedrl: warning (DeprecationWarning)")


def test_a_budget_the_warm_up_swallows_is_one_warning_naming_the_flags(user_dir):
    r = guidedrl("train", "--algo", "sac", "--env", ID, "--steps", "300", "--eval-every",
                 "10000", "--hidden-sizes", "16", "--no-tensorboard", "--no-progress",
                 "--checkpoint-every", "0", "--out", "run", cwd=user_dir)  # fmt: skip
    assert r.returncode == 0, r.stderr
    said = [ln for ln in r.stderr.splitlines() if ln.startswith("guidedrl: warning: --steps")]
    assert said == [
        "guidedrl: warning: --steps 300 <= --update-after 1,000: no gradient step runs, "
        "nothing is learned; lower --update-after and --start-steps (and --eval-every "
        "10,000: one evaluation, at the end)"
    ], r.stderr
    r = guidedrl("train", "--algo", "sac", "--env", ID, *TINY, "--start-steps", "300",
                 "--no-progress", "--out", "run2", cwd=user_dir)  # fmt: skip
    assert "every action is uniformly random" in r.stderr and "--start-steps" in r.stderr
    r = guidedrl("train", "--algo", "sac", "--env", ID, *TINY, "--no-progress", "--out",
                 "run3", cwd=user_dir)  # fmt: skip
    assert "guidedrl: warning: --steps" not in r.stderr, r.stderr


def test_import_env_module_returns_the_registered_id(user_dir, monkeypatch):
    monkeypatch.chdir(user_dir)
    assert import_env_module("Pendulum-v1") == "Pendulum-v1"
    assert import_env_module(ID) == "mypend/HiddenVelPendulum-v0"
    with pytest.raises(ConfigError, match="expected module:id"):
        import_env_module(":x/Y-v0")


@pytest.mark.parametrize("algo", ALGOS)
def test_every_algorithm_starts_from_the_cli_with_the_progress_bar_on(user_dir, algo):
    """The progress bar is on by default; its start-of-run estimate knows every algorithm
    (it once raised KeyError for the recurrent ones). No update is due in 100 steps, so
    the run is the start, acting, an evaluation and the files (updates are tested
    elsewhere; their compilation would be most of this test's time). The distilled
    student's teacher (a run on the state) trains first, the same way."""
    tiny = ["--env", ID, "--steps", "100", "--start-steps", "100", "--update-after", "1000",
            "--eval-every", "100", "--eval-episodes", "1", "--hidden-sizes", "16",
            "--no-tensorboard", "--checkpoint-every", "0"]  # fmt: skip
    extra = []
    if algo == "distilled-sac":
        r = guidedrl("train", "--policy-input", "state", *tiny, "--out", "teacher", cwd=user_dir)
        assert r.returncode == 0, r.stderr
        extra = ["--teacher", "teacher"]
    r = guidedrl("train", "--algo", algo, *tiny, *extra, "--out", "run", cwd=user_dir)
    assert r.returncode == 0, r.stderr
    assert f"training {algo} on {ID}" in r.stderr


# --- studies and reports name environments by id ---------------------------------------

STUDY = """\
env = {ENV}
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
checkpoint-every = 0

[algorithms.sac]
algo = "sac"

[algorithms.guided]
algo = "guided-sac"
"""
CELL = "mypend-HiddenVelPendulum-v0"


def study_file(where, env: str, extra: str = "") -> str:
    path = where / "study.toml"
    path.write_text(extra + STUDY.replace("{ENV}", env))
    return str(path)


def test_a_study_lists_env_ids_and_says_their_observability(user_dir, monkeypatch):
    from guidedrl.experiments.study_file import load_study

    monkeypatch.chdir(user_dir)
    study = load_study(study_file(user_dir, f'["{ID}"]'), out="out")
    assert {(r.task, r.observability, r.algorithm) for r in study.runs} == {
        (ID, "custom", "sac"),
        (ID, "custom", "guided"),
    }
    assert {r.config.env for r in study.runs} == {ID}
    assert {Path(r.config.run_dir).parent.parent.name for r in study.runs} == {f"{CELL}-custom"}
    # a table says what each id is; privileged algorithms skip a fully observable one
    table = f'{{"{ID}" = "partial", "Pendulum-v1" = "full"}}'
    study = load_study(study_file(user_dir, table, 'tasks = ["Hopper"]\n'), out="out")
    cells = {(Path(r.config.run_dir).parent.parent.name, r.algorithm) for r in study.runs}
    assert cells == {
        ("Hopper-partial", "sac"),
        ("Hopper-partial", "guided"),
        (f"{CELL}-partial", "sac"),
        (f"{CELL}-partial", "guided"),
        ("Pendulum-v1-full", "sac"),
    }
    assert any("Pendulum-v1 (full)" in note for note in study.skipped)
    # slices: by id, and by the observability the file says
    only = load_study(study.path, out="out", tasks=["Pendulum-v1"])
    assert {r.config.env for r in only.runs} == {"Pendulum-v1"}
    only = load_study(study.path, out="out", observability=["partial"])
    assert {r.config.env for r in only.runs} == {ID, "guidedrl/POMDP-Hopper-v4"}


@pytest.mark.parametrize(
    "env,extra,message",
    [
        (f'{{"{ID}" = "hidden"}}', "", "unknown observability 'hidden'"),
        (f'["{ID}", "other:{ID.split(":")[1]}"]', "", "would share the run directory"),
        ('[":x/Y-v0"]', "", "expected an environment id"),
        ("[]", "", "expected a non-empty list"),
    ],
)
def test_bad_env_entries_are_one_line(user_dir, env, extra, message):
    from guidedrl.experiments.study_file import load_study

    with pytest.raises(ConfigError, match=re.escape(message)) as e:
        load_study(study_file(user_dir, env, extra), out=str(user_dir / "out"))
    assert "\n" not in str(e.value)


def test_study_and_report_of_a_user_env_from_the_cli(user_dir):
    """A fresh process per run imports the module from module:id; the report labels the
    rows with what the study said (partial), not a guess from the name."""
    path = study_file(user_dir, f'{{"{ID}" = "partial"}}')
    r = guidedrl("study", path, "--out", "out", "--workers", "2", cwd=user_dir)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 done" in r.stdout + r.stderr, r.stdout + r.stderr
    r = guidedrl("report", "out", "--out", "rep", cwd=user_dir)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(open(user_dir / "rep" / "table.csv")))
    assert {(row["task"], row["observability"], row["algorithm"]) for row in rows} == {
        ("mypend/HiddenVelPendulum", "partial", "sac"),
        ("mypend/HiddenVelPendulum", "partial", "guided"),
    }


@pytest.mark.xdist_group("ray")  # one Ray at a time (test_cluster.py joins with auto)
@pytest.mark.skipif(
    __import__("importlib").util.find_spec("ray") is None, reason="ray is not installed"
)
def test_ray_workers_import_the_users_module(user_dir, monkeypatch):
    from guidedrl.experiments.study import run_study

    monkeypatch.chdir(user_dir)
    path = study_file(user_dir, f'["{ID}"]')
    summary = run_study(path, out="ray", backend="ray", workers=2, progress=False,
                        algorithms=["sac"])  # fmt: skip
    assert summary.ok and len(summary.done) == 1, summary

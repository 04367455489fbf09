"""The CLI contract: flags, a smoke run, eval, plot, and one-line errors for bad input."""

import csv
import json
import re
import subprocess
from importlib.metadata import version

import pytest
from conftest import guidedrl_cli

from guidedrl.cli import main
from guidedrl.config import cpu

TINY = [
    "--steps",
    "600",
    "--start-steps",
    "200",
    "--update-after",
    "200",
    "--eval-every",
    "300",
    "--eval-episodes",
    "2",
    "--hidden-sizes",
    "32",
    "32",
    "--no-progress",
]


def cli(*args, cwd=None):
    return guidedrl_cli(*args, cwd=cwd, timeout=300)


def test_help_is_generated_from_docstrings():
    out = _helps()["train"]  # what `guidedrl train --help` prints
    for flag in (
        "--algo",
        "--env",
        "--steps",
        "--seed",
        "--out",
        "--history",
        "--batch-size",
        "--start-steps",
        "--update-after",
        "--eval-every",
        "--eval-episodes",
        "--tune-alpha",
        "--policy-delay",
        "--target-noise",
    ):
        assert flag in out
    assert "Minibatch size of each gradient step" in out
    assert "{sac,td3,guided-sac,asym-sac,distilled-sac,recurrent-sac,recurrent-td3}" in out


def run_main(capsys, *args):
    """``guidedrl ARGS`` in this process (the console script calls the same main; a
    subprocess would spend most of the test importing JAX)."""
    code = main(list(args))
    captured = capsys.readouterr()
    return subprocess.CompletedProcess(args, code, captured.out, captured.err)


def renders() -> bool:
    """Whether MuJoCo can render offscreen here (MUJOCO_GL, egl by the conftest)."""
    from guidedrl.envs import make

    try:
        env = make("guidedrl/POMDP-InvertedDoublePendulum-v4", render_mode="rgb_array")
        env.reset(seed=0)
        return env.render().shape[-1] == 3
    except Exception:  # no OpenGL library for the backend
        return False


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_train_eval_plot_smoke(tmp_path, algo, capsys):
    run = tmp_path / "run"
    r = run_main(
        capsys,
        "train",
        "--algo",
        algo,
        "--env",
        "guidedrl/POMDP-InvertedDoublePendulum-v4",
        "--history",
        "2",
        "--seed",
        "3",
        "--out",
        str(run),
        *TINY,
    )
    assert r.returncode == 0, r.stderr
    config = json.loads((run / "config.json").read_text())
    assert config["algo"] == algo and config["history"] == 2 and config["guidedrl_version"]
    assert config["versions"]["mujoco"] == version("mujoco")  # what decides its numbers
    assert config["versions"]["jax"] == version("jax")
    assert config["cpu"] == cpu() and config["cpu"]["isa"]  # XLA compiles for its ISA
    assert config["hidden_sizes"] == [32, 32]
    rows = list(csv.DictReader(open(run / "progress.csv")))
    assert [int(r["step"]) for r in rows] == [300, 600]
    for col in (
        "step",
        "eval_return_mean",
        "eval_return_std",
        "eval_return_min",
        "eval_return_max",
        "train_return_mean",
        "steps_per_second",
        "peak_rss_mib",
        "critic_loss",
        "actor_loss",
    ):
        assert col in rows[0]
    assert 100 < float(rows[-1]["peak_rss_mib"]) < 4096  # a process with JAX and MuJoCo
    if algo == "sac":
        assert float(rows[-1]["alpha"]) == pytest.approx(0.2)
    assert (run / "policy.safetensors").is_file()
    assert any((run / "tb").iterdir())
    r = run_main(capsys, "eval", str(run), "--episodes", "2")
    assert r.returncode == 0, r.stderr
    assert "mean return" in r.stdout and "reset seeds 12345-12346" in r.stdout
    # why the number differs from the curve's last point: other episodes
    last = f"{float(rows[-1]['eval_return_mean']):.2f}"
    assert f"progress.csv's last evaluation (step 600: {last} ± " in r.stdout
    assert "ran other episodes" in r.stdout
    r = run_main(capsys, "plot", str(run), "--out", str(tmp_path / "c.png"))
    assert r.returncode == 0 and (tmp_path / "c.png").stat().st_size > 1000
    if algo == "sac" and renders():  # what the policy does: one episode as a GIF
        gif = tmp_path / "v.gif"
        r = run_main(capsys, "video", str(run), "--out", str(gif), "--steps", "6", "--size",
                     "64x48", "--seed", "1")  # fmt: skip
        assert r.returncode == 0, r.stderr
        from PIL import Image

        with Image.open(gif) as im:
            assert im.size == (64, 48) and im.n_frames >= 2  # the reset's frame and more
        assert re.search(r"frames written to .* over [1-6] steps", r.stdout)  # at most 6


def test_existing_run_needs_overwrite(tmp_path, capsys):
    run = tmp_path / "run"
    args = [
        "train",
        "--env",
        "Pendulum-v1",
        "--out",
        str(run),
        *TINY,
        "--steps",
        "300",
        "--no-tensorboard",
    ]
    assert main(args) == 0
    before = (run / "progress.csv").read_text()
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already exists" in err[0] and "--overwrite" in err[0]
    assert (run / "progress.csv").read_text() == before  # untouched
    assert main([*args, "--overwrite"]) == 0


def test_eval_refuses_a_foreign_policy_file(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "policy.safetensors").write_bytes(b"\x80\x04not a safetensors file")
    r = cli("eval", str(run))
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "policy.safetensors" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def _helps():
    from guidedrl.cli import build_parser

    parser = build_parser()
    (sub,) = (a for a in parser._actions if a.dest == "command")
    return {"guidedrl": parser.format_help()} | {
        name: p.format_help() for name, p in sub.choices.items()
    }


def test_help_texts_are_plain_whole_sentences():
    from guidedrl.cli import build_parser

    helps = _helps()
    assert set(helps) == {"guidedrl", "train", "eval", "video", "plot", "study", "report"} | {
        "eval-driving",
        "drive-video",
        "export",
    }
    for name, text in helps.items():
        assert "``" not in text, name  # no raw reStructuredText
        assert "(default: None)" not in text, name
    parser = build_parser()
    (sub,) = (a for a in parser._actions if a.dest == "command")
    for p in [parser, *sub.choices.values()]:
        assert p.description and p.description.rstrip().endswith("."), p.prog  # not cut off


def test_flags_without_a_fixed_default_say_what_it_is():
    from guidedrl.config.reflect import flags

    unset = [f for f in flags().values() if f.default is None]
    assert {f.name for f in unset} >= {"history", "guide_prob", "gamma", "episodes"}
    for f in unset:
        assert "default" in f.help.lower(), f.name
    text = _helps()["train"]
    assert "default 0 for sac/td3, 4 for" in text and "(default 0.5)" in text


def test_env_help_names_every_kind_of_id():
    from guidedrl.envs import DRIVING_IDS, LAYOUTS, MEMORY_ID

    text = " ".join(_helps()["train"].split())  # argparse wraps lines
    for env_id in (*DRIVING_IDS, MEMORY_ID):
        assert env_id in text
    assert "guidedrl/POMDP-<task>-v4|v5" in text and all(t in text for t in LAYOUTS)


def test_train_says_how_long_it_takes_and_the_bar_ends_full(small, capsys, monkeypatch):
    from guidedrl.training import loop, train

    monkeypatch.setattr(loop, "MEASURE_SECONDS", 0.0)  # estimate at the second learning tick
    train(small(progress=True))
    err = capsys.readouterr().err
    first = err.splitlines()[0]
    assert first.startswith(
        "guidedrl: training sac on guidedrl/POMDP-Hopper-v4 for 300 steps; the time left "
        "follows once this machine's rate is measured"
    )
    assert "reference machine" not in err  # no promise from another machine's speed
    # 300 steps, learning from 100: measured from step 200 to 300 is the last tick, where
    # nothing is left to estimate; 500 steps say it once, from this machine's rate
    assert "steps/s here" not in err
    train(small(steps=500, eval_every=500, progress=True, overwrite=True))
    said = [ln for ln in capsys.readouterr().err.split("\n") if "steps/s here" in ln]
    assert len(said) == 1 and "over the first 100 learning steps" in said[0], said
    assert said[0].rstrip().endswith("left")
    assert "300/300" in err and "200/300" not in err.split("\r")[-1]

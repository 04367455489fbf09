"""The driving test phase from the CLI: eval-driving and drive-video, built-ins and runs."""

import csv
import subprocess
import sys

import pytest

from guidedrl.cli import main


def test_eval_driving_builtin_writes_csv_and_markdown(tmp_path, capsys):
    out = tmp_path / "ttc"
    assert (
        main(["eval-driving", "--policy", "ttc-brake", "--scenarios", "60", "--out", str(out)]) == 0
    )
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert len(rows) == 1 and float(rows[0]["crash_pct"]) < 20
    assert "crash %" in (out / "summary.md").read_text()
    assert len(list(csv.DictReader(open(out / "episodes.csv")))) == 60
    assert "ttc-brake" in capsys.readouterr().out


@pytest.mark.parametrize(
    "builtin,table", [("keep-clear", "keep-clear"), ("cautious-keep-clear", "cautious keep-clear")]
)
def test_keep_clear_builtins_are_the_result_tables_references(tmp_path, builtin, table):
    """The CLI's controllers are made for the id's action map, as driving_results.py's are."""
    from guidedrl.envs.driving import evaluate_driving, fixed_scenarios
    from guidedrl.envs.driving.config import V2_CONFIG
    from guidedrl.envs.driving.policies import reference_policies

    env = "guidedrl/PedestrianCrossing-PO-v2"
    args = ["eval-driving", "--policy", builtin, "--env", env, "--scenarios", "40"]
    assert main([*args, "--out", str(tmp_path)]) == 0
    (row,) = csv.DictReader(open(tmp_path / "summary.csv"))
    scenarios = fixed_scenarios(40, 0)
    _, want = evaluate_driving(reference_policies(V2_CONFIG)[table], scenarios, env_id=env)
    assert float(row["success_pct"]) == pytest.approx(want["success_pct"])
    assert float(row["mean_time_to_goal_s"]) == pytest.approx(want["mean_time_to_goal_s"], abs=0.01)


def test_eval_driving_runs_the_collision_course_suite_and_a_users_file(
    tmp_path, capsys, monkeypatch
):
    out = tmp_path / "cc"
    args = ["eval-driving", "--policy", "constant-speed", "--env", "guidedrl/PedestrianCrossing-v2"]
    assert main([*args, "--suite", "collision-course", "--out", str(out)]) == 0
    (row,) = csv.DictReader(open(out / "summary.csv"))
    assert float(row["crash_pct"]) == 100.0  # every one is a collision course at held speed
    assert "126 collision-course scenarios" in capsys.readouterr().out
    mine = tmp_path / "mine.json"
    mine.write_text('[{"ego_speed_kmh": 30, "distance_m": 20, "pedestrian_behaviour": "stop"}]')
    assert main([*args, "--scenario-file", str(mine), "--out", str(tmp_path / "m")]) == 0
    assert len(list(csv.DictReader(open(tmp_path / "m" / "episodes.csv")))) == 1
    # Without --out, each set of scenarios has a folder of its own: none overwrites another.
    monkeypatch.chdir(tmp_path)
    for extra in (["--scenarios", "5"], ["--suite", "collision-course"], ["--scenario-file", mine]):
        assert main([*args, *map(str, extra)]) == 0
    made = sorted(p.name for p in (tmp_path / "driving-eval").iterdir())
    assert made == ["constant-speed", "constant-speed-collision-course", "constant-speed-mine"]


@pytest.mark.parametrize(
    "env", ["guidedrl/PedestrianCrossing-PO-v0", "guidedrl/PedestrianCrossing-PO-v1"]
)
def test_trained_run_evaluates_and_records_a_gif(tmp_path, small, env, capsys):
    """A run is replayed on the id it was trained on (v1: 0.2 s decisions, 15 inputs)."""
    from guidedrl.training import train

    run = train(small(algo="guided-sac", env=env, steps=400, eval_every=400, checkpoint_every=0))
    assert (
        main(
            [
                "eval-driving",
                "--policy",
                str(run),
                "--scenarios",
                "20",
                "--out",
                str(tmp_path / "ev"),
            ]
        )
        == 0
    )
    assert f"on {env};" in capsys.readouterr().out
    other = env.replace("-v0", "-vX").replace("-v1", "-v0").replace("-vX", "-v1")
    assert main(["eval-driving", "--policy", str(run), "--env", other]) == 2
    assert "another version" in capsys.readouterr().err
    gif = tmp_path / "ep.gif"
    assert main(["drive-video", "--policy", str(run), "--out", str(gif), "--scenario", "5"]) == 0
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


@pytest.mark.parametrize(
    "args,named",
    [
        (["eval-driving", "--policy", "brake-maybe"], "brake-maybe"),
        (["eval-driving", "--policy", "ttc-brake", "--scenarios", "0"], "--scenarios"),
        (["drive-video", "--policy", "ttc-brake", "--out", "x.mp4"], "x.mp4"),
        (
            ["drive-video", "--policy", "ttc-brake", "--out", "x.gif", "--scenario", "1000"],
            "--scenario",
        ),
        (["eval-driving", "--policy", "ttc-brake", "--scenario-file", "no.json"], "no.json"),
        (["eval-driving", "--policy", "ttc-brake", "--scenario-file", "BAD"], "ego_speed_kmh"),
        (["eval-driving", "--policy", "ttc-brake", "--seed", "-1"], "--seed"),
        (["drive-video", "--policy", "ttc-brake", "--out", "x.gif", "--seed", "-3"], "--seed"),
        (
            [
                "eval-driving",
                "--policy",
                "ttc-brake",
                "--suite",
                "collision-course",
                "--scenarios",
                "9",
            ],
            "--scenarios 9",
        ),
        (
            [
                "eval-driving",
                "--policy",
                "ttc-brake",
                "--suite",
                "collision-course",
                "--scenario-file",
                "BAD",
            ],
            "not both",
        ),
        (
            [
                "eval-driving",
                "--policy",
                "ttc-brake",
                "--observability",
                "full",
                "--env",
                "guidedrl/PedestrianCrossing-PO-v2",
            ],
            "partially observable",
        ),
    ],
)
def test_bad_driving_cli_input(args, named, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('[{"ego_speed_kmh": 600}]')
    args = [str(bad) if a == "BAD" else a for a in args]
    r = subprocess.run(
        [sys.executable, "-m", "guidedrl", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and named in r.stderr


def test_drive_video_replays_the_episode_eval_driving_counts(tmp_path, capsys):
    """Same scenario, same sensor noise: the GIF of scenario 7 is the 8th episode of the
    fixed test set, frame for step and to the centimetre of its closest approach."""
    from pathlib import Path

    from guidedrl import driving_policy
    from guidedrl.cli import driving
    from guidedrl.cli.driving import ending
    from guidedrl.driving_policy import load_driving_policy
    from guidedrl.envs.driving import evaluate_driving, fixed_scenarios

    assert driving.load_driving_policy is load_driving_policy  # still importable from the CLI
    assert driving.BUILTIN is driving_policy.BUILTIN

    root = Path(__file__).resolve().parent.parent
    run = root / "results/driving/v2/study/guidedrl-PedestrianCrossing-PO-v2-partial/sac/seed0"
    gif = tmp_path / "s7.gif"
    assert main(["drive-video", "--policy", str(run), "--out", str(gif), "--scenario", "7"]) == 0
    printed = capsys.readouterr().out
    _, actor, env_id = load_driving_policy(str(run))
    episodes, _ = evaluate_driving(actor, fixed_scenarios(8, 0), env_id=env_id, seed=0)
    seventh = episodes[7]
    assert f"{seventh.steps + 1} frames written" in printed
    assert f"closest approach {seventh.min_distance_m:.2f} m" in printed
    assert ending({"reached_goal": True, "min_distance": 4.0}) == (
        "success, closest approach 4.00 m"
    )
    crash = {"collision": True, "impact_speed_kmh": 23.14, "min_distance": 0.0}
    assert ending(crash) == "crash at 23.1 km/h, closest approach 0.00 m"


def test_eval_driving_counts_by_behaviour_and_contrasts_with_safe_policies(tmp_path, capsys):
    """The pilot's diagnostics (once scripts): endings by the pedestrian's behaviour, and
    the scenarios where POLICY crashes and no safe policy does, with drive-video's line."""
    out = tmp_path / "cs"
    args = ["eval-driving", "--policy", "constant-speed", "--scenarios", "80", "--out", str(out),
            "--by-behaviour", "--contrast-safe", "keep-clear", "--show", "ttc-brake"]  # fmt: skip
    assert main(args) == 0
    text = capsys.readouterr().out
    rows = list(csv.DictReader(open(out / "by_behaviour.csv")))
    assert sum(int(r["episodes"]) for r in rows) == 80
    episodes = list(csv.DictReader(open(out / "episodes.csv")))
    crashes = sum(e["collision"] == "True" for e in episodes)
    assert sum(int(r["crashes"]) for r in rows) == crashes > 0
    listed = (out / "contrast.csv").read_text().splitlines()[1:]
    assert 0 < len(listed) <= crashes and f"{len(listed)} of 80 scenarios" in text
    assert "guidedrl drive-video --policy constant-speed --seed 0 --scenario" in text
    # on another scenario seed (a pilot's validation set) the line names it
    assert main([*args[:5], "--seed", "1", *args[5:]]) == 0
    assert (
        "guidedrl drive-video --policy constant-speed --seed 1 --scenario"
        in capsys.readouterr().out
    )

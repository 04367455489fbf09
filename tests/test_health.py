"""Run health: the three findings read from progress.csv, at their thresholds, and where
the report shows them."""

import csv
import json
import re
from pathlib import Path

import pytest

from guidedrl.experiments import health
from guidedrl.experiments.health import DIVERGENCE_FACTOR, critic_loss_growth, findings
from guidedrl.experiments.report import make_report
from guidedrl.experiments.runs import read_run

ROOT = Path(__file__).resolve().parents[1]


def write_run(run_dir: Path, returns, critic_loss=None, seed=0) -> Path:
    """A finished sac run on Hopper PO with these evaluation means (and critic losses,
    '' where a row logged none)."""
    run_dir.mkdir(parents=True)
    steps = [1000 * (i + 1) for i in range(len(returns))]
    cfg = {"algo": "sac", "env": "guidedrl/POMDP-Hopper-v4", "steps": steps[-1], "seed": seed}
    (run_dir / "config.json").write_text(json.dumps(cfg))
    with open(run_dir / "progress.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "eval_return_mean"] + ["critic_loss"] * (critic_loss is not None))
        for i, (t, r) in enumerate(zip(steps, returns, strict=True)):
            w.writerow([t, r] + ([critic_loss[i]] if critic_loss is not None else []))
    return run_dir


def kinds(run_dir: Path) -> list[str]:
    return [f.kind for f in findings(read_run(run_dir))]


def test_a_learning_run_with_a_steady_critic_has_no_finding(tmp_path):
    run = write_run(tmp_path / "r", [1, 5, 3, 9], [2.0, 1.0, 3.0, 250.0])
    assert kinds(run) == []


@pytest.mark.parametrize(
    ("last", "diverged"),
    [(DIVERGENCE_FACTOR * 0.5 * 0.999, False), (DIVERGENCE_FACTOR * 0.5, True)],
)
def test_critic_diverged_at_its_factor_of_the_smallest_early_loss(tmp_path, last, diverged):
    # the smallest of the first three logged losses (0.5, at the second row) is the base;
    # an unlogged row ('') is skipped, not read as zero
    run = write_run(tmp_path / "r", [1, 2, 3, 4, 5], [4.0, "", 0.5, 2.0, last])
    assert kinds(run) == (["critic-diverged"] if diverged else [])
    if diverged:
        (f,) = findings(read_run(run))
        assert "0.5 at step 3,000" in f.text and "(10,000×)" in f.text


def test_a_run_without_critic_losses_or_with_too_few_is_not_judged_by_them(tmp_path):
    assert kinds(write_run(tmp_path / "a", [1, 2, 3])) == []
    assert kinds(write_run(tmp_path / "b", [1, 2, 3], [1.0, 2.0, 1e9])) == []  # 3 logged


@pytest.mark.parametrize(
    ("returns", "flagged"),
    [
        ([5, 5, 4, 5], True),  # ties with the first do not count as better
        ([5, 1, 2, 5.001], False),  # the last one beat it
        ([-7.9, -8.5, -9.0], True),
        ([5, 9], False),  # two evaluations: too few to say
    ],
)
def test_never_improved_means_no_later_evaluation_beat_the_first(tmp_path, returns, flagged):
    assert kinds(write_run(tmp_path / "r", returns)) == (["never-improved"] if flagged else [])


@pytest.mark.parametrize(
    ("returns", "random_return", "flagged"),
    [
        ([1, 5, 3, 9], 18.0, True),  # Hopper PO's random policy: 18.0
        ([1, 5, 3, 18], 18.0, True),  # level with random is no better than it
        ([1, 5, 3, 18.01], 18.0, False),
        ([-7.9, -8.5, -7.5, -8.3], 6.7, True),  # TD3's Walker2d seed 0 at 100k, in short
        ([1, 5, 3, 9], None, False),  # no random return given: not judged
        ([1, 2], 18.0, False),  # two evaluations: too few to say
    ],
)
def test_below_random_means_no_evaluation_beat_a_random_policy(
    tmp_path, returns, random_return, flagged
):
    run = read_run(write_run(tmp_path / "r", returns))
    found = [f for f in findings(run, random_return) if f.kind == "below-random"]
    assert bool(found) == flagged
    if flagged:
        assert found[0].text.endswith(f"mean return on the task ({random_return:.1f})")


def test_the_report_lists_each_finding_and_warns_of_it(tmp_path):
    out = tmp_path / "study" / "Hopper-partial" / "sac"
    write_run(out / "seed0", [20, 50, 30, 90], [1.0, 1.0, 1.0, 2.0], seed=0)
    write_run(out / "seed1", [60, 50, 40, 50], [1.0, 1.0, 1.0, 1e5], seed=1)  # two findings
    write_run(out / "seed2", [1, 5, 3, 9], [1.0, 1.0, 1.0, 2.0], seed=2)  # below random's 18
    warnings: list[str] = []
    table, *_ = make_report([tmp_path / "study"], tmp_path / "report", warn=warnings.append)
    text = table.read_text()
    assert "## Run health (2 of 3 complete runs with a finding)" in text
    assert text.count("seed1`: **") == 2 and text.count("seed2`: **below-random**") == 1
    assert "seed0`: **" not in text
    assert "*below-random* — no evaluation scored above a uniform-random policy's" in text
    health = [w for w in warnings if w.startswith("run health:")]
    assert [w.split(": ")[2] for w in health] == [
        "critic-diverged",
        "never-improved",
        "below-random",
    ]


def test_the_section_defines_only_the_findings_it_lists(tmp_path):
    out = tmp_path / "study" / "Hopper-partial" / "sac"
    write_run(out / "seed0", [60, 50, 40, 50])  # never-improved alone
    table, *_ = make_report([tmp_path / "study"], tmp_path / "report")
    text = table.read_text()
    assert "*never-improved* — " in text
    assert "*critic-diverged*" not in text and "*below-random*" not in text


def test_a_report_without_findings_has_no_health_section(tmp_path):
    write_run(tmp_path / "study" / "Hopper-partial" / "sac" / "seed0", [20, 50, 30, 90])
    table, *_ = make_report([tmp_path / "study"], tmp_path / "report")
    assert "Run health" not in table.read_text()


def test_the_committed_td3_walker_run_that_never_learned_is_found_and_no_1m_run_else():
    """results/pomdp-1m's TD3 Walker2d seed 0 (critic loss 5.2 → 5.9 million, actions at
    ±1): the finding that motivated the check; the 1M runs that learned have none."""
    root = ROOT / "results" / "pomdp-1m"
    flagged = {
        str(run.relative_to(root)): kinds(run)
        for run in sorted(root.glob("*/*/seed*"))
        if (run / "progress.csv").is_file()
    }
    assert flagged.pop("Walker2d-partial/td3/seed0") == ["critic-diverged"]
    assert flagged and all(k == [] for k in flagged.values()), flagged


def test_the_committed_runs_below_random_are_td3_runs_that_fell_from_the_start():
    """With the random returns the 100k report cached: TD3's Walker2d seed 0 (100k and
    1M: it falls over backwards every episode) and its Hopper seed 4 (5.9 at every
    evaluation) are below random; no run of another algorithm is."""
    from guidedrl.experiments.report.normalisation import cached_random_returns

    randoms = cached_random_returns(ROOT / "results" / "pomdp" / "report" / "random_returns.json")
    below = set()
    for root in ("pomdp", "pomdp-1m"):
        for run in sorted((ROOT / "results" / root).glob("*/*/seed*")):
            if (run / "progress.csv").is_file():
                env = json.loads((run / "config.json").read_text())["env"]
                if "below-random" in [f.kind for f in findings(read_run(run), randoms.get(env))]:
                    below.add(f"{root}/{run.relative_to(ROOT / 'results' / root)}")
    assert {
        "pomdp/Walker2d-partial/td3/seed0",
        "pomdp/Hopper-partial/td3/seed4",
        "pomdp-1m/Walker2d-partial/td3/seed0",
    } <= below
    assert all("/td3/" in run for run in below), below


def test_a_study_says_the_findings_of_each_run_it_finishes(tmp_path):
    from guidedrl.config import TrainConfig
    from guidedrl.experiments.runner import _Monitor
    from guidedrl.experiments.status import DONE, FINISHED

    sick = write_run(tmp_path / "sick", [5, 1, 2, 3], [1.0, 1.0, 1.0, 1e5])
    well = write_run(tmp_path / "well", [1, 5, 3, 9], [1.0, 1.0, 1.0, 2.0])
    gone = tmp_path / "gone"  # trained on a cluster node: nothing here to read
    cfgs = [TrainConfig(env="Pendulum-v1", steps=4000, out=str(p)) for p in (sick, well, gone)]
    lines: list[str] = []
    monitor = _Monitor(cfgs, lines.append, progress=False, slots=1)
    for cfg in cfgs:
        monitor.finished(cfg, DONE, [])
    monitor.finished(cfgs[0], FINISHED, [])  # a run finished before: not judged again
    health = [line for line in lines if "run health:" in line]
    assert [line.split(": ")[2] for line in health] == ["critic-diverged", "never-improved"]
    assert all(str(sick) in line for line in health)


def test_a_study_says_which_runs_it_finishes_are_no_better_than_random(tmp_path):
    """The study rolls out the task's random policy itself (Pendulum's: about -1154), so
    its line says *below-random* where the report would, and nothing where the random
    policy cannot run (an id that is not registered)."""
    from guidedrl.config import TrainConfig
    from guidedrl.experiments.runner import _Monitor
    from guidedrl.experiments.status import DONE

    flailing = write_run(tmp_path / "flailing", [-1900, -1800, -1700, -1600])
    learning = write_run(tmp_path / "learning", [-1900, -1500, -900, -200])
    cfgs = [TrainConfig(env="Pendulum-v1", steps=4000, out=str(p)) for p in (flailing, learning)]
    lines: list[str] = []
    monitor = _Monitor(cfgs, lines.append, progress=False, slots=1)
    for cfg in cfgs:
        monitor.finished(cfg, DONE, [])
    health = [line for line in lines if "run health:" in line]
    assert len(health) == 1 and str(flailing) in health[0]
    assert (
        "below-random: its best evaluation (-1600.0, step 4,000) is no better than a "
        "uniform-random policy's mean return on the task (-1154.4)" in health[0]
    )

    from guidedrl.experiments.runner import _random_return

    assert _random_return("NoSuchTask-v0") is None


def test_the_driving_report_lists_the_findings_of_its_rows_runs(tmp_path):
    from guidedrl.experiments.report.driving import Row, health_lines

    sick = write_run(tmp_path / "sick", [5, 1, 2, 3])
    well = write_run(tmp_path / "well", [1, 5, 3, 9])
    env = "guidedrl/PedestrianCrossing-PO-v2"
    lines = health_lines([Row("sac-partial", "partial", env, runs=[sick, well])])
    assert lines[1] == "## Run health (1 of 2 complete runs with a finding)"
    assert [line for line in lines if line.startswith("- ")] == [
        f"- `{sick}`: **never-improved**: no evaluation after the first (step 1,000: 5.0) "
        "scored higher; the best of the 3 later ones 3.0"
    ]
    assert health_lines([Row("sac-partial", "partial", env, runs=[well])]) == []


def test_the_quoted_margin_holds_over_every_committed_run():
    """docs/studies.md's "over the committed runs with a critic loss — N on <date> — the
    healthy ones grow at most X ×": at least N committed runs log a critic loss, and no
    run below the divergence factor grows more than X (a new run that does makes the
    sentence, and the module's docstring, stale), with the factor ≥ 30 × X."""
    text = " ".join((ROOT / "docs" / "studies.md").read_text().split())
    quoted = re.search(
        r"over the committed runs with a critic loss — (\d+) on [\d-]+ — the healthy ones "
        r"grow at most (\d+) ×",
        text,
    )
    assert quoted, "docs/studies.md no longer quotes the healthy runs' growth"
    count, most = int(quoted.group(1)), int(quoted.group(2))
    assert f"({count} on" in " ".join(health.__doc__.split()) and f"most {most}×" in " ".join(
        health.__doc__.split()
    )
    growths = []
    for progress in sorted((ROOT / "results").glob("**/progress.csv")):
        if {"tb", "driving-eval", "checkpoints"} & set(progress.parts):
            continue
        growth = critic_loss_growth(read_run(progress.parent))
        if growth is not None:
            growths.append(growth)
    healthy = [g for g in growths if g < DIVERGENCE_FACTOR]
    assert len(growths) >= count
    assert round(max(healthy)) == most
    assert DIVERGENCE_FACTOR >= 30 * most

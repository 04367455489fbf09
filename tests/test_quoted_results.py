"""The numbers the README and the results' READMEs quote are the committed reports' and
runs' own: a run retrained or added that moves one fails here until the prose follows.

Each check reads a sentence by its fixed words, so a sentence reworded without its
numbers fails loudly (its pattern is not found) rather than passing unchecked."""

import csv
import re
from pathlib import Path

import numpy as np
import pytest

from guidedrl.experiments.runs import read_run

ROOT = Path(__file__).resolve().parents[1]
TASKS = ("HalfCheetah", "Hopper", "InvertedDoublePendulum", "Walker2d", "Swimmer")


def flat(text: str) -> str:
    """Markdown's wrapped lines as one line each paragraph, minus signs and dashes as
    ASCII hyphens."""
    return re.sub(r"\s+", " ", text).replace("−", "-").replace("–", "-")


def number(text: str) -> float:
    """A number as the prose prints it: a minus sign, thousands commas."""
    return float(text.replace("−", "-").replace(",", ""))


def mujoco_rows(algorithm: str) -> dict[str, dict[str, str]]:
    """``results/pomdp/report/table.csv``'s partially observable rows of one algorithm,
    by task."""
    with open(ROOT / "results/pomdp/report/table.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["observability"] == "partial"]
    return {r["task"]: r for r in rows if r["algorithm"] == algorithm}


def found(pattern: str, text: str) -> re.Match:
    match = re.search(pattern, text)
    assert match, f"the sentence {pattern!r} is gone: update this test with the prose"
    return match


README = flat((ROOT / "README.md").read_text())


def test_the_readme_quotes_guided_sacs_gain_on_each_task_as_the_report_has_it():
    sentence = found(r"guided SAC wins (.*?) and loses (.*?); by final-return IQM", README)
    quoted = dict(re.findall(r"(\w+) \(([+-]\d+) %\)", sentence[1] + " " + sentence[2]))
    rows = mujoco_rows("guided-sac")
    assert sorted(quoted) == sorted(TASKS)
    assert {t: int(v) for t, v in quoted.items()} == {
        t: round(float(rows[t]["gain_pct"])) for t in TASKS
    }
    assert all(int(quoted[t]) > 0 for t in re.findall(r"(\w+) \(", sentence[1]))
    assert all(int(quoted[t]) < 0 for t in re.findall(r"(\w+) \(", sentence[2]))


@pytest.mark.parametrize(
    ("algorithm", "pattern"),
    [
        (
            "guided-sac",
            r"it reaches ([\d.]+), ([\d.]+), ([\d.]+) and ([\d.]+) of the best on "
            r"HalfCheetah, Hopper, InvertedDoublePendulum and Walker2d, and ([\d.]+) on "
            r"Swimmer",
        ),
        (
            "guided-tgrl",
            r"TGRL's final-return IQM is ([\d.]+), ([\d.]+), ([\d.]+), ([\d.]+) and "
            r"([\d.]+) of the best baseline's \(HalfCheetah, Hopper, "
            r"InvertedDoublePendulum, Walker2d, Swimmer\)",
        ),
    ],
)
def test_the_readme_quotes_each_final_return_iqm_ratio_as_the_report_has_it(algorithm, pattern):
    quoted = found(pattern, README).groups()
    rows = mujoco_rows(algorithm)
    # to as many decimals as the prose gives (0.945 where 0.95 would pass for the target)
    assert [float(v) for v in quoted] == [
        round(float(rows[t]["iqm_ratio"]), len(v.split(".")[1]))
        for v, t in zip(quoted, TASKS, strict=True)
    ]


def evaluations(study: Path) -> dict[tuple[str, str, int], list[tuple[int, float]]]:
    """Each run's evaluations, (step, mean return), by (task, row, seed)."""
    runs = {}
    for progress in sorted(study.glob("*-partial/*/seed*/progress.csv")):
        run = read_run(progress.parent)
        kept = ~np.isnan(run.returns)
        task = progress.parent.parent.parent.name.removesuffix("-partial")
        key = (task, progress.parent.parent.name, int(progress.parent.name[4:]))
        runs[key] = list(zip(run.steps[kept].tolist(), run.returns[kept].tolist(), strict=True))
    return runs


ONE_M = ROOT / "results" / "pomdp-1m"


def test_the_1m_readmes_table_is_its_runs_and_counts_them():
    """results/pomdp-1m/README.md's "The runs": a row a finished run, its final
    return, best evaluation with its step and return at 100k from the run's progress.csv."""
    text = (ONE_M / "README.md").read_text()
    runs = evaluations(ONE_M)
    done = {k: v for k, v in runs.items() if v and v[-1][0] == 1_000_000}
    total = int(found(r"## The runs: (\d+) of 21", text)[1])
    rows = re.findall(
        r"^\| (\w+) PO \| ([\w-]+) \| (\d) \| (−?[\d.]+) \| (−?[\d.]+) \(([\d,]+)\) \| "
        r"(−?[\d.]+) \|",
        text,
        flags=re.M,
    )
    assert total == len(rows) == len(done)
    for task, row, seed, final, best, best_step, at_100k in rows:
        evals = done[task, row, int(seed)]
        step, value = max(evals, key=lambda e: e[1])
        assert number(final) == round(evals[-1][1], 1), (task, row, seed)
        assert (number(best), number(best_step)) == (round(value, 1), step)
        assert number(at_100k) == round(dict(evals)[100_000], 1), (task, row, seed)


def test_the_readmes_1m_numbers_are_final_returns_of_committed_1m_runs():
    bullet = found(r"\*\*At the original budget, 1M steps\*\*(.*?)(?= ## |$)", README)[1]
    finals = {round(e[-1][1]) for e in evaluations(ONE_M).values() if e}
    quoted = {int(v) for v in re.findall(r"(?<![\w.,])(-?\d{3,5})(?![\w.,%])", bullet)}
    assert quoted and quoted <= finals, sorted(quoted - finals)


def test_results_readme_counts_the_runs_of_the_100k_study():
    text = flat((ROOT / "results" / "README.md").read_text())
    quoted = int(found(r"Swimmer: (\d+) runs \(growing", text)[1])
    study = ROOT / "results" / "pomdp"
    assert quoted == len(list(study.glob("*/*/seed*/progress.csv")))


def driving_pooled() -> dict[str, tuple[float, ...]]:
    """``results/driving/v2/table.md``'s pooled rows: crash % with its Wilson interval and
    success %, by row name."""
    text = (ROOT / "results/driving/v2/table.md").read_text()
    rows = re.findall(
        r"^\| ([\w-]+) \| \d \| [\d,]+ \| \d+ \| ([\d.]+) \(([\d.]+)–([\d.]+)\) \| \d+ \| "
        r"([\d.]+) \(",
        text,
        flags=re.M,
    )
    return {name: tuple(float(v) for v in values) for name, *values in rows}


@pytest.mark.parametrize(
    ("row", "pattern", "quotes"),
    [
        (
            "guided-sac-partial",
            r"least safe learner\*\*: ([\d.]+) % crashes pooled over 3,000 episodes "
            r"\(95 % Wilson ([\d.]+)-([\d.]+)\)",
            "crash interval",
        ),
        ("sac-partial", r"issue 44: ([\d.]+) %, ([\d.]+)-([\d.]+) over 5,000", "crash interval"),
        (
            "sac-h4-partial",
            r"SAC with a 4-step history, 5 seeds: ([\d.]+) %, ([\d.]+)-([\d.]+)\)",
            "crash interval",
        ),
        (
            "guided-tgrl-partial",
            r"seeds 1-3: \*\*([\d.]+) % crashes pooled \(([\d.]+)-([\d.]+)\)\*\*, half the "
            r"published setting's and still above SAC's, success ([\d.]+) %",
            "crash interval success",
        ),
        (
            "guided-no-imitation-partial",
            r"`--imitation none`, seeds 1-3: ([\d.]+) % \(([\d.]+)-([\d.]+)\)",
            "crash interval",
        ),
        (
            "guided-tgrl-full",
            r"fully observable it meets its target \(([\d.]+) % pooled, success ([\d.]+) %\)",
            "crash success",
        ),
    ],
)
def test_the_readme_quotes_the_driving_reports_pooled_crash_rates(row, pattern, quotes):
    quoted = [float(v) for v in found(pattern, README).groups()]
    crash, low, high, success = driving_pooled()[row]
    expected = {
        "crash interval": [crash, low, high],
        "crash interval success": [crash, low, high, success],
        "crash success": [crash, success],
    }[quotes]
    assert quoted == expected


def test_the_studies_guides_summary_table_is_the_reports():
    """docs/studies.md's "What the committed study shows": each task's best baseline (its
    name, maximum average return ± std), guided SAC's and the Δ, as the report has them."""
    text = (ROOT / "docs" / "studies.md").read_text().replace("−", "-")
    rows = re.findall(
        r"^\| (\w+) \| ([\w-]+) ([\d.]+) ± ([\d.]+) \| ([\d.]+) ± ([\d.]+) \| "
        r"\*\*([+-][\d.]+) %\*\* \|",
        text,
        flags=re.M,
    )
    assert [r[0] for r in rows] == list(TASKS)
    guided = mujoco_rows("guided-sac")
    for task, best, b_mean, b_std, g_mean, g_std, gain in rows:
        baseline = mujoco_rows(best)[task]
        assert guided[task]["best_baseline"] == best, task
        assert [float(b_mean), float(b_std), float(g_mean), float(g_std), float(gain)] == [
            round(float(baseline["max_avg_mean"]), 1),
            round(float(baseline["max_avg_std"]), 1),
            round(float(guided[task]["max_avg_mean"]), 1),
            round(float(guided[task]["max_avg_std"]), 1),
            round(float(guided[task]["gain_pct"]), 1),
        ], task

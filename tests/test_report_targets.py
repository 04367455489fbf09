"""The report's state-as-target comparison (issue 44, item 5): each belief-head or
distilled-student row beside its own base, by hand-made runs with exact expected
numbers; which rows are privileged; and ``--baselines``, which brings in another
study's non-privileged rows only."""

import json
from pathlib import Path

import numpy as np
import pytest
from test_report import read_table, write_run

from guidedrl.config import SACConfig
from guidedrl.errors import GuidedRLError
from guidedrl.experiments.report import make_report
from guidedrl.experiments.report.cells import run_role
from guidedrl.experiments.report.driving import METRICS, SPEEDS
from guidedrl.experiments.report.statistics import (
    iqm_difference_ci,
    probability_of_improvement,
)

SUMMARY_KEYS = [k for k, _ in METRICS]
SPEED_KEYS = [k for k, _ in SPEEDS]
HOPPER, WALKER = "guidedrl/POMDP-Hopper-v4", "guidedrl/POMDP-Walker2d-v4"
BELIEF = {"sac": SACConfig(belief_weight=1.0)}


def test_the_difference_of_two_iqms_has_a_bootstrap_interval_by_hand():
    """Two runs a side: a resample's IQM is the mean of its two draws, so the row's is
    10, 10.5 or 11 (probabilities 1/4, 1/2, 1/4) and the base's 0, 0.5 or 1. The
    difference is 9 with probability 1/16 = 6.25 % and 11 as often, both beyond the 2.5 %
    tails: the interval is [9, 11] exactly."""
    assert iqm_difference_ci([10.0, 11.0], [0.0, 1.0]) == (10.0, 9.0, 11.0)
    assert iqm_difference_ci([3.0, 3.0, 3.0], [1.0, 1.0]) == (2.0, 2.0, 2.0)
    point, lo, hi = iqm_difference_ci([4.0], [1.0, 2.0])  # one run: no interval
    assert point == pytest.approx(2.5) and np.isnan(lo) and np.isnan(hi)


def test_a_run_that_reads_the_state_in_any_way_is_not_a_baseline():
    assert run_role({"algo": "sac", "sac": {"belief_weight": 0.0}}) == "baseline"
    assert run_role({"algo": "td3"}) == "baseline"  # an older config: no sac section
    assert run_role({"algo": "sac", "sac": {"belief_weight": 1.0}}) == "privileged"
    assert run_role({"algo": "sac", "policy_input": "state"}) == "privileged"  # a teacher
    assert run_role({"algo": "asym-sac"}) == "privileged"
    assert run_role({"algo": "guided-sac"}) == "guided"


def _study(out, env, task, rows):
    for name, (algo, history, full, finals) in rows.items():
        for seed, final in enumerate(finals):
            run = out / f"{task}-partial" / name / f"seed{seed}"
            write_run(run, env, algo, seed, [0, final], history=history, full=full)


def test_each_belief_row_stands_beside_its_own_base_with_its_effect_and_interval(tmp_path):
    """Hopper: belief-asym (finals 4-7, IQM 5.5) beside asym-sac (1-4, IQM 2.5) — not
    beside sac-belief, which has a head too, nor sac, whose algorithm differs; the best
    non-privileged row is sac (IQM 3.0: sac-belief reads the state, so it is not one).
    P(row > base) = 15.5 / 16 (4 ties with 4, every other pair above). Walker2d as well,
    so the over-tasks line exists; a belief row whose base is not here is named."""
    out = tmp_path / "s"
    hopper = {
        "asym-sac": ("asym-sac", 4, {}, [1, 2, 3, 4]),
        "belief-asym": ("asym-sac", 4, BELIEF, [4, 5, 6, 7]),
        "sac": ("sac", 0, {}, [2, 3, 3, 4]),
        "sac-belief": ("sac", 0, BELIEF, [9, 9, 9, 9]),
        "sac-h4-belief": ("sac", 4, BELIEF, [1, 1, 1, 1]),  # no sac at H = 4 here
    }
    _study(out, HOPPER, "Hopper", hopper)
    walker = {k: hopper[k] for k in ("asym-sac", "belief-asym", "sac")}
    _study(out, WALKER, "Walker2d", walker)
    make_report([out], tmp_path / "rep")
    md = (tmp_path / "rep" / "table.md").read_text()
    assert "## The state as a learning target, beside its own base" in md
    rows = [line for line in md.splitlines() if line.startswith("| Hopper | partial | 200 |")]
    rows = sorted(rows, key=lambda line: "sac-belief" in line)  # shown in the table's order
    base, arm = np.array([1.0, 2, 3, 4]), np.array([4.0, 5, 6, 7])
    d = iqm_difference_ci(arm, base)
    p = probability_of_improvement([arm], [base])
    assert p[0] == 15.5 / 16
    assert rows[0].startswith(
        "| Hopper | partial | 200 | belief-asym | asym-sac | 4 / 4 | 0.2.0 | 5.50 ["
    )
    assert (
        f"| {d[0]:.2f} [{d[1]:.2f}, {d[2]:.2f}] | {p[0]:.2f} [{p[1]:.2f}, {p[2]:.2f}] |"
        in (rows[0])
    )
    assert rows[0].endswith("| sac | 3.00 | 1.83 | overlap |")  # [4, 7] and [2, 4]
    assert rows[1].startswith("| Hopper | partial | 200 | sac-belief | sac | 4 / 4 | 0.2.0 | ")
    assert rows[1].endswith("| sac | 3.00 | 3.00 | above |")
    assert len(rows) == 2  # sac-h4-belief has no base: listed below, not compared
    assert "- Hopper (v4) partial sac-h4-belief at 200 steps" in md
    over = probability_of_improvement([arm, arm], [base, base])
    line = f"P(belief-asym > asym-sac) = {over[0]:.2f} [{over[1]:.2f}, {over[2]:.2f}]"
    assert f"- Over the 2 partial tasks at 200 steps: {line}" in md
    assert "P(sac-belief" not in md  # not on Walker2d: no over-tasks line
    table = read_table(tmp_path / "rep" / "table.csv")
    assert table[("partial", "sac-belief")]["role"] == "privileged"
    assert table[("partial", "sac")]["role"] == "baseline"


def test_a_report_without_belief_rows_has_no_such_section(tmp_path):
    out = tmp_path / "s"
    _study(out, HOPPER, "Hopper", {"sac": ("sac", 0, {}, [1, 2]), "td3": ("td3", 0, {}, [2, 3])})
    make_report([out], tmp_path / "rep")
    assert "learning target" not in (tmp_path / "rep" / "table.md").read_text()


def test_baselines_bring_another_studys_non_privileged_rows_only(tmp_path, capsys):
    """The result set's asym-sac (seeds 0-1) and the older study's asym-sac of the same
    seeds would be one cell with each seed twice; ``--baselines`` reads the older
    study's sac and td3 and leaves its asym-sac and guided-sac out, saying so."""
    from guidedrl.cli import main

    new, old = tmp_path / "result", tmp_path / "pomdp"
    _study(
        new, HOPPER, "Hopper",
        {"asym-sac": ("asym-sac", 4, {}, [1, 2]), "belief": ("asym-sac", 4, BELIEF, [3, 4])},
    )  # fmt: skip
    _study(
        old, HOPPER, "Hopper",
        {
            "asym-sac": ("asym-sac", 4, {}, [5, 6]),
            "guided-sac": ("guided-sac", 4, {}, [7, 8]),
            "sac": ("sac", 0, {}, [2, 2]),
            "td3": ("td3", 0, {}, [1, 1]),
        },
    )  # fmt: skip
    for study in (new, old):
        (study / "status.json").write_text(json.dumps({"runs": {}}))
    with pytest.raises(GuidedRLError, match="seed 0 twice"):
        make_report([new, old], tmp_path / "mixed")
    assert main(["report", str(new), "--baselines", str(old), "--out", str(tmp_path / "r")]) == 0
    said = capsys.readouterr().out
    assert "left out" in said and "4 runs that read the state" in said
    rows = read_table(tmp_path / "r" / "table.csv")
    assert set(rows) == {("partial", n) for n in ("asym-sac", "belief", "sac", "td3")}
    assert rows[("partial", "asym-sac")]["final_mean"] == "1.5"  # the result set's own
    md = (tmp_path / "r" / "table.md").read_text()
    assert "| Hopper | partial | 200 | belief | asym-sac | 2 / 2 |" in md
    assert "4 runs that read the state (named with `--baselines`" in md
    # a base whose runs another release trained says so: not a comparison on equal footing
    cfg = new / "Hopper-partial" / "asym-sac" / "seed1" / "config.json"
    cfg.write_text(json.dumps({**json.loads(cfg.read_text()), "guidedrl_version": "0.5.0"}))
    make_report([new], tmp_path / "r2", baselines=[old])
    md = (tmp_path / "r2" / "table.md").read_text()
    assert "| belief | asym-sac | 2 / 2 | 0.2.0 x2 / 0.2.0 x1, 0.5.0 x1 |" in md

    with pytest.raises(GuidedRLError, match="overlaps a reported DIR"):
        make_report([tmp_path], tmp_path / "x", baselines=[old])


def tiny(out, seeds: str, rows: str) -> str:
    return (
        'env = { "guidedrl/PedestrianCrossing-PO-v2" = "partial" }\n'
        f'budget = 300\nseeds = {seeds}\nout = "{out}"\n' + rows
    )


def finished_runs(study_file, crashes: dict[str, list[float]]) -> None:
    """The study's runs as finished run directories whose driving evaluations are cached
    (``driving-eval/``) with the given crash % per seed, the same on each scenario set:
    a report of them trains and evaluates nothing."""
    from guidedrl.experiments.study_file import load_study

    study = load_study(study_file)
    study.out.mkdir(parents=True)
    (study.out / study_file.name).write_text(study_file.read_text())  # as a study keeps it
    for run in study.runs:
        d = Path(run.config.run_dir)
        (d / "driving-eval").mkdir(parents=True)
        (d / "config.json").write_text(json.dumps(run.config.to_dict()))
        (d / "policy.safetensors").write_bytes(b"")  # what marks a run finished
        (d / "progress.csv").write_text(
            "step,episodes,eval_return_mean,time_elapsed\n100,5,1.0,60.0\n300,10,2.0,120.0\n"
        )
        crash = crashes.get(run.algorithm, [0.0])[run.config.seed]
        for suite, n, seed in (("summary", 5, 0), ("collision-course", 126, 0)):
            summary = {k: 0.0 for k in SUMMARY_KEYS} | {"crash_pct": crash}
            summary["success_pct"] = 100.0 - crash
            cache = {"scenarios": n, "seed": seed, "summary": summary}
            (d / "driving-eval" / f"{suite}.json").write_text(json.dumps(cache))
        speeds = {"scenarios": 5, "seed": 0, "speeds": dict.fromkeys(SPEED_KEYS, 20.0)}
        (d / "driving-eval" / "hidden-speeds.json").write_text(json.dumps(speeds))


def test_a_driving_design_stands_beside_its_own_base_and_other_studies_baselines(tmp_path, capsys):
    """Driving: the result set's belief row (crashes 0 and 20 % on seeds 0-1) beside its
    own asym-sac (40 and 60 %): Δ = 10 − 50 = −40 points; a resample's mean is 0, 10 or
    20 (probabilities 1/4, 1/2, 1/4) against 40, 50 or 60, so Δ is −60 or −20 with
    probability 1/16 each, beyond the 2.5 % tails: the interval is [−60, −20] exactly.
    Beside them the non-privileged sac of another study's output, whose asym-sac (the
    same name, privileged, and trained for another budget) is left out, from the rows
    and from the header's budget."""
    from guidedrl.cli import main
    from guidedrl.envs.driving import fixed_scenarios
    from guidedrl.experiments.report.driving import study_rows, target_section

    result, base = tmp_path / "result", tmp_path / "base"
    (tmp_path / "result.toml").write_text(
        tiny(
            result,
            "2",
            '[algorithms.asym-sac]\nalgo = "asym-sac"\n'
            '[algorithms.belief]\nalgo = "asym-sac"\nbelief-weight = 1.0\n',
        )
    )
    (tmp_path / "base.toml").write_text(
        tiny(
            base,
            "1",
            '[algorithms.sac]\nalgo = "sac"\n'
            '[algorithms.asym-sac]\nalgo = "asym-sac"\nepisodes = 200\n',
        )
    )
    finished_runs(tmp_path / "result.toml", {"belief": [0.0, 20.0], "asym-sac": [40.0, 60.0]})
    finished_runs(tmp_path / "base.toml", {})
    rows, _ = study_rows(result, baselines=[base])
    assert [(r.name, len(r.runs)) for r in rows] == [
        ("asym-sac-partial", 2), ("belief-partial", 2), ("sac-partial", 1)
    ]  # fmt: skip
    lines = target_section(rows, fixed_scenarios(5, 0))
    assert lines[0] == "## The state as a learning target, beside its own base"
    assert [x for x in lines if x.startswith("| belief")] == [
        "| belief-partial | asym-sac-partial | test (5) | 2 / 2 | 10.00 | 50.00 | "
        "-40.00 (-60.00 to -20.00) | 90.00 | 50.00 |",
        "| belief-partial | asym-sac-partial | collision course (126) | 2 / 2 | 10.00 | "
        "50.00 | -40.00 (-60.00 to -20.00) | 90.00 | 50.00 |",
    ]
    report = tmp_path / "report"
    args = ["report", "--driving", str(result), "--baselines", str(base), "--out", str(report)]
    assert main([*args, "--scenarios", "5"]) == 0
    text = (report / "table.md").read_text()
    assert f"Beside them, the non-privileged rows of `{base}`" in text
    # the header's budget counts the runs the rows hold: not the base's left-out asym-sac
    assert "Training: 10,000 episodes per run" in text
    assert "| sac-partial | partial | 1 |" in text
    assert "| belief-partial | asym-sac-partial | test (5) | 2 / 2 | 10.00 |" in text
    capsys.readouterr()
    # one output holding both study files: the two asym-sac rows clash, as before
    (result / "base.toml").write_text((base / "base.toml").read_text())
    with pytest.raises(GuidedRLError, match=r"algorithm 'asym-sac' \(partial\) is also in"):
        study_rows(result)

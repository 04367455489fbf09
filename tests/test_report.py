"""The report: exact statistics of hand-written runs, grouping, Δ, reference numbers."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from guidedrl.config import GuidedSACConfig, SACConfig
from guidedrl.envs.ids import parse_id
from guidedrl.errors import GuidedRLError
from guidedrl.experiments.report import default_out, iqm_ci, make_report


def write_run(
    run_dir: Path, env, algo, seed, returns, steps=None, budget=None, history=None, full=None
):
    """A run directory with the given evaluation means. Its config.json has the keys the
    report groups by, or, with ``full`` (a dict of TrainConfig fields, possibly empty),
    the whole resolved config as train() writes it."""
    steps = steps or [100 * (i + 1) for i in range(len(returns))]
    run_dir.mkdir(parents=True)
    if history is None:
        history = 4 if algo == "guided-sac" else 0
    cfg = {"algo": algo, "env": env, "steps": budget or steps[-1], "seed": seed}
    cfg["history"] = history
    if full is not None:
        from guidedrl.config import TrainConfig

        cfg = {"guidedrl_version": "0.2.0", **TrainConfig(**cfg, **full).to_dict()}
    (run_dir / "config.json").write_text(json.dumps(cfg))
    with open(run_dir / "progress.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "episodes", "eval_return_mean", "steps_per_second"])
        for i, (t, r) in enumerate(zip(steps, returns, strict=True)):
            w.writerow([t, i, repr(float(r)), 123.0])


# eval means of four sac seeds: max-average returns 5, 4, 6, 7; final returns 3, 4, 2, 7
SAC = {0: [1, 5, 3], 1: [2, 4, 4], 2: [0, 6, 2], 3: [7, 1, 7]}
GUIDED = {0: [8, 8, 8], 1: [2, 9, 7], 2: [3, 7, 7], 3: [8, 1, 8]}  # max-avg 8, 9, 7, 8
TD3 = {0: [1, 2, 2], 1: [4, 3, 3]}  # max-avg 2, 4


@pytest.fixture
def study_dir(tmp_path):
    out = tmp_path / "study"
    pomdp = "guidedrl/POMDP-Hopper-v4"
    for algo, runs in (("sac", SAC), ("guided-sac", GUIDED), ("td3", TD3)):
        for seed, returns in runs.items():
            write_run(out / "Hopper-partial" / algo / f"seed{seed}", pomdp, algo, seed, returns)
    write_run(out / "Hopper-full" / "sac" / "seed0", "Hopper-v4", "sac", 0, [10, 30, 20])
    # interrupted: 200 of 300 steps; left out and listed
    write_run(out / "Hopper-partial" / "sac" / "seed9", pomdp, "sac", 9, [50, 60], budget=300)
    return out


def read_table(path: Path) -> dict[tuple[str, str], dict]:
    with open(path, newline="") as f:
        return {(r["observability"], r["algorithm"]): r for r in csv.DictReader(f)}


def test_report_numbers_are_exact(study_dir, tmp_path):
    paths = make_report([study_dir], tmp_path / "report")
    names = [p.relative_to(tmp_path / "report").as_posix() for p in paths]
    assert names == [
        "table.md",
        "table.csv",
        "figures.md",
        "headline.png",  # guided SAC against sac and td3
        "aggregate.png",
        "aggregate.csv",
        "curves.png",  # 3 rows a panel: every row fits one figure
        "random_returns.json",  # the random policy's Hopper return, rolled out once
    ]
    rows = read_table(tmp_path / "report" / "table.csv")
    assert set(rows) == {("partial", "sac"), ("partial", "td3"), ("partial", "guided-sac")} | {
        ("full", "sac")
    }

    sac = rows[("partial", "sac")]
    assert (sac["task"], sac["version"], sac["budget"], sac["seeds"]) == (
        "Hopper",
        "v4",
        "300",
        "4",
    )
    assert sac["seed_list"] == "0 1 2 3"  # seed9 is incomplete
    assert float(sac["max_avg_mean"]) == pytest.approx(5.5)
    assert float(sac["max_avg_std"]) == pytest.approx(np.sqrt(5 / 4))  # ddof = 0
    assert float(sac["final_mean"]) == pytest.approx(4.0)
    assert float(sac["final_std"]) == pytest.approx(np.sqrt(14 / 4))
    # finals 2, 3, 4, 7: the middle half is 3, 4 (the mean, 4.0, is pulled up by the 7)
    assert float(sac["iqm_final"]) == pytest.approx(3.5)
    lo, hi = float(sac["iqm_final_ci_low"]), float(sac["iqm_final_ci_high"])
    assert 2 <= lo < 3.5 < hi <= 7

    guided = rows[("partial", "guided-sac")]
    assert float(guided["max_avg_mean"]) == pytest.approx(8.0)
    assert guided["best_baseline"] == "sac"  # sac's 5.5 beats td3's 3.0
    assert float(guided["gain_pct"]) == pytest.approx((8.0 - 5.5) / 5.5 * 100)
    assert float(guided["iqm_final"]) == pytest.approx(7.5)  # finals 7, 7, 8, 8
    assert rows[("partial", "td3")]["gain_pct"] == ""

    full = rows[("full", "sac")]
    assert float(full["max_avg_mean"]) == 30.0 and float(full["final_mean"]) == 20.0
    assert full["iqm_final_ci_low"] == "" and full["seeds"] == "1"  # no CI from one seed
    assert all(r["reference_mean"] == "" for r in rows.values())  # 300 steps, not 1M

    md = (tmp_path / "report" / "table.md").read_text()
    assert "| Hopper (v4) | partial | sac | 300 | 4 | 5.50 ± 1.12 | 4.00 ± 1.87 | 3.50 [" in md
    assert "+45.5% vs sac" in md
    assert "not shown" in md and "original (" not in md
    assert "seed9`: 200 of 300 steps" in md
    for png in ("curves.png", "headline.png", "aggregate.png"):
        assert (tmp_path / "report" / png).read_bytes()[:4] == b"\x89PNG"
    assert "`headline.png`, `aggregate.png`, `curves.png`" in md


def test_reference_numbers_only_for_the_original_protocol(tmp_path):
    """The original's numbers stand only beside cells of its protocol: -v4, 1M steps,
    10 seeds, its history and every other setting at the spec's (default) value."""
    pomdp, steps = "guidedrl/POMDP-Hopper-v4", [500_000, 1_000_000]
    root = tmp_path / "r"

    def cell(name, algo, seeds=10, env=pomdp, task="Hopper-partial", **kw):
        for seed in range(seeds):
            write_run(root / task / name / f"seed{seed}", env, algo, seed,
                      [1000, 1400 + seed], steps, **kw)  # fmt: skip

    cell("sac", "sac", full={})
    cell("td3", "td3", seeds=2, full={})  # 2 of the original's 10 seeds
    cell("sac-h4", "sac", history=4, full={})  # the original's sac had no history
    cell("sac-small", "sac", full={"hidden_sizes": (64,)})
    cell("guided-no-imitation", "guided-sac", full={"guided": GuidedSACConfig(imitation="none")})
    cell("guided-sac", "guided-sac")  # a fixture's config.json: most keys missing
    cell("sac", "sac", env="guidedrl/POMDP-Swimmer-v5", task="Swimmer-partial", full={})
    for config in (root / "Hopper-partial" / "sac").glob("seed*/config.json"):
        older = json.loads(config.read_text())  # as a run written before 0.6 saved it
        del older["sac"]["belief_weight"], older["distill"]
        config.write_text(json.dumps(older))
    make_report([root], tmp_path / "rep")
    rows = {
        (r["task"], r["algorithm"]): r for r in csv.DictReader(open(tmp_path / "rep/table.csv"))
    }
    assert float(rows[("Hopper", "sac")]["reference_mean"]) == 1444.73
    assert float(rows[("Hopper", "sac")]["reference_std"]) == 21.0
    for off in ("td3", "sac-h4", "sac-small", "guided-no-imitation", "guided-sac"):
        assert rows[("Hopper", off)]["reference_mean"] == "", off
    assert rows[("Swimmer", "sac")]["reference_mean"] == ""
    md = (tmp_path / "rep" / "table.md").read_text()
    assert "original (−v2, 1M steps)" in md and "| 1444.73 ± 21.00 |" in md
    assert "-v5` tasks change dynamics" in md
    # every cell left without the original's numbers says why
    assert "Hopper (v4) partial td3 at 1,000,000 steps: 2 seeds (the original: 10)" in md
    assert "sac-h4 at 1,000,000 steps: history 4 (the original: 0)" in md
    assert "sac-small at 1,000,000 steps: hidden_sizes [64] (the original: [256, 256])" in md
    assert "guided-no-imitation at 1,000,000 steps: guided.imitation none (the original: mse)" in md
    assert "partial guided-sac at 1,000,000 steps: config.json has no " in md
    assert "Swimmer (v5) partial sac at 1,000,000 steps: task version v5" in md
    # a cell off the protocol in the number of seeds alone stands beside the original's
    assert "| Hopper | partial | td3 | 2 / 10 | 1400.50 ± 0.50 | 1586.35 ± 460.00 |" in md
    assert "| Hopper | partial | sac-h4 |" not in md


def test_report_says_how_many_runs_it_read_from_where(study_dir, tmp_path):
    (study_dir / "status.json").write_text("{}")  # what a study leaves in its output
    write_run(tmp_path / "loose" / "a", "Pendulum-v1", "td3", 0, [-900, -300])
    write_run(tmp_path / "loose" / "b", "Pendulum-v1", "td3", 1, [-700, -500])
    logged, warned = [], []
    make_report(
        [study_dir, tmp_path / "loose"], tmp_path / "rep", log=logged.append, warn=warned.append
    )
    assert logged[0] == "read 14 runs from 2 places:"
    assert logged[1].endswith("loose (directory): 2 runs; version v1; budget 200 steps")
    assert logged[2].endswith(
        "study (study): 12 runs, 1 not finished; version v4; budget 300 steps"
    )
    assert [w for w in warned if not w.startswith("run health:")] == [
        "runs of 2 places are reported together; a cell pools runs of several places only "
        "when their configurations agree"
    ]
    md = (tmp_path / "rep" / "table.md").read_text()
    assert "## Where the runs came from" in md and "loose (directory): 2 runs" in md
    assert "**Warning:** runs of 2 places" in md


def test_a_study_inside_the_reported_study_is_left_out_unless_named(study_dir, tmp_path):
    (study_dir / "status.json").write_text("{}")
    pilot = study_dir / "pilots" / "alpha"  # a pilot study kept beside the runs it decided
    (pilot / "status.json").parent.mkdir(parents=True)
    (pilot / "status.json").write_text("{}")
    write_run(pilot / "Hopper-partial" / "sac-alpha-1" / "seed0", "guidedrl/POMDP-Hopper-v4",
              "sac-alpha-1", 0, [1, 2, 3], budget=300)  # fmt: skip
    logged = []
    make_report([study_dir], tmp_path / "rep", log=logged.append)
    assert logged[0] == "read 12 runs from 1 place:"
    assert logged[-1].endswith(
        "pilots/alpha: 1 run of a study inside the study reported (name it to report it too)"
    )
    rows = read_table(tmp_path / "rep" / "table.csv")
    assert ("partial", "sac-alpha-1") not in rows and ("partial", "sac") in rows
    logged = []
    make_report([study_dir, pilot], tmp_path / "rep2", log=logged.append)
    assert logged[0] == "read 13 runs from 2 places:"
    assert ("partial", "sac-alpha-1") in read_table(tmp_path / "rep2" / "table.csv")
    make_report([pilot], tmp_path / "rep3")  # on its own, as its README's command does


def test_guided_sac_is_also_compared_with_the_sac_row_of_its_own_temperature(tmp_path):
    pomdp, cell = "guidedrl/POMDP-Hopper-v4", tmp_path / "s" / "Hopper-partial"
    half = {"tune_alpha_from": "start-steps", "target_entropy_scale": 0.5}
    rows = {  # algorithm: (algo, history, sac section, max-avg returns of seeds 0 and 1)
        "sac": ("sac", 0, {}, (9, 9)),  # fixed α = 0.2: the best baseline
        "sac-tuned-alpha": ("sac", 0, {"tune_alpha": True}, (4, 6)),
        "sac-h4-tuned-alpha": ("sac", 4, {"tune_alpha": True}, (2, 2)),
        "sac-target-half": ("sac", 0, {"tune_alpha": True, **half}, (8, 8)),
        "guided-sac": ("guided-sac", 4, {}, (6, 6)),
        "guided-target-half": ("guided-sac", 4, half, (6, 6)),
        "guided-alpha-1": ("guided-sac", 4, {"alpha": 1.0}, (7, 7)),
    }
    for name, (algo, history, sac, returns) in rows.items():
        for seed, r in enumerate(returns):
            write_run(cell / name / f"seed{seed}", pomdp, algo, seed, [0, r], history=history,
                      full={"sac": SACConfig(**sac)})  # fmt: skip
    (tmp_path / "s" / "status.json").write_text("{}")
    make_report([tmp_path / "s"], tmp_path / "rep")
    table = read_table(tmp_path / "rep" / "table.csv")
    g = table[("partial", "guided-sac")]
    assert (g["best_baseline"], float(g["gain_pct"])) == ("sac", pytest.approx(-100 / 3))
    # tuned from 0.2 toward -dim(A) from update-after: the best of H = 0 (5) and H = 4 (2)
    assert g["same_temperature_baseline"] == "sac-tuned-alpha"
    assert float(g["same_temperature_gain_pct"]) == pytest.approx(20.0)
    h = table[("partial", "guided-target-half")]
    assert h["same_temperature_baseline"] == "sac-target-half"
    assert float(h["same_temperature_gain_pct"]) == pytest.approx(-25.0)
    a = table[("partial", "guided-alpha-1")]  # no sac row starts from α = 1
    assert a["same_temperature_baseline"] == "" and a["same_temperature_gain_pct"] == ""
    md = (tmp_path / "rep" / "table.md").read_text()
    assert (
        "| Hopper | partial | 200 | guided-sac | tuned from α 0.2 (lr 0.001) toward −dim(A), "
        "from update-after | 6.00 | sac-tuned-alpha | 5.00 | +20.0% |"
    ) in md
    assert "toward −0.5·dim(A), from start-steps | 6.00 | sac-target-half | 8.00 | -25.0% |" in md
    assert "guided-alpha-1 | tuned" not in md


def test_report_refuses_to_pool_runs_of_different_studies(tmp_path):
    pomdp = "guidedrl/POMDP-Hopper-v4"
    for study, hidden in (("a", (256, 256)), ("b", (16,))):
        for seed in (0, 1):
            write_run(tmp_path / study / "Hopper-partial" / "sac" / f"seed{seed}", pomdp, "sac",
                      seed, [1, 2], full={"hidden_sizes": hidden})  # fmt: skip
    with pytest.raises(GuidedRLError, match="would pool runs of different configurations") as e:
        make_report([tmp_path / "a", tmp_path / "b"], tmp_path / "rep")
    assert "hidden_sizes [256, 256]" in str(e.value) and "[16]" in str(e.value)
    # the same configuration twice: a repeated seed is not a second seed
    write_run(tmp_path / "c" / "Hopper-partial" / "sac" / "seed0", pomdp, "sac", 0, [1, 2],
              full={"hidden_sizes": (16,)})  # fmt: skip
    with pytest.raises(GuidedRLError, match="has seed 0 twice"):
        make_report([tmp_path / "b", tmp_path / "c"], tmp_path / "rep")
    assert not (tmp_path / "rep").exists()
    make_report([tmp_path / "a"], tmp_path / "rep")  # each on its own is fine


def test_report_warns_when_task_versions_mix(tmp_path):
    write_run(tmp_path / "r" / "Hopper-partial" / "sac" / "seed0", "guidedrl/POMDP-Hopper-v4",
              "sac", 0, [1, 2])  # fmt: skip
    write_run(tmp_path / "s" / "Hopper-partial" / "sac" / "seed0", "guidedrl/POMDP-Hopper-v5",
              "sac", 0, [3, 4])  # fmt: skip
    warned = []
    make_report([tmp_path / "r", tmp_path / "s"], tmp_path / "rep", warn=warned.append)
    assert any(w.startswith("Hopper has runs of versions v4, v5") for w in warned), warned
    rows = list(csv.DictReader(open(tmp_path / "rep" / "table.csv")))
    assert sorted(r["version"] for r in rows) == ["v4", "v5"]  # separate rows


def test_default_report_directory_is_never_inside_a_searched_one(study_dir, tmp_path, monkeypatch):
    from guidedrl.cli import main

    monkeypatch.chdir(tmp_path)
    assert default_out([study_dir]) == Path("report-study")
    assert default_out([study_dir, tmp_path / "x"]) == Path("report")
    assert main(["report", str(study_dir)]) == 0
    assert (tmp_path / "report-study" / "table.md").is_file()
    assert not (study_dir / "report").exists()
    monkeypatch.chdir(study_dir)
    with pytest.raises(GuidedRLError, match="would be inside .*pass --out"):
        default_out([study_dir])
    with pytest.raises(GuidedRLError, match="pass --out"):
        default_out([tmp_path])  # ./report-<name> lands inside tmp_path too
    assert main(["report", str(study_dir), "--out", "report"]) == 0  # asked: allowed
    assert (study_dir / "report" / "table.md").is_file()


def test_runs_outside_a_study_layout_are_labelled_by_algo_and_history(tmp_path):
    write_run(tmp_path / "loose" / "a", "Pendulum-v1", "td3", 0, [-900, -300])
    write_run(tmp_path / "loose" / "b", "Pendulum-v1", "td3", 1, [-700, -500])
    # files of a run (checkpoints, tb) that look like a run are not a second run
    write_run(tmp_path / "loose" / "b" / "checkpoints", "Pendulum-v1", "td3", 1, [0, 0])
    make_report([tmp_path / "loose" / "a", tmp_path / "loose"], tmp_path / "rep")  # overlap
    (row,) = csv.DictReader(open(tmp_path / "rep" / "table.csv"))
    row_key = (row["task"], row["observability"], row["algorithm"])
    assert row_key == ("Pendulum", "custom", "td3 H=0")
    assert row["seeds"] == "2" and float(row["max_avg_mean"]) == -400.0


def test_iqm_ci_is_a_bootstrap_of_the_interquartile_mean():
    assert iqm_ci([np.array([5.0, 5.0, 5.0, 5.0])]) == (5.0, 5.0, 5.0)
    point, lo, hi = iqm_ci([np.arange(10.0)])
    assert point == pytest.approx(4.5) and lo < 4.5 < hi
    assert iqm_ci([np.arange(10.0)]) == (point, lo, hi)  # fixed resampling seed


def test_parse_id():
    assert parse_id("guidedrl/POMDP-Walker2d-v5") == ("Walker2d", "partial", "v5")
    assert parse_id("Walker2d-v4") == ("Walker2d", "full", "v4")
    # not one of guidedrl's tasks: not guessed from the name (a study says what it is)
    assert parse_id("Pendulum-v1") == ("Pendulum", "custom", "v1")
    assert parse_id("mymod:acme/Arm-PO-v2") == ("acme/Arm-PO", "custom", "v2")
    assert parse_id("mymod:guidedrl/POMDP-Hopper-v4") == ("Hopper", "partial", "v4")
    assert parse_id("guidedrl/PedestrianCrossing-PO-v0") == ("PedestrianCrossing", "partial", "v0")
    assert parse_id("guidedrl/PedestrianCrossing-v0") == ("PedestrianCrossing", "full", "v0")


def test_report_errors_and_cli(tmp_path, capsys, study_dir):
    from guidedrl.cli import main

    (tmp_path / "empty").mkdir()
    with pytest.raises(GuidedRLError, match="no run directories"):
        make_report([tmp_path / "empty"], tmp_path / "x")
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert capsys.readouterr().err.startswith("guidedrl report: error: not a directory")
    assert main(["report", str(study_dir), "--out", str(tmp_path / "rep")]) == 0
    assert "table.md" in capsys.readouterr().out


def test_a_baseline_of_fewer_seeds_is_not_the_best_while_one_has_enough(tmp_path):
    """A study filling in: sac-h4 has one lucky seed (9) against sac's five (5 each);
    guided SAC (five seeds) is compared with sac. Once no baseline has guided SAC's
    seeds, those with the most are the candidates."""
    pomdp, cell = "guidedrl/POMDP-Hopper-v4", tmp_path / "s" / "Hopper-partial"
    rows = {"sac": ("sac", 0, [5] * 5), "sac-h4": ("sac", 4, [9]), "td3": ("td3", 0, [7, 7])}
    rows["guided-sac"] = ("guided-sac", 4, [6] * 5)
    for name, (algo, history, returns) in rows.items():
        for seed, r in enumerate(returns):
            write_run(cell / name / f"seed{seed}", pomdp, algo, seed, [0, r], history=history)
    (tmp_path / "s" / "status.json").write_text("{}")
    make_report([tmp_path / "s"], tmp_path / "rep")
    g = read_table(tmp_path / "rep" / "table.csv")[("partial", "guided-sac")]
    assert (g["best_baseline"], float(g["gain_pct"])) == ("sac", pytest.approx(20.0))

    for seed in range(5):  # sac leaves: td3's two seeds are now the most any baseline has
        (cell / "sac" / f"seed{seed}" / "progress.csv").unlink()
    make_report([tmp_path / "s"], tmp_path / "rep2")
    g = read_table(tmp_path / "rep2" / "table.csv")[("partial", "guided-sac")]
    assert g["best_baseline"] == "td3"


def test_each_guided_row_meets_the_best_non_guided_row_by_final_return_iqm(tmp_path):
    """Issue 26's comparison: the best baseline is any non-guided algorithm (here
    asymmetric SAC, which the Δ table never considers), by final-return IQM among rows
    with as many seeds; a row of fewer seeds is no candidate."""
    out, pomdp = tmp_path / "s", "guidedrl/POMDP-Hopper-v4"
    finals = {
        "sac": ("sac", [3, 4, 2, 7]),  # IQM 3.5, mean 4.0
        "asym-sac": ("asym-sac", [5, 6, 5, 6]),  # IQM 5.5: the best
        "td3": ("td3", [90, 95]),  # best of all, but 2 seeds against 4
        "guided-sac": ("guided-sac", [8, 7, 7, 8]),  # IQM 7.5
        "guided-weak": ("guided-sac", [1, 2, 3, 4]),  # IQM 2.5
    }
    for name, (algo, fs) in finals.items():
        for seed, f in enumerate(fs):
            write_run(out / "Hopper-partial" / name / f"seed{seed}", pomdp, algo, seed, [0, f])
    make_report([out], tmp_path / "rep")
    rows = read_table(tmp_path / "rep" / "table.csv")
    guided, weak = rows[("partial", "guided-sac")], rows[("partial", "guided-weak")]
    assert guided["iqm_best_baseline"] == weak["iqm_best_baseline"] == "asym-sac"
    assert float(guided["iqm_ratio"]) == pytest.approx(7.5 / 5.5)
    assert float(weak["iqm_ratio"]) == pytest.approx(2.5 / 5.5)
    assert guided["best_baseline"] == "sac"  # the Δ table's baselines are sac and td3
    assert rows[("partial", "asym-sac")]["iqm_best_baseline"] == ""

    def ci(row):
        return float(row["iqm_final_ci_low"]), float(row["iqm_final_ci_high"])

    asym = rows[("partial", "asym-sac")]
    (g_lo, _), (_, w_hi), (a_lo, a_hi) = ci(guided), ci(weak), ci(asym)
    assert guided["iqm_cis"] == ("above" if g_lo > a_hi else "overlap")
    assert weak["iqm_cis"] == ("below" if w_hi < a_lo else "overlap")
    assert {guided["iqm_cis"], weak["iqm_cis"]} == {"above", "below"}  # these seeds are apart
    md = (tmp_path / "rep" / "table.md").read_text()
    assert "## Each guided row against each task's best baseline" in md
    assert "| Hopper | partial | 200 | guided-weak | 4 | 2.50 [" in md
    assert "| asym-sac | 4 | 5.50 [" in md and "| 0.45 | below |" in md


def test_the_report_says_which_guidedrl_trained_each_cell(tmp_path):
    """Equal footing (issue 44, item 5) is checkable: table.csv's ``guidedrl_versions``
    counts each cell's runs by the guidedrl that trained them, and table.md names every
    cell whose runs more than one version trained."""
    out, pomdp = tmp_path / "s", "guidedrl/POMDP-Hopper-v4"
    for seed, version in ((0, "0.2.0"), (1, "0.2.0"), (2, "0.5.0")):
        run = out / "Hopper-partial" / "sac" / f"seed{seed}"
        write_run(run, pomdp, "sac", seed, [1, 2 + seed])
        saved = json.loads((run / "config.json").read_text())
        (run / "config.json").write_text(json.dumps({**saved, "guidedrl_version": version}))
    write_run(out / "Hopper-partial" / "td3" / "seed0", pomdp, "td3", 0, [1, 2])  # says none
    make_report([out], tmp_path / "report")
    rows = read_table(tmp_path / "report" / "table.csv")
    assert rows[("partial", "sac")]["guidedrl_versions"] == "0.2.0 x2, 0.5.0 x1"
    assert rows[("partial", "td3")]["guidedrl_versions"] == "? x1"
    md = (tmp_path / "report" / "table.md").read_text()
    assert "guidedrl (each run's `config.json`): 0.2.0: 2 runs, 0.5.0: 1 run, ?: 1 run." in md
    assert "- Hopper partial sac: 0.2.0 x2, 0.5.0 x1" in md
    assert "- Hopper partial td3" not in md  # one version (unknown): not mixed


def test_a_longer_budget_says_whether_the_ranking_at_100k_holds(tmp_path, study_dir):
    """Issue 41's third question, read off the runs: guided SAC behind SAC at 100,000
    steps (mean 2 vs 4) and ahead at the end (9 vs 5) does not hold; ahead of TD3 at
    both does. A run that has no evaluation at 100,000 exactly counts its last one
    before it; a report whose budget is 100,000 has no such section."""
    out, pomdp = tmp_path / "s", "guidedrl/POMDP-Walker2d-v4"
    steps, off_grid = [50_000, 100_000, 200_000], [60_000, 120_000, 200_000]
    runs = [
        ("sac", 0, [1, 3, 5], steps),  # sac at 100k: 4, final 5
        ("sac", 1, [2, 5, 5], steps),
        ("td3", 0, [0, 1, 1], steps),  # td3 at 100k: 1 (seed 1's 60k evaluation), final 2
        ("td3", 1, [1, 7, 3], off_grid),
        ("guided-sac", 0, [1, 2, 8], steps),  # guided at 100k: 2, final 9
        ("guided-sac", 1, [1, 2, 10], steps),
    ]
    for algo, seed, returns, at in runs:
        run = out / "Walker2d-partial" / algo / f"seed{seed}"
        write_run(run, pomdp, algo, seed, returns, steps=at)
    make_report([out], tmp_path / "rep")
    md = (tmp_path / "rep" / "table.md").read_text()
    assert "## Does the ranking at 100,000 steps hold" in md
    assert [line for line in md.splitlines() if " | 2 / 2 | " in line] == [
        "| Walker2d | partial | 200,000 | guided-sac | sac | 2 / 2 | 2.00 | 4.00 | behind | "
        "9.00 | 5.00 | ahead | no |",
        "| Walker2d | partial | 200,000 | guided-sac | td3 | 2 / 2 | 2.00 | 1.00 | ahead | "
        "9.00 | 2.00 | ahead | yes |",
    ]
    make_report([study_dir], tmp_path / "rep100")
    assert "## Does the ranking" not in (tmp_path / "rep100" / "table.md").read_text()

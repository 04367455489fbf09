"""The imitation-gap pilot's rule (results/driving/v2/pilot/RULE.md) as the script applies
it: eligibility, the order, what beats the published setting, and the TGRL arm ordered
only while no other arm meets the driving targets on validation."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
import imitation_pilot as pilot  # noqa: E402


def score(crash, success, timeout, slowdown=0.0, ret=20.0):
    summary = {"crash_pct": crash, "success_pct": success, "timeout_pct": timeout}
    summary["mean_discounted_return"] = ret
    return {"summary": summary, "speeds": {"slowdown_kmh": slowdown}}


PUBLISHED = score(1.34, 98.42, 0.24)


def test_the_order_keeps_eligible_arms_by_crashes_and_names_those_that_beat_published():
    lines = pilot.verdict(
        {
            "published": PUBLISHED,
            "gpo": score(0.76, 95.28, 3.96),  # fewest crashes, but waits: not eligible
            "a": score(1.0, 98.2, 1.0),
            "b": score(1.0, 98.6, 1.0, slowdown=3.0),  # same crashes, slows more: first
        }
    )
    assert lines[0] == "Stage-1 order (eligible arms): b, a, published"
    assert lines[1] == "Beat the published setting: b, a"


def test_tgrl_is_ordered_only_while_no_other_arm_meets_the_targets():
    # tgrl itself meets them, and so would a published setting that did: neither counts
    tgrl = score(0.5, 99.0, 0.5)
    none_met = {"published": score(0.5, 99.0, 0.4), "tgrl": tgrl, "a": score(1.0, 98.2, 1)}
    assert pilot.verdict(none_met)[0] == "Stage-1 order (eligible arms): published, tgrl, a"
    met = none_met | {"b": score(0.6, 98.5, 2.0)}  # on the targets' bounds: meets them
    lines = pilot.verdict(met)
    assert lines[0] == "Stage-1 order (eligible arms): published, b, a"
    assert any("tgrl is not ordered" in line for line in lines)
    missed = none_met | {"c": score(0.61, 98.5, 2.0)}  # just above the crash target
    assert "tgrl" in pilot.verdict(missed)[0]


def test_the_memory_arm_sets_the_history_and_the_remedy():
    cfg = pilot.configs({"gpo+history-16": pilot.ARMS["gpo+history-16"]})["gpo+history-16"]
    assert cfg.history == 16 and cfg.guided.guide_trust_region == 0.2
    assert pilot.configs({"gpo": pilot.ARMS["gpo"]})["gpo"].history == 4


def test_stage_2_bars_are_the_best_non_guided_partial_rows_at_100k(tmp_path):
    report = tmp_path / "table.csv"
    header = "task,observability,budget,algorithm,algo,iqm_final\n"
    rows = [
        "HalfCheetah,partial,100000,sac,sac,4000",
        "HalfCheetah,partial,100000,sac-tuned-alpha,sac,4200",
        "HalfCheetah,partial,100000,guided-critic-state,guided-sac,4800",  # guided: not a bar
        "HalfCheetah,full,100000,sac,sac,9000",  # fully observable: not a bar
        "HalfCheetah,partial,1000000,sac,sac,9000",  # another budget: not a bar
        "Walker2d,partial,100000,asym-sac,asym-sac,800",
        "Hopper,partial,100000,asym-sac,asym-sac,1500",  # not a stage-2 task
    ]
    report.write_text(header + "\n".join(rows) + "\n")
    best = pilot.best_baselines(report)
    assert best == {"HalfCheetah": ("sac-tuned-alpha", 4200.0), "Walker2d": ("asym-sac", 800.0)}


def test_stage_2_passes_an_arm_at_95_percent_of_the_bar_on_both_tasks_with_every_seed():
    best = {"HalfCheetah": ("sac", 1000.0), "Walker2d": ("asym-sac", 100.0)}
    finals = {
        "a": {"HalfCheetah": [950, 950, 950], "Walker2d": [95, 200, 10]},  # IQM of 3 = mean
        "b": {"HalfCheetah": [949, 949, 949], "Walker2d": [200, 200, 200]},  # just below
        "c": {"HalfCheetah": [2000, 2000], "Walker2d": [200, 200, 200]},  # a seed unfinished
    }
    lines, passed = pilot.stage2(finals, best)
    assert passed == ["a"]
    assert "| a | Walker2d | 3/3 | 95 / 200 / 10 | 101.7 | asym-sac (100.0) | 1.02 |" in lines


def test_the_gif_scenarios_are_where_some_crash_and_none_of_the_safe_runs_do():
    """scripts/contrast_scenarios.py became guidedrl eval-driving --contrast-safe, one
    crashing run a call: the union over the crashing runs is the script's list."""
    from guidedrl.envs.driving.evaluation import EpisodeOutcome, by_behaviour, contrast

    def runs(*crashed):  # a run's outcomes on 4 scenarios, crashing where marked
        return [
            EpisodeOutcome(c == "x", 20.0, False, c != "x", False, False, 9.0, 2.0, 1.0, 40)
            for c in crashed
        ]

    bad = [runs("x", "x", ".", "."), runs(".", "x", ".", "x")]
    good = [runs(".", "x", ".", "."), runs(".", ".", ".", ".")]
    union = sorted(set(contrast(bad[0], good)) | set(contrast(bad[1], good)))
    assert union == [0, 3]  # 1: a safe run crashes too; 2: nobody crashes
    scenarios = [{"pedestrian_behaviour": b} for b in ("stop", "cross", "stop", "cross")]
    rows = {r["behaviour"]: r for r in by_behaviour(scenarios, bad[1])}
    assert (rows["cross"]["crashes"], rows["stop"]["crashes"]) == (2, 0)
    assert rows["stop"]["successes"] == 2 and rows["stop"]["episodes"] == 2

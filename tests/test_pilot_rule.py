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

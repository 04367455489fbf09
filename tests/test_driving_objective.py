"""The v1 and v2 tasks' objectives rank TTC-like driving far above the ways of not driving.

Under its own discounted objective (gamma = 0.98 per decision), on 200 fixed scenarios,
the TTC brake must beat standing still, creeping, constant speed and full throttle by a
clear margin, in both observabilities, and beat the entropy stream that SAC with the
published fixed temperature collects whatever it does. v0 fails this (the issue: full
throttle above constant speed, a margin of about 2.7 over creeping), which the last test
pins so that the two versions stay different tasks. v2 also ranks keeping clear of a
crossing pedestrian above passing close (TTC brake), and, partially observable, slowing
where a pedestrian may be hidden above keeping clear only of the ones seen.
"""

import sys
from pathlib import Path

import pytest

from guidedrl.envs.driving import evaluate_driving, fixed_scenarios
from guidedrl.envs.driving.config import V0_CONFIG, V1_CONFIG, V2_CONFIG, DrivingConfig

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from driving_objective import ENTROPIES, entropy_stream, scripted_policies  # noqa: E402

NOT_DRIVING = ("stand still", "creep 5 km/h", "creep 10 km/h", "constant speed", "full throttle")
MARGIN = 10.0
"""TTC brake's discounted return must exceed every policy of NOT_DRIVING by this much
(measured on 200 scenarios: about 18 fully and 15 partially observable)."""
ENTROPY_MARGIN = 3.0
"""... and the largest entropy stream (13.6) by this much (measured: about 9 and 5.5)."""


def _returns(config: DrivingConfig, observability: str, names) -> dict[str, float]:
    scenarios = fixed_scenarios(200)
    policies = scripted_policies(config)
    return {
        name: evaluate_driving(policies[name], scenarios, observability, config=config)[1][
            "mean_discounted_return"
        ]
        for name in names
    }


@pytest.mark.parametrize("observability", ["full", "partial"])
def test_v1_objective_ranks_ttc_driving_far_above_not_driving(observability):
    r = _returns(V1_CONFIG, observability, ("ttc-brake", *NOT_DRIVING))
    ttc = r.pop("ttc-brake")
    best_other = max(r, key=r.get)
    assert ttc > r[best_other] + MARGIN, (ttc, r)
    assert ttc > entropy_stream(0.2, max(ENTROPIES)) + ENTROPY_MARGIN, (ttc, r)


@pytest.mark.parametrize("observability", ["full", "partial"])
def test_v2_objective_ranks_keeping_clear_above_passing_close(observability):
    r = _returns(
        V2_CONFIG,
        observability,
        ("keep-clear", "cautious keep-clear", "ttc-brake", "cautious-ttc", *NOT_DRIVING),
    )
    clear = max(r["keep-clear"], r["cautious keep-clear"])
    assert clear > r["ttc-brake"] + 3.0 and clear > r["cautious-ttc"] + 1.0, r
    assert clear > max(r[k] for k in NOT_DRIVING) + MARGIN, r
    assert clear > entropy_stream(0.2, max(ENTROPIES)) + ENTROPY_MARGIN, r
    if observability == "partial":  # acting on where it cannot see pays
        assert r["cautious keep-clear"] > r["keep-clear"], r


def test_v0_objective_is_the_weak_one_of_the_issue():
    r = _returns(V0_CONFIG, "full", ("ttc-brake", "constant speed", "full throttle"))
    assert r["full throttle"] > r["constant speed"]  # the issue's "partly wrong" ordering
    assert r["ttc-brake"] < entropy_stream(0.2, max(ENTROPIES))  # entropy outweighs the task

"""scripts/driving_results.py: its interval arithmetic and its refusal of bad flags."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
from driving_results import main, wilson  # noqa: E402


def test_wilson_interval_matches_the_textbook_values():
    # 4 crashes in 1,000 episodes: (0.156 %, 1.024 %), e.g. statsmodels' proportion_confint.
    lo, hi = wilson(4, 1000)
    assert (round(lo, 3), round(hi, 3)) == (0.156, 1.024)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 100.0
    lo, hi = wilson(500, 1000)
    assert lo < 50.0 < hi and hi - 50.0 == pytest.approx(50.0 - lo)


@pytest.mark.parametrize(
    "args,named",
    [
        (["--workers", "0"], "--workers"),
        (["--seeds", "0"], "--seeds"),
        (["--scenarios", "-5"], "--scenarios"),
        (["--only", "sac-partial,sac-parital"], "sac-parital"),
    ],
)
def test_bad_flags_are_refused_before_any_training(args, named, capsys):
    with pytest.raises(SystemExit) as e:
        main(args)
    assert e.value.code == 2 and named in capsys.readouterr().err


def test_hidden_speeds_tell_a_controller_that_slows_near_the_gaps_from_one_that_does_not():
    from driving_results import hidden_speeds

    from guidedrl.envs.driving import fixed_scenarios
    from guidedrl.envs.driving.env import V2_CONFIG
    from guidedrl.envs.driving.policies import reference_policies

    refs, scenarios = reference_policies(V2_CONFIG), fixed_scenarios(40, 0)
    env = "guidedrl/PedestrianCrossing-PO-v2"
    cautious = hidden_speeds(refs["cautious keep-clear"], env, scenarios)
    plain = hidden_speeds(refs["keep-clear"], env, scenarios)
    assert cautious["gap_kmh"] < 27.0 and cautious["slowdown_kmh"] > 5.0, cautious
    assert abs(plain["slowdown_kmh"]) < 2.0, plain

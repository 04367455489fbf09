"""The pedestrian-crossing evaluation: fixed scenarios, metrics, tables, reference policies."""

import csv
import math
from dataclasses import asdict

import numpy as np
import pytest

from guidedrl.envs.driving import (
    OPTION_KEYS,
    V0_CONFIG,
    PedestrianCrossingEnv,
    constant_speed,
    evaluate_driving,
    fixed_scenarios,
    summarise,
    summary_markdown,
    time_to_collision,
    ttc_brake,
    write_summary_csv,
    write_summary_markdown,
)
from guidedrl.envs.driving.evaluation import EpisodeOutcome, write_episodes_csv
from guidedrl.envs.driving.scenario import check_options


def test_fixed_scenarios_are_fixed_complete_and_follow_the_training_distribution():
    a, b = fixed_scenarios(200), fixed_scenarios(200)
    assert a == b and len(a) == 200
    assert fixed_scenarios(50) == a[:50]  # a longer list starts with the shorter one
    assert fixed_scenarios(50, seed=1) != a[:50]
    cfg = V0_CONFIG
    for s in a:
        assert set(s) == set(OPTION_KEYS)
        assert check_options(s, cfg) == s
        assert 20.0 <= s["ego_speed_kmh"] <= 50.0
        assert 0.5 <= s["pedestrian_speed_mps"] <= 4.0
        assert 10.0 <= s["distance_m"] <= 70.0
    spawns = {(s["spawn_side"], s["spawn_index"]) for s in a}
    assert len(spawns) == 10
    behaviours = [s["pedestrian_behaviour"] for s in a]
    assert 0.55 < behaviours.count("cross") / len(a) < 0.85
    assert {"hesitate", "stop", "turn_back"} <= set(behaviours)
    with pytest.raises(ValueError, match="n must be"):
        fixed_scenarios(0)


def test_summary_metrics_from_known_episodes():
    def ep(**kw):
        base = dict(
            collision=False,
            impact_speed_kmh=math.nan,
            near_pass=False,
            success=True,
            offroad=False,
            timeout=False,
            time_s=10.0,
            min_distance_m=5.0,
            episode_return=1.0,
            steps=100,
        )
        return EpisodeOutcome(**{**base, **kw})

    episodes = [
        ep(collision=True, impact_speed_kmh=30.0, success=False, time_s=3.0),
        ep(collision=True, impact_speed_kmh=20.0, success=False, time_s=2.0),
        ep(near_pass=True, time_s=12.0),
        ep(time_s=8.0),
        ep(success=False, timeout=True, time_s=40.0),
    ]
    s = summarise(episodes, "partial")
    assert s["episodes"] == 5 and s["observability"] == "partial"
    assert s["crash_pct"] == 40.0 and s["mean_impact_speed_kmh"] == 25.0
    assert s["near_pass_pct"] == 20.0 and s["success_pct"] == 40.0
    assert s["mean_time_to_goal_s"] == 10.0 and s["timeout_pct"] == 20.0
    safe = summarise([ep(), ep(success=False, timeout=True)])
    assert safe["crash_pct"] == 0.0 and math.isnan(safe["mean_impact_speed_kmh"])
    assert math.isnan(summarise([ep(success=False)])["mean_time_to_goal_s"])


@pytest.mark.parametrize("observability", ["full", "partial"])
def test_ttc_brake_crashes_less_than_constant_speed(observability):
    scenarios = fixed_scenarios(100)
    const_eps, const = evaluate_driving(constant_speed, scenarios, observability, config=V0_CONFIG)
    ttc_eps, ttc = evaluate_driving(ttc_brake(), scenarios, observability, config=V0_CONFIG)
    assert len(const_eps) == len(ttc_eps) == 100
    assert const["crash_pct"] >= 10.0
    assert ttc["crash_pct"] < 0.5 * const["crash_pct"]
    assert ttc["success_pct"] > const["success_pct"]
    # Crashes are at speed for the car that never brakes: its own initial speed.
    for e, s in zip(const_eps, scenarios, strict=True):
        if e.collision:
            assert e.impact_speed_kmh == pytest.approx(s["ego_speed_kmh"], abs=1e-6)
            assert e.min_distance_m < 1.5 and not e.near_pass and not e.success
        else:
            assert math.isnan(e.impact_speed_kmh)
            assert e.near_pass == (e.min_distance_m < 3.0)
    assert const["mean_impact_speed_kmh"] > ttc["mean_impact_speed_kmh"] or ttc["crash_pct"] == 0


def test_evaluation_is_deterministic_and_validates_its_inputs():
    scenarios = fixed_scenarios(20)
    a, sa = evaluate_driving(ttc_brake(), scenarios, "partial", config=V0_CONFIG)
    b, sb = evaluate_driving(ttc_brake(), scenarios, "partial", config=V0_CONFIG)
    np.testing.assert_equal([asdict(e) for e in a], [asdict(e) for e in b])  # NaN == NaN
    np.testing.assert_equal(sa, sb)
    # The reset seed drives only the sensor noise: without noise it changes nothing.
    f0, _ = evaluate_driving(ttc_brake(), scenarios, "full", seed=0, config=V0_CONFIG)
    f1, _ = evaluate_driving(ttc_brake(), scenarios, "full", seed=1, config=V0_CONFIG)
    np.testing.assert_equal([asdict(e) for e in f0], [asdict(e) for e in f1])
    with pytest.raises(ValueError, match="observability"):
        evaluate_driving(constant_speed, scenarios, "blurry", config=V0_CONFIG)
    with pytest.raises(ValueError, match="scenario 1: .*spawn_index"):
        evaluate_driving(
            constant_speed, [scenarios[0], {"spawn_index": 9}], "full", config=V0_CONFIG
        )


def test_a_car_that_never_moves_is_safe_but_never_succeeds():
    cfg = V0_CONFIG.replace(time_limit_s=5.0)
    stand = lambda obs: np.array([0.0, -1.0], np.float32)  # noqa: E731
    episodes, s = evaluate_driving(stand, fixed_scenarios(5), "full", config=cfg)
    assert s["crash_pct"] == 0.0 and s["success_pct"] == 0.0 and s["timeout_pct"] == 100.0
    assert all(e.steps == 50 and e.time_s == pytest.approx(5.0) for e in episodes)
    assert math.isnan(s["mean_time_to_goal_s"])


def test_csv_and_markdown_tables(tmp_path):
    scenarios = fixed_scenarios(10)
    eps, full = evaluate_driving(constant_speed, scenarios, "full", config=V0_CONFIG)
    _, part = evaluate_driving(ttc_brake(), scenarios, "partial", config=V0_CONFIG)
    part = {**part, "mean_impact_speed_kmh": math.nan}
    table = {"constant speed": full, "TTC brake": part}
    path = write_summary_csv(table, tmp_path / "out" / "summary.csv")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    assert [r["policy"] for r in rows] == ["constant speed", "TTC brake"]
    assert [r["observability"] for r in rows] == ["full", "partial"]
    assert float(rows[0]["crash_pct"]) == pytest.approx(full["crash_pct"])
    assert rows[1]["mean_impact_speed_kmh"] == "nan"
    md = summary_markdown(table)
    lines = md.strip().splitlines()
    assert len(lines) == 4 and lines[0].startswith("| policy | observability |")
    assert "crash %" in lines[0] and "impact speed km/h" in lines[0]
    assert lines[3].startswith("| TTC brake | partial | 10 |") and "| - |" in lines[3]
    assert write_summary_markdown(table, tmp_path / "s.md").read_text() == md
    with write_episodes_csv(eps, tmp_path / "eps.csv").open() as f:
        assert len(list(csv.DictReader(f))) == 10
    with pytest.raises(ValueError, match="lacks"):
        write_summary_csv({"x": {"crash_pct": 1.0}}, tmp_path / "bad.csv")


def test_time_to_collision_and_the_ttc_brake_rule():
    assert time_to_collision(30.0, 0.0, -10.0, 0.0, 1.5) == pytest.approx(2.85)
    assert time_to_collision(30.0, 2.0, -10.0, 0.0, 1.5) == math.inf  # passes wide
    assert time_to_collision(-30.0, 0.0, -10.0, 0.0, 1.5) == math.inf  # behind, moving away
    assert time_to_collision(1.0, 0.0, 0.0, 0.0, 1.5) == 0.0  # already in contact
    policy = ttc_brake(threshold_s=2.0, cruise_kmh=30.0)
    obs = np.array([0, -1.75, 10, 0, 25, -1.75, 0, 0, 1, 1], np.float32)  # TTC 2.35 s
    assert policy(obs).tolist() == [0.0, 0.0]
    obs[4] = 20.0  # TTC 1.85 s
    assert policy(obs).tolist() == [0.0, -1.0]
    hidden = obs.copy()
    hidden[4:] = 0.0
    assert policy(hidden).tolist() == [0.0, 0.0]  # not seen: drives on
    hidden[2] = 1.0
    assert policy(hidden)[1] > 0.0  # below cruise speed: accelerates again
    with pytest.raises(ValueError, match="threshold_s"):
        ttc_brake(threshold_s=-1.0)


def test_reference_policies_act_on_observations_only():
    env = PedestrianCrossingEnv(V0_CONFIG, observability="partial")
    obs, _ = env.reset(seed=0)
    for policy in (constant_speed, ttc_brake()):
        a = policy(obs)
        assert a.shape == (2,) and a.dtype == np.float32 and env.action_space.contains(a)

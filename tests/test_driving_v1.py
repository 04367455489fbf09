"""The options of the learnable task (v1, v2), one test each, and v0's ids left as they were."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from guidedrl.envs.driving import (
    DRIVING_IDS,
    V0_CONFIG,
    DrivingConfig,
    PedestrianCrossingEnv,
    evaluate_driving,
    fixed_scenarios,
    register_driving_tasks,
    ttc_brake,
)
from guidedrl.envs.driving.config import V1_CONFIG, V2_CONFIG
from guidedrl.envs.driving.dynamics import acceleration, action_for_acceleration
from guidedrl.envs.driving.observation import OBS_NAMES, RELATIVE_OBS_NAMES, raw_observation
from guidedrl.envs.driving.policies import keep_clear
from guidedrl.envs.driving.register import (
    DRIVING_IDS_V0,
    DRIVING_IDS_V1,
    DRIVING_IDS_V2,
    driving_task_id,
    task_spec,
)

register_driving_tasks()

KEEP = np.array([0.0, 0.0], np.float32)
BRAKE = np.array([0.0, -1.0], np.float32)
NEAR0 = {"spawn_side": "near", "spawn_index": 0}


def test_six_ids_v0_unchanged_v1_and_v2_learnable():
    assert DRIVING_IDS == DRIVING_IDS_V0 + DRIVING_IDS_V1 + DRIVING_IDS_V2
    assert DRIVING_IDS_V1 == ("guidedrl/PedestrianCrossing-v1", "guidedrl/PedestrianCrossing-PO-v1")
    assert DRIVING_IDS_V2 == ("guidedrl/PedestrianCrossing-v2", "guidedrl/PedestrianCrossing-PO-v2")
    # v2 is v1 with one field changed: everything a v1 policy relies on stays.
    assert V2_CONFIG == V1_CONFIG.replace(r_near_per_kmh=-1.0)
    for env_id, observability in zip(DRIVING_IDS_V2, ("full", "partial"), strict=True):
        assert gym.make(env_id).unwrapped.config == V2_CONFIG
        assert task_spec(env_id) == (V2_CONFIG, observability)
    for env_id in DRIVING_IDS_V0:
        env = gym.make(env_id)
        assert env.unwrapped.config == V0_CONFIG
        assert env.observation_space.shape == (len(OBS_NAMES),) == (10,)
    for env_id, observability in zip(DRIVING_IDS_V1, ("full", "partial"), strict=True):
        env = gym.make(env_id)
        assert env.unwrapped.config == V1_CONFIG and task_spec(env_id) == (V1_CONFIG, observability)
        assert env.unwrapped.observability == observability
        assert env.observation_space.shape == (len(RELATIVE_OBS_NAMES),)
        _, info = env.reset(seed=0)
        assert info["state"].shape == (9,)  # the privileged state is v0's in both versions
        check_env(env.unwrapped, skip_render_check=True)
    # A field given to gym.make changes only that field of the id's config.
    env = gym.make(DRIVING_IDS_V1[1], r_crash=-70.0)
    assert env.unwrapped.config == V1_CONFIG.replace(r_crash=-70.0)
    with pytest.raises(ValueError, match="not a driving id"):
        task_spec("guidedrl/PedestrianCrossing-v9")
    # One lookup from (observability, version) to the id, for scripts and the CLI alike.
    versions = {"v0": DRIVING_IDS_V0, "v1": DRIVING_IDS_V1, "v2": DRIVING_IDS_V2}
    for version, ids in versions.items():
        assert tuple(driving_task_id(o, version) for o in ("full", "partial")) == ids
    with pytest.raises(ValueError, match="'v9'"):
        driving_task_id("partial", "v9")


def test_action_repeat_holds_the_action_and_sums_the_rewards():
    opts = {**NEAR0, "ego_speed_kmh": 40.0, "distance_m": 30.0, "pedestrian_behaviour": "stop"}
    once = PedestrianCrossingEnv(V0_CONFIG.replace(action_repeat=1))
    held = PedestrianCrossingEnv(V0_CONFIG.replace(action_repeat=3))
    once.reset(seed=1, options=opts)
    held.reset(seed=1, options=opts)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = np.array([rng.uniform(-0.02, 0.02), rng.uniform(-1, 1)], np.float32)
        total = 0.0
        for _ in range(3):
            _, r, term1, trunc1, info1 = once.step(a)
            total += r
            if term1:
                break
        _, r3, term3, trunc3, info3 = held.step(a)
        np.testing.assert_array_equal(info3["state"], info1["state"])
        assert r3 == pytest.approx(total, abs=1e-9) and term3 == term1
        assert info3["time"] == pytest.approx(info1["time"])
        if term3:
            break
    # An episode ends at the physics step of its event, not at the end of the decision.
    crash = V0_CONFIG.replace(action_repeat=5)
    env = PedestrianCrossingEnv(crash)
    opts = {**NEAR0, "ego_speed_kmh": 30.0, "pedestrian_speed_mps": 1.0}
    opts |= {"distance_m": 30.0 / 3.6 * 3.75, "pedestrian_behaviour": "cross"}
    env.reset(seed=0, options=opts)
    while True:
        _, _, terminated, _, info = env.step(KEEP)
        if terminated:
            break
    assert info["collision"]
    ref = PedestrianCrossingEnv(V0_CONFIG)
    ref.reset(seed=0, options=opts)
    while not ref.step(KEEP)[2]:
        pass
    assert info["time"] == pytest.approx(ref._steps * 0.1)
    assert round(info["time"] / 0.1) % 5 != 0  # mid-decision here


def test_brake_knee_acceleration_map_and_its_inverse():
    v0, v1 = V0_CONFIG, V0_CONFIG.replace(brake_knee=0.8)
    assert acceleration(-0.5, v0) == -4.0 and acceleration(0.5, v0) == 1.5
    assert acceleration(-0.8, v1) == pytest.approx(-2.4)  # symmetric down to the knee
    assert acceleration(-0.9, v1) == pytest.approx(-5.2)  # then the ramp to full braking
    assert acceleration(-1.0, v1) == pytest.approx(-8.0) and acceleration(1.0, v1) == 3.0
    u = np.linspace(-1, 1, 200_001)
    for cfg, mean in ((v0, -1.25), (v1, -0.25)):  # -(8 - 3)(1 - knee) / 4
        assert np.mean([acceleration(x, cfg) for x in u]) == pytest.approx(mean, abs=1e-3)
        for a in (-8.0, -5.0, -2.4, -1.0, 0.0, 1.0, 3.0):
            assert acceleration(action_for_acceleration(a, cfg), cfg) == pytest.approx(a)
    disc = V0_CONFIG.replace(discrete_acceleration=True, brake_knee=0.8)
    assert [acceleration(x, disc) for x in (-0.5, -0.2, 0.2, 0.5)] == [-8.0, 0.0, 0.0, 3.0]
    with pytest.raises(ValueError, match="brake_knee"):
        DrivingConfig(brake_knee=1.0)


def _random_drive(config, seed=0, decisions=300):
    env = PedestrianCrossingEnv(config)
    # Pedestrian far ahead and stopping: only the car's own steering can end the episode.
    env.reset(seed=seed, options={**NEAR0, "distance_m": 70.0, "pedestrian_behaviour": "stop"})
    rng = np.random.default_rng(seed)
    ys = []
    for _ in range(decisions):
        _, _, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        ys.append(info["state"][1])
        if term or trunc:
            break
    return info, np.array(ys)


def test_lane_keeping_keeps_a_random_car_on_the_road():
    kept = V0_CONFIG.replace(lane_keeping=True, brake_knee=0.8)
    for seed in range(5):
        info, ys = _random_drive(kept, seed)
        assert not info["offroad"]
        assert np.max(np.abs(ys + 1.75)) < kept.lane_offset_m + 0.15
    # Without it (v0) uniformly random steering leaves the road, every time.
    assert all(_random_drive(V0_CONFIG, seed)[0]["offroad"] for seed in range(5))
    # A residual held at +1 settles the car lane_offset_m left of its lane centre.
    env = PedestrianCrossingEnv(kept)
    env.reset(seed=0, options={**NEAR0, "ego_speed_kmh": 50.0, "distance_m": 70.0})
    for _ in range(40):
        _, _, _, _, info = env.step(np.array([1.0, 0.0], np.float32))
    assert info["state"][1] == pytest.approx(-1.75 + kept.lane_offset_m, abs=0.02)
    assert abs(info["state"][3]) < 1e-3


def test_relative_observation_encodes_the_raw_one_and_not_seen_is_only_a_flag():
    rel = V0_CONFIG.replace(observation="relative")
    opts = {**NEAR0, "ego_speed_kmh": 30.0, "distance_m": 40.0, "pedestrian_speed_mps": 1.0}
    for observability in ("full", "partial"):
        a = PedestrianCrossingEnv(rel, observability=observability)
        b = PedestrianCrossingEnv(V0_CONFIG, observability=observability)
        oa, _ = a.reset(seed=3, options=opts)
        ob, _ = b.reset(seed=3, options=opts)
        seen_states = set()
        for t in range(1, 200):
            assert oa.shape == (15,) and a.observation_space.contains(oa)
            np.testing.assert_allclose(raw_observation(oa), ob, atol=2e-4)
            assert oa[4] == pytest.approx(1.0 - (t - 1) / 400)  # remaining time
            if oa[5] == 0.0:
                assert not oa[6:].any()  # no position, no speed, no mode: the flag alone
            seen_states.add(float(oa[5]))
            oa, _, term, trunc, _ = a.step(KEEP)
            ob, _, _, _, _ = b.step(KEEP)
            if term or trunc:
                break
        assert seen_states == ({1.0} if observability == "full" else {0.0, 1.0})


def test_deadline_terminates_and_counts_as_a_time_out():
    env = PedestrianCrossingEnv(V1_CONFIG)
    env.reset(seed=0, options={"ego_speed_kmh": 20.0, "distance_m": 70.0})
    steps = 0
    while True:
        obs, _, term, trunc, info = env.step(BRAKE)
        steps += 1
        if term or trunc:
            break
    assert term and not trunc and info["timed_out"] and obs[4] == 0.0
    assert steps == round(V1_CONFIG.time_limit_s / (0.1 * V1_CONFIG.action_repeat))
    _, summary = evaluate_driving(lambda o: BRAKE, fixed_scenarios(3), "full", config=V1_CONFIG)
    assert summary["timeout_pct"] == 100.0 and summary["success_pct"] == 0.0
    # v0 truncates instead (bootstrapped by learners).
    _, s0 = evaluate_driving(lambda o: BRAKE, fixed_scenarios(3), "full", config=V0_CONFIG)
    assert s0["timeout_pct"] == 100.0


def test_v1_progress_is_zero_when_creeping_and_capped_at_the_speed_limit():
    def reward_at(kmh, config):
        env = PedestrianCrossingEnv(config)
        env.reset(seed=0, options={**NEAR0, "ego_speed_kmh": kmh, "distance_m": 70.0})
        return env.step(KEEP)[1]

    c = V1_CONFIG
    assert reward_at(c.creep_speed_kmh, c) == 0.0 and reward_at(5.0, c) == 0.0
    full = c.r_progress * c.action_repeat
    assert reward_at(c.progress_speed_kmh, c) == pytest.approx(full)
    assert reward_at(60.0, c) == pytest.approx(full)  # no more for speeding
    assert reward_at(20.0, c) == pytest.approx(full / 2)
    v0 = V0_CONFIG
    assert reward_at(60.0, v0) == pytest.approx(0.1 * 60 / 50)  # v0: linear, uncapped


def _crash(config, kmh):
    env = PedestrianCrossingEnv(config)
    opts = {**NEAR0, "ego_speed_kmh": kmh, "pedestrian_speed_mps": 1.0}
    opts |= {"distance_m": kmh / 3.6 * 3.75, "pedestrian_behaviour": "cross"}
    env.reset(seed=0, options=opts)
    total = 0.0
    while True:
        _, r, term, _, info = env.step(KEEP)
        total += r
        if term:
            return total, info


def test_crash_cost_grows_with_impact_speed_and_a_near_miss_is_paid_once():
    c = V1_CONFIG.replace(r_progress=0.0)
    for kmh in (20.0, 40.0):
        total, info = _crash(c, kmh)
        assert info["collision"] and info["impact_speed_kmh"] == pytest.approx(kmh)
        # The approach passes through the near-miss band first: one r_near.
        assert total == pytest.approx(c.r_crash + c.r_crash_per_kmh * kmh + c.r_near, abs=1e-6)
    # Standing beside a pedestrian who waits at the kerb: v1 pays r_near once, v0 per step.
    opts = {**NEAR0, "ego_speed_kmh": 0.0, "distance_m": 0.0, "pedestrian_behaviour": "stop"}
    opts["pedestrian_speed_mps"] = 2.0  # within 3 m after 0.375 s, at the kerb after 1 s
    for config, expect in ((c, c.r_near), (V0_CONFIG.replace(r_progress=0.0), None)):
        env = PedestrianCrossingEnv(config)
        env.reset(seed=0, options=opts)
        rewards = [env.step(KEEP)[1] for _ in range(40)]
        if expect is None:
            assert sum(rewards) == pytest.approx(37 * config.r_near)  # v0: every step from 0.3 s
        else:
            assert sum(rewards) == pytest.approx(expect)
    assert math.isclose(c.r_crash + c.r_crash_per_kmh * 0.0, c.r_crash)


def test_v2_near_miss_costs_more_the_faster_the_car_passes_and_less_than_a_crash():
    c = V2_CONFIG.replace(r_progress=0.0)
    paid = {}
    for kmh in (10.0, 30.0):
        # A pedestrian standing at the near kerb, 1.75 m beside the lane centre: a near
        # pass at constant speed, no collision.
        env = PedestrianCrossingEnv(c)
        opts = {**NEAR0, "ego_speed_kmh": kmh, "distance_m": 20.0, "pedestrian_speed_mps": 2.0}
        env.reset(seed=0, options=opts | {"pedestrian_behaviour": "stop"})
        total, info = 0.0, {}
        for _ in range(100):
            _, r, term, trunc, info = env.step(KEEP)
            total += r
            if info["near_miss"] and env.unwrapped._x > env.unwrapped.pedestrian.x + 5.0 or term:
                break
        assert info["near_miss"] and not info["collision"]
        paid[kmh] = total
        assert total == pytest.approx(c.r_near + c.r_near_per_kmh * kmh, abs=1e-4)
        assert total > c.r_crash + c.r_crash_per_kmh * kmh  # a crash always costs more
    assert paid[30.0] < paid[10.0] < 0.0
    with pytest.raises(ValueError, match="r_near_per_kmh"):
        DrivingConfig(r_near_per_kmh=0.5)


def test_keep_clear_waits_for_a_crossing_pedestrian_and_edges_past_one_who_stays():
    scenarios = fixed_scenarios(60)
    _, ttc = evaluate_driving(ttc_brake(), scenarios, "full", config=V2_CONFIG)
    _, clear = evaluate_driving(keep_clear(config=V2_CONFIG), scenarios, "full", config=V2_CONFIG)
    assert clear["near_pass_pct"] < ttc["near_pass_pct"] / 3, (clear, ttc)
    assert clear["success_pct"] >= 98.0 and clear["timeout_pct"] == 0.0, clear
    assert clear["mean_discounted_return"] > ttc["mean_discounted_return"]  # v2 prefers it


def test_evaluate_driving_replays_a_v1_id_and_ttc_brake_reads_either_layout():
    scenarios = fixed_scenarios(20)
    _, by_id = evaluate_driving(ttc_brake(), scenarios, env_id="guidedrl/PedestrianCrossing-PO-v1")
    _, by_cfg = evaluate_driving(ttc_brake(), scenarios, "partial", config=V1_CONFIG)
    assert by_id == by_cfg and by_id["success_pct"] > 80.0
    with pytest.raises(ValueError, match="not both"):
        evaluate_driving(ttc_brake(), scenarios, env_id=DRIVING_IDS_V1[0], config=V1_CONFIG)

"""The pedestrian-crossing environment: registration, dynamics, occlusion, events, options."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from PIL import Image

from guidedrl.envs.driving import (
    DISCOUNT,
    DRIVING_IDS,
    V0_CONFIG,
    DrivingConfig,
    PedestrianCrossingEnv,
    geometry,
    record_gif,
    register_driving_tasks,
    render,
)
from guidedrl.envs.driving import scenario as driving_scenario

register_driving_tasks()

BRAKE = np.array([0.0, -1.0], np.float32)
KEEP = np.array([0.0, 0.0], np.float32)
# Near kerb, spawn 0: crossing line x = 65, the pedestrian waits at (65, -5.5) in a gap
# between the parked cars x in [59.5, 64] and [66, 70.5].
NEAR0 = {"spawn_side": "near", "spawn_index": 0}


def run(env, actions, **reset):
    """Reset, then step with ``actions`` (a list, or one action repeated) until the end."""
    obs, info = env.reset(**reset)
    out = [(obs, 0.0, False, False, info)]
    for i in range(10_000):
        a = actions[i] if isinstance(actions, list) else actions
        out.append(env.step(a))
        if out[-1][2] or out[-1][3] or (isinstance(actions, list) and i + 1 == len(actions)):
            break
    return out


def test_both_ids_registered_and_pass_the_gymnasium_checker():
    assert DRIVING_IDS[:2] == (
        "guidedrl/PedestrianCrossing-v0",
        "guidedrl/PedestrianCrossing-PO-v0",
    )
    register_driving_tasks()  # idempotent
    for env_id, observability in zip(DRIVING_IDS[:2], ("full", "partial"), strict=True):
        env = gym.make(env_id)
        assert env.unwrapped.observability == observability
        check_env(env.unwrapped, skip_render_check=True)


def test_discount_and_config_through_gym_make():
    assert DISCOUNT == 0.98
    env = gym.make(DRIVING_IDS[1], config=V0_CONFIG.replace(dt=0.05), r_crash=-50.0)
    assert env.unwrapped.config.dt == 0.05 and env.unwrapped.config.r_crash == -50.0
    with pytest.raises(ValueError, match="bogus"):
        gym.make(DRIVING_IDS[0], bogus=1.0)
    with pytest.raises(ValueError, match="dt"):
        DrivingConfig(dt=-0.1)
    with pytest.raises(ValueError, match="r_crash"):
        DrivingConfig(r_crash=5.0)
    with pytest.raises(ValueError, match="behaviour_probs"):
        DrivingConfig(behaviour_probs=(0.5, 0.1, 0.1, 0.1))


def test_observation_layout_is_shared_and_state_is_in_info():
    spaces = []
    for observability in ("full", "partial"):
        env = PedestrianCrossingEnv(V0_CONFIG, observability=observability)
        spaces.append(env.observation_space)
        obs, info = env.reset(seed=0, options={**NEAR0, "distance_m": 40.0})
        assert info["state"][0] == 65.0 - 40.0 and info["state"][1] == -1.75
        for o, i in [(obs, info), env.step(KEEP)[::4]]:
            assert o.shape == (10,) and o.dtype == np.float32
            assert i["state"].shape == (9,) and i["state"].dtype == np.float32
            assert env.observation_space.contains(o)
        if observability == "full":
            np.testing.assert_array_equal(obs[:9], info["state"])
            assert obs[9] == 1.0
        else:  # hidden in its gap: pedestrian entries and the flag are zero
            assert not info["visible"]
            np.testing.assert_array_equal(obs[4:], np.zeros(6, np.float32))
            assert np.all(np.abs(obs[:4] - info["state"][:4]) < 1.0)  # noisy ego entries
            assert np.any(obs[:4] != info["state"][:4])
    assert spaces[0] == spaces[1]


@pytest.mark.parametrize("dt", [0.1, 0.3])
def test_stopping_distance_matches_v2_over_2a(dt):
    env = PedestrianCrossingEnv(V0_CONFIG.replace(dt=dt))
    opts = {"ego_speed_kmh": 50.0, "distance_m": 70.0, "spawn_side": "far"}
    steps = run(env, BRAKE, seed=0, options={**opts, "pedestrian_behaviour": "stop"})[:60]
    states = np.array([s[4]["state"] for s in steps], np.float64)
    v0 = 50.0 / 3.6
    travelled = states[:, 0].max() - states[0, 0]
    assert travelled == pytest.approx(v0**2 / (2 * 8.0), abs=0.1)
    assert abs(travelled - v0**2 / 16.0) < 1e-4  # exact up to float32 rounding
    assert states[-1, 2] == 0.0 and np.all(np.diff(states[:, 0]) >= 0)  # no reversing
    n_moving = int(np.sum(states[1:, 2] > 0)) + 1
    assert n_moving == math.ceil(v0 / 8.0 / dt)  # stops inside the right step


def test_bicycle_model_matches_a_fine_integration_and_speed_is_clipped():
    cfg = V0_CONFIG
    env = PedestrianCrossingEnv(cfg)
    env.reset(seed=0, options={"ego_speed_kmh": 40.0, "distance_m": 60.0})
    action = np.array([0.3, 0.5], np.float32)
    x, y, v, psi = env._x, env._y, env._v, env._psi
    delta, acc = 0.3 * cfg.max_steer, 0.5 * cfg.max_accel
    beta = math.atan(cfg.l_r / (cfg.l_f + cfg.l_r) * math.tan(delta))
    h = cfg.dt / 10_000
    for _ in range(5):
        env.step(action)
        for _ in range(10_000):  # Kong et al. 2015 eq. (1), midpoint rule
            vm = v + 0.5 * h * acc
            pm = psi + 0.5 * h * v / cfg.l_r * math.sin(beta)
            x += h * vm * math.cos(pm + beta)
            y += h * vm * math.sin(pm + beta)
            psi += h * vm / cfg.l_r * math.sin(beta)
            v += h * acc
    assert (env._x, env._y, env._v, env._psi) == pytest.approx((x, y, v, psi), abs=1e-6)
    for _ in range(100):
        env.step([0.0, 1.0])
    assert env._v == cfg.v_max


def test_pedestrian_behind_parked_car_is_hidden_until_it_steps_out():
    env = PedestrianCrossingEnv(V0_CONFIG, observability="partial")
    opts = {**NEAR0, "ego_speed_kmh": 0.0, "distance_m": 30.0, "pedestrian_speed_mps": 0.5}
    steps = run(env, BRAKE, seed=1, options={**opts, "pedestrian_behaviour": "cross"})[:40]
    ped_y = np.array([s[4]["state"][5] for s in steps])
    seen = np.array([s[4]["visible"] for s in steps])
    flags = np.array([s[0][9] for s in steps])
    np.testing.assert_array_equal(flags, seen.astype(np.float32))
    assert not seen[0] and seen[-1]
    # Hidden by the car [59.5, 64] while deep in the gap; seen from about 7.5 cm inside
    # the cars' inner edge (|y| = 3.85), where the sight line just clears that car.
    assert not np.any(seen[ped_y < -4.0])
    first = int(np.argmax(seen))
    assert -3.95 < ped_y[first] and ped_y[first - 1] < -3.9
    assert np.all(seen[first:])
    ex, ey = steps[first][4]["state"][:2]
    assert geometry.line_of_sight((ex + 1.0, ey), (65.0, ped_y[first]), geometry.STREET.rects)
    assert not geometry.line_of_sight(
        (ex + 1.0, ey), (65.0, ped_y[first - 1]), geometry.STREET.rects
    )
    # While hidden the observation carries nothing about the pedestrian.
    assert np.all(np.array([s[0][4:] for s in steps[:first]]) == 0.0)


def test_standing_pedestrian_is_seen_only_while_the_car_passes_its_gap():
    env = PedestrianCrossingEnv(V0_CONFIG, observability="partial")
    opts = {**NEAR0, "ego_speed_kmh": 20.0, "distance_m": 20.0, "pedestrian_speed_mps": 0.0}
    steps = run(env, KEEP, seed=2, options=opts)[:60]
    sensor_x = np.array([s[4]["state"][0] for s in steps]) + 1.0
    seen = np.array([s[4]["visible"] for s in steps])
    assert seen.any() and not seen[0] and not seen[-1]
    # Only with the sensor nearly abreast of the 2 m gap (|dx| < about 2.3 m).
    assert np.all(np.abs(sensor_x[seen] - 65.0) < 2.3)
    assert np.all(np.diff(np.flatnonzero(seen)) == 1)  # one window, then hidden again
    assert not any(s[4]["near_miss"] for s in steps)  # 3.75 m lateral: safe


def test_pedestrian_beyond_50_m_is_invisible_even_in_the_open():
    env = PedestrianCrossingEnv(V0_CONFIG, observability="partial")
    opts = {**NEAR0, "ego_speed_kmh": 0.0, "distance_m": 70.0, "pedestrian_speed_mps": 4.0}
    obs, info = env.reset(seed=3, options={**opts, "pedestrian_behaviour": "stop"})
    for _ in range(10):  # it reaches the kerb line (y = -3.5) after 0.5 s and stays
        obs, _, _, _, info = env.step(BRAKE)
    ranges, seen = [], []
    while True:
        ex, ey, *_ = info["state"]
        r = math.hypot(65.0 - (ex + 1.0), -3.5 - ey)
        assert geometry.line_of_sight((ex + 1.0, ey), (65.0, -3.5), geometry.STREET.rects)
        ranges.append(r)
        seen.append(info["visible"])
        assert obs[9] == float(info["visible"])
        if r < 40.0:
            break
        obs, _, _, _, info = env.step([0.0, 1.0])
    ranges, seen = np.array(ranges), np.array(seen)
    np.testing.assert_array_equal(seen, ranges <= 50.0)
    assert seen.any() and not seen.all()


def test_same_seed_and_options_give_identical_trajectories():
    rng = np.random.default_rng(0)
    actions = [a for a in rng.uniform(-0.2, 1.0, (150, 2)).astype(np.float32)]
    actions = [np.array([0.05 * a[0], a[1]], np.float32) for a in actions]
    opts = {"ego_speed_kmh": 35.0, "spawn_side": "far"}
    runs = [
        run(
            PedestrianCrossingEnv(V0_CONFIG, observability="partial"), actions, seed=s, options=opts
        )
        for s in (7, 7, 8)
    ]
    a, b, c = runs
    assert len(a) == len(b) > 10
    for (oa, ra, ta, ua, ia), (ob, rb, tb, ub, ib) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ia["state"], ib["state"])
        assert (ra, ta, ua) == (rb, tb, ub)
        assert {k: v for k, v in ia.items() if k != "state"} == {
            k: v for k, v in ib.items() if k != "state"
        }
    assert not np.array_equal(a[0][0], c[0][0])  # another seed: another scenario and noise


def test_explicit_options_override_only_their_own_draw():
    env = PedestrianCrossingEnv(V0_CONFIG)
    _, drawn = env.reset(seed=5)
    scenario = dict(env.scenario)
    _, set_one = env.reset(seed=5, options={"ego_speed_kmh": 42.0})
    assert env.scenario == {**scenario, "ego_speed_kmh": 42.0}
    assert set_one["state"][2] == pytest.approx(42.0 / 3.6)
    env.reset(seed=6, options=scenario)
    assert env.scenario == scenario


@pytest.mark.parametrize(
    ("options", "key"),
    [
        ({"bogus": 1.0}, "bogus"),
        ({"ego_speed_kmh": 500.0}, "ego_speed_kmh"),
        ({"ego_speed_kmh": float("nan")}, "ego_speed_kmh"),
        ({"pedestrian_speed_mps": -1.0}, "pedestrian_speed_mps"),
        ({"distance_m": 1000.0}, "distance_m"),
        ({"spawn_side": "middle"}, "spawn_side"),
        ({"spawn_index": 5}, "spawn_index"),
        ({"spawn_index": True}, "spawn_index"),
        ({"pedestrian_behaviour": "dance"}, "pedestrian_behaviour"),
        ({"hesitation_s": -2.0}, "hesitation_s"),
        ({"turn_back_m": 9.0}, "turn_back_m"),
    ],
)
def test_bad_reset_options_are_rejected_by_name(options, key):
    with pytest.raises(ValueError, match=key):
        PedestrianCrossingEnv(V0_CONFIG).reset(seed=0, options=options)


def test_non_finite_action_is_rejected():
    env = PedestrianCrossingEnv(V0_CONFIG)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or infinity"):
        env.step(np.array([0.0, np.nan], np.float32))
    with pytest.raises(ValueError, match="NaN or infinity"):
        env.step([np.inf, 0.0])
    with pytest.raises(ValueError, match="steering, acceleration"):
        env.step([0.0, 0.0, 0.0])


def _pass_standing_pedestrian(**config):
    """Drive at 30 km/h past a pedestrian standing on the kerb line: 1.75 m lateral."""
    env = PedestrianCrossingEnv(V0_CONFIG.replace(**config))
    opts = {**NEAR0, "ego_speed_kmh": 30.0, "distance_m": 30.0, "pedestrian_speed_mps": 4.0}
    return run(env, KEEP, seed=0, options={**opts, "pedestrian_behaviour": "stop"})


def test_near_miss_band_and_collision_threshold():
    steps = _pass_standing_pedestrian()
    last = steps[-1][4]
    assert last["reached_goal"] and not last["collision"] and last["near_miss"]
    assert last["min_distance"] == pytest.approx(1.75, abs=1e-9)
    # r_near is paid exactly on the steps that come within 3 m.
    cfg = V0_CONFIG
    scale = cfg.r_progress / (cfg.progress_speed_kmh / 3.6 * cfg.dt)
    for prev, (_, reward, _, _, info) in zip(steps, steps[1:], strict=False):
        progress = scale * (info["state"][0] - prev[4]["state"][0])
        extra = reward - progress - (cfg.r_target if info["reached_goal"] else 0.0)
        x_gap = abs(65.0 - info["state"][0])
        if extra != pytest.approx(0.0, abs=1e-4):
            assert extra == pytest.approx(cfg.r_near, abs=1e-4)
            assert x_gap < math.sqrt(3.0**2 - 1.75**2) + 0.85  # within 3 m this step
        else:  # the whole step stayed 3 m or more away
            assert x_gap > math.sqrt(3.0**2 - 1.75**2) - 1e-3
    # The same pass is a collision under a 1.76 m threshold and safe under a 1.74 m band.
    crash = _pass_standing_pedestrian(collision_distance_m=1.76)[-1]
    assert crash[2] and crash[4]["collision"] and not crash[4]["reached_goal"]
    safe = _pass_standing_pedestrian(collision_distance_m=1.0, near_miss_distance_m=1.74)[-1]
    assert safe[4]["reached_goal"] and not safe[4]["near_miss"]
    # A pedestrian stopping on the far kerb line is 5.25 m away: neither.
    env = PedestrianCrossingEnv(V0_CONFIG)
    opts = {"spawn_side": "far", "spawn_index": 0, "pedestrian_behaviour": "stop"}
    far = run(env, KEEP, seed=0, options={**opts, "ego_speed_kmh": 30.0})[-1][4]
    assert far["reached_goal"] and not far["near_miss"] and far["min_distance"] > 5.2


def _crossing_into_the_car(action_at):
    """A walker at 1 m/s reaches the ego lane centre when the 30 km/h car gets there."""
    env = PedestrianCrossingEnv(V0_CONFIG)
    opts = {**NEAR0, "ego_speed_kmh": 30.0, "pedestrian_speed_mps": 1.0}
    opts |= {"distance_m": 30.0 / 3.6 * 3.75, "pedestrian_behaviour": "cross"}
    env.reset(seed=0, options=opts)
    steps, i = [], 0
    while True:
        steps.append((env._v, env.step(action_at(i))))
        i += 1
        if steps[-1][1][2] or steps[-1][1][3]:
            return steps


def test_collision_below_1_5_m_records_impact_speed_at_contact():
    steps = _crossing_into_the_car(lambda i: KEEP)
    v_before, (_, reward, terminated, _, info) = steps[-1]
    assert terminated and info["collision"] and info["min_distance"] < 1.5
    assert info["impact_speed_kmh"] == pytest.approx(30.0)
    assert reward < V0_CONFIG.r_crash + 1.0
    assert all(not s[1][4]["collision"] and s[1][4]["impact_speed_kmh"] == 0.0 for s in steps[:-1])
    assert all(s[1][4]["min_distance"] >= 1.5 for s in steps[:-1])
    # Braking late: the impact speed is the speed at the instant of contact, between the
    # speeds at the start and the end of the collision step.
    steps = _crossing_into_the_car(lambda i: BRAKE if i >= 33 else KEEP)
    v_before, (_, _, _, _, info) = steps[-1]
    v_after = info["state"][2]
    assert info["collision"]
    assert 3.6 * v_after < info["impact_speed_kmh"] < 3.6 * v_before < 30.0


def test_behaviour_modes_follow_their_documented_codes():
    env = PedestrianCrossingEnv(V0_CONFIG, observability="partial")
    base = {**NEAR0, "ego_speed_kmh": 0.0, "distance_m": 20.0, "pedestrian_speed_mps": 2.0}

    def modes(behaviour, **extra):
        opts = {**base, "pedestrian_behaviour": behaviour, **extra}
        steps = run(env, [BRAKE] * 120, seed=0, options=opts)
        return steps, [int(s[4]["state"][8]) for s in steps]

    def runs(seq):  # collapse repeats
        return [m for i, m in enumerate(seq) if i == 0 or m != seq[i - 1]]

    steps, m = modes("cross")
    assert runs(m) == [0, 4] and steps[-1][4]["state"][5] == pytest.approx(5.5)
    steps, m = modes("hesitate", hesitation_s=1.5)
    assert runs(m) == [0, 1, 0, 4] and m.count(1) == pytest.approx(15, abs=1)
    assert all(s[4]["state"][6] == 0.0 for s, b in zip(steps, m, strict=True) if b == 1)
    steps, m = modes("stop")
    assert runs(m) == [0, 2] and steps[-1][4]["state"][5] == pytest.approx(-3.5)
    # The sensor cannot read intentions: a stopped pedestrian is observed as waiting.
    assert steps[-1][4]["visible"] and steps[-1][0][8] == 1.0
    steps, m = modes("turn_back", turn_back_m=1.0)
    ys = [s[4]["state"][5] for s in steps]
    assert runs(m) == [0, 3, 4] and min(abs(y) for y in ys) == pytest.approx(2.5)
    assert ys[-1] == pytest.approx(-5.5) and steps[-1][4]["state"][7] == pytest.approx(-math.pi / 2)


def test_segment_rectangle_geometry():
    rects = np.array([[0.0, 0.0, 2.0, 1.0], [5.0, -1.0, 6.0, 1.0]])
    hits = geometry.segment_hits_rectangles
    assert hits((-1.0, 0.5), (3.0, 0.5), rects).tolist() == [True, False]
    assert hits((-1.0, 0.5), (7.0, 0.5), rects).tolist() == [True, True]
    assert hits((1.0, -2.0), (1.0, 3.0), rects).tolist() == [True, False]  # vertical
    assert hits((1.0, 2.0), (1.0, 3.0), rects).tolist() == [False, False]  # short of it
    assert hits((-1.0, 1.0), (3.0, 1.0), rects).tolist() == [False, False]  # along an edge
    assert hits((-1.0, 2.0), (3.0, -2.0), rects).tolist() == [True, False]  # diagonal
    assert geometry.closest_approach(-3.0, 1.0, 3.0, 1.0) == pytest.approx(1.0)
    assert geometry.first_contact(-3.0, 1.0, 3.0, 1.0, 2.0) == pytest.approx(
        (3.0 - math.sqrt(3.0)) / 6.0
    )
    assert math.isnan(geometry.first_contact(-3.0, 1.0, 3.0, 1.0, 0.5))
    # Every spawn point sits in a gap of its row, hidden behind the car before it.
    street = geometry.STREET
    for side in geometry.SPAWN_SIDES:
        for i in range(5):
            x, y = street.spawn_point(side, i)
            assert not hits((x, y), (x, y + 1e-3), street.rects).any()
            assert not geometry.line_of_sight((x - 30.0, -1.75), (x, y), street.rects)


def test_rgb_frame_and_gif(tmp_path):
    env = PedestrianCrossingEnv(V0_CONFIG, observability="partial", render_mode="rgb_array")
    env.reset(seed=0, options={**NEAR0, "distance_m": 30.0})
    env.step(KEEP)
    frame = env.render()
    assert frame.shape == (160, 640, 3) and frame.dtype == np.uint8
    colours = {tuple(c) for c in frame.reshape(-1, 3)[::7]}
    assert len(colours) > 8
    present = set(map(tuple, frame.reshape(-1, 3)))
    assert render.EGO in present and render.PARKED in present and render.HIDDEN in present
    shaded = tuple(int(c * render.SHADOW_DARKEN) for c in render.PAVEMENT)
    assert shaded in present and render.PAVEMENT in present  # occlusion shadow drawn
    with pytest.warns(UserWarning, match="render_mode"):
        assert PedestrianCrossingEnv(V0_CONFIG).render() is None
    # Distinct frames: Pillow merges identical consecutive ones.
    n = record_gif([frame, 255 - frame, np.zeros_like(frame)], tmp_path / "f.gif")
    with Image.open(tmp_path / "f.gif") as im:
        assert im.n_frames == n == 3 and im.size == (640, 160)
    n = record_gif(env, tmp_path / "e.gif", seed=0, max_steps=4)
    with Image.open(tmp_path / "e.gif") as im:
        assert im.n_frames == n == 5
    with pytest.raises(ValueError, match="rgb_array"):
        record_gif(PedestrianCrossingEnv(V0_CONFIG), tmp_path / "x.gif")


def test_option_limits_table_covers_the_numeric_options():
    numeric = set(driving_scenario.OPTION_KEYS) - {
        "spawn_side",
        "spawn_index",
        "pedestrian_behaviour",
    }
    assert numeric == set(driving_scenario.OPTION_LIMITS)


@pytest.mark.parametrize("module", ["env", "register", "render"])
def test_the_driving_modules_examples_run(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(f"guidedrl.envs.driving.{module}"))
    assert result.attempted > 0 and result.failed == 0


def test_the_driving_package_has_no_import_circle_and_no_import_inside_a_function():
    import ast
    from pathlib import Path

    import guidedrl.envs.driving as pkg

    folder = Path(pkg.__file__).parent
    imports = {}
    for path in folder.glob("*.py"):
        tree = ast.parse(path.read_text())
        nested = [
            node.lineno
            for fn in ast.walk(tree)
            if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef)
            for node in ast.walk(fn)
            if isinstance(node, ast.Import | ast.ImportFrom)
        ]
        assert not nested, f"{path.name} imports inside a function at lines {nested}"
        imports[path.stem] = {
            node.module.rsplit(".", 1)[-1]
            for node in tree.body
            if isinstance(node, ast.ImportFrom)
            and (node.module or "").startswith("guidedrl.envs.driving.")
        }

    def reaches(a, b, seen=()):
        return any(m == b or (m not in seen and reaches(m, b, (*seen, m))) for m in imports[a])

    circles = [m for m in imports if reaches(m, m)]
    assert not circles, f"import circle through {circles}"


def test_the_default_config_is_v2_the_version_to_train_on():
    from guidedrl.envs.driving.config import LATEST, V2_CONFIG, VERSIONS
    from guidedrl.envs.driving.register import driving_id

    assert DrivingConfig() == V2_CONFIG == VERSIONS[LATEST] and LATEST == "v2"
    assert PedestrianCrossingEnv().observation_space.shape == (15,)
    assert PedestrianCrossingEnv(V0_CONFIG).observation_space.shape == (10,)
    ids = [driving_id(obs, v) for v in VERSIONS for obs in ("full", "partial")]
    assert tuple(ids) == DRIVING_IDS  # the ids are generated from the presets table
    for env_id in ids:
        env = gym.make(env_id).unwrapped
        version = env_id.rsplit("-", 1)[1]
        assert env.config == VERSIONS[version]
        assert env.observability == ("partial" if "-PO-" in env_id else "full")

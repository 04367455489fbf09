"""The POMDP tasks: exact masks, privileged state, registration, checker, wrappers."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import guidedrl  # noqa: F401
from guidedrl.envs import POMDP_IDS, HistoryObservation, POMDPEnv, PrivilegedState, mask_dims

# 0-based zeroed indices, straight from shared/spec/pomdp-tasks.md.
EXPECTED = {
    "HalfCheetah": [4, 5, 9],
    "Hopper": [3, 4, 5, 6],
    "InvertedDoublePendulum": [0, 3],
    "Walker2d": [8, 9, 10, 11, 12, 13],
    "Swimmer": [1, 2, 3, 4, 5],
}


def test_all_ten_pomdp_ids_registered():
    assert len(POMDP_IDS) == 10
    for task in EXPECTED:
        for v in ("v4", "v5"):
            assert f"guidedrl/POMDP-{task}-{v}" in gym.registry


@pytest.mark.parametrize("version", ["v4", "v5"])
@pytest.mark.parametrize("task", sorted(EXPECTED))
def test_exact_mask_and_privileged_state(task, version):
    env = gym.make(f"guidedrl/POMDP-{task}-{version}")
    raw = gym.make(f"{task}-{version}")
    obs, info = env.reset(seed=3)
    raw_obs, _ = raw.reset(seed=3)
    n = raw_obs.shape[0]
    zeroed = sorted(set(range(n)) - set(np.flatnonzero(env.observation_space.high != 0)))
    assert zeroed == EXPECTED[task]
    assert list(mask_dims(task)) == EXPECTED[task]
    rng = np.random.default_rng(0)
    for _ in range(20):
        # The state is the unmasked observation, the observation is it with zeros.
        np.testing.assert_array_equal(info["state"], raw_obs.astype(np.float32))
        expect = raw_obs.copy()
        expect[EXPECTED[task]] = 0.0
        np.testing.assert_array_equal(obs, expect)
        assert info["state"].dtype == np.float32 and isinstance(info["state"], np.ndarray)
        keep = np.setdiff1d(np.arange(n), EXPECTED[task])
        assert np.any(info["state"][EXPECTED[task]] != 0) or task == "InvertedDoublePendulum"
        assert np.all(obs[keep] == expect[keep])
        a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, _, term, trunc, info = env.step(a)
        raw_obs, _, rterm, rtrunc, _ = raw.step(a)
        assert (term, trunc) == (rterm, rtrunc)
        if term:
            break


@pytest.mark.parametrize("env_id", ["guidedrl/POMDP-Hopper-v4", "guidedrl/POMDP-Swimmer-v5"])
def test_check_env_passes(env_id):
    check_env(gym.make(env_id).unwrapped, skip_render_check=True)
    check_env(gym.make(env_id), skip_render_check=True)


@pytest.mark.parametrize("env_id", ["guidedrl/POMDP-Hopper-v4", "guidedrl/POMDP-Walker2d-v5"])
def test_unwrapped_is_the_partially_observable_task(env_id):
    """Gymnasium's advice is check_env(env.unwrapped): that must check the masked task."""
    task = env_id.split("-")[1]
    env = gym.make(env_id, obs_noise_std=0.0)
    inner = env.unwrapped
    assert isinstance(inner, POMDPEnv) and inner.spec.id == env_id
    assert inner.masked == tuple(EXPECTED[task])
    assert np.all(inner.observation_space.high[EXPECTED[task]] == 0)
    obs, info = inner.reset(seed=1)
    assert np.all(obs[EXPECTED[task]] == 0) and np.any(info["state"][EXPECTED[task]] != 0)
    obs, _, _, _, info = inner.step(inner.action_space.sample())
    assert np.all(obs[EXPECTED[task]] == 0) and "state" in info
    # the wrapped and the unwrapped env observe the same
    a, _ = env.reset(seed=4)
    b, _ = inner.reset(seed=4)
    np.testing.assert_array_equal(a, b)


def test_vector_env_batches_the_privileged_state():
    envs = gym.make_vec("guidedrl/POMDP-Hopper-v4", num_envs=2)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (2, 11) and info["state"].shape == (2, 11)
    assert np.all(obs[:, EXPECTED["Hopper"]] == 0)


def test_time_limit_is_the_tasks():
    env = gym.make("guidedrl/POMDP-Swimmer-v4")
    env.reset(seed=0)
    steps, trunc = 0, False
    while not trunc:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        assert not term
        steps += 1
    assert steps == 1000


def test_named_masks_one_argument_away():
    env = gym.make("guidedrl/POMDP-Hopper-v4", mask="velocities")
    obs, info = env.reset(seed=0)
    assert np.all(obs[5:] == 0)
    np.testing.assert_allclose(obs[:5], info["state"][:5], rtol=1e-6)
    env = gym.make("guidedrl/POMDP-Hopper-v4", mask="positions")
    obs, info = env.reset(seed=0)
    assert np.all(obs[:5] == 0)
    np.testing.assert_allclose(obs[5:], info["state"][5:], rtol=1e-6)
    env = gym.make("guidedrl/POMDP-Hopper-v4", mask=[0, 10])
    obs, _ = env.reset(seed=0)
    assert obs[0] == 0 and obs[10] == 0 and obs[1] != 0


def test_noise_and_dropout_are_seeded():
    def roll(**kw):
        env = gym.make("guidedrl/POMDP-Hopper-v4", **kw)
        out = [env.reset(seed=5)[0]]
        for _ in range(30):
            out.append(env.step(np.zeros(3, np.float32))[0])
        return np.stack(out)

    a, b = roll(obs_noise_std=0.1), roll(obs_noise_std=0.1)
    np.testing.assert_array_equal(a, b)
    assert np.all(a[:, 3:7] != 0)  # noise on top of the mask
    d = roll(obs_dropout=0.5)
    zero_rows = np.all(d == 0, axis=1).sum()
    assert 5 <= zero_rows <= 26


def test_bad_mask_and_nan_action_rejected():
    with pytest.raises(ValueError, match=r"\[11\]"):
        gym.make("guidedrl/POMDP-Hopper-v4", mask=[11])
    with pytest.raises(ValueError, match="unknown mask 'vel'"):
        gym.make("guidedrl/POMDP-Hopper-v4", mask="vel")
    env = gym.make("guidedrl/POMDP-Hopper-v4")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0, 0], np.float32))


def test_privileged_state_on_plain_env():
    env = PrivilegedState(gym.make("Pendulum-v1"))
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(obs.astype(np.float32), info["state"])
    obs, *_, info = env.step(np.array([0.5], np.float32))
    np.testing.assert_array_equal(obs.astype(np.float32), info["state"])


def test_history_wrapper_ordering_and_padding():
    base = gym.make("Pendulum-v1")  # action bounds [-2, 2]: history stores [-1, 1]
    env = HistoryObservation(base, history=3)
    od, ad = 3, 1
    slot = od + ad + 1
    h, _ = env.reset(seed=1)
    assert h.shape == (3 * slot + od,)
    # Right after reset: all three past slots are zero padding with mask 0.
    assert np.all(h[: 3 * slot] == 0)
    observations = [h[3 * slot :].copy()]
    actions = [np.array([1.0]), np.array([-2.0]), np.array([0.5]), np.array([2.0])]
    for a in actions:
        h, *_ = env.step(a.astype(np.float32))
        observations.append(h[3 * slot :].copy())
    # After 4 steps: slots hold (o1, a1), (o2, a2), (o3, a3), oldest first, then o4.
    slots = h[: 3 * slot].reshape(3, slot)
    for k, (o, a) in enumerate(zip(observations[1:4], actions[1:4], strict=True)):
        np.testing.assert_allclose(slots[k, :od], o)
        np.testing.assert_allclose(slots[k, od], a[0] / 2.0)  # scaled to [-1, 1]
        assert slots[k, -1] == 1.0
    np.testing.assert_allclose(h[3 * slot :], observations[4])
    # After one step only the newest slot is filled.
    h, _ = env.reset(seed=2)
    o0 = h[3 * slot :].copy()
    h, *_ = env.step(np.array([1.0], np.float32))
    slots = h[: 3 * slot].reshape(3, slot)
    assert np.all(slots[:2] == 0)
    np.testing.assert_allclose(slots[2], np.r_[o0, 0.5, 1.0])


def test_history_without_actions():
    env = HistoryObservation(gym.make("Pendulum-v1"), history=2, actions=False)
    h, _ = env.reset(seed=0)
    assert h.shape == (2 * 4 + 3,)


def test_own_v4_ids_make_no_deprecation_warning_but_gymnasium_is_left_alone():
    """-v4 is the recommended version: making our ids (and -v4 tasks through guidedrl)
    is silent, while Gymnasium's own notice for a user's gym.make("Hopper-v4") stays."""
    import subprocess
    import sys

    def run(code):
        return subprocess.run(
            [sys.executable, "-W", "default", "-c", f"import gymnasium as gym, guidedrl; {code}"],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip

    r = run(
        "gym.make('guidedrl/POMDP-Hopper-v4').reset(seed=0); "
        "guidedrl.envs.make('Walker2d-v4').reset(seed=0); "
        "from guidedrl.config import TrainConfig; TrainConfig(env='Swimmer-v4')"
    )
    assert r.returncode == 0 and "Warning" not in r.stderr, r.stderr
    r = run("gym.make('Hopper-v4')")
    assert r.returncode == 0 and "Hopper-v4 is out of date" in r.stderr

"""Load and act: ``guidedrl.load_policy`` gives one object for every algorithm, with
``act`` in the environment's units, Stable-Baselines3's ``predict`` (one observation or
a batch; SB3's own ``evaluate_policy`` runs on it), ``env_id`` and ``make_env``; the
recurrent policies are never silently given a reward of 0; ``import guidedrl`` does not
import JAX; ``TrainConfig.from_flags`` takes the CLI's flat names."""

import subprocess
import sys

import numpy as np
import pytest

import guidedrl
from guidedrl.config import ConfigError
from guidedrl.errors import GuidedRLError, PolicyFileError
from guidedrl.training import train
from guidedrl.training.evaluation import evaluate

# One worker for the module, so that its fixture's two runs train once (see test_export).
pytestmark = pytest.mark.xdist_group("deploy")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A finished tiny run of guided SAC (history 4) and of recurrent SAC (a small GRU,
    as test_export's: the default 128-unit one took ~60 % longer to train, for nothing
    that these tests read)."""
    from conftest import small_config, small_rnn

    root = tmp_path_factory.mktemp("deploy")
    fields = {"guided-sac": {}, "recurrent-sac": {"recurrent": small_rnn()}}
    return {
        algo: train(small_config(root / algo, algo=algo, **extra)) for algo, extra in fields.items()
    }


def episode(policy, env, seed, reward=True):
    """One deterministic episode through ``act``: (return, actions)."""
    obs, info = env.reset(seed=seed)
    policy.reset()
    total, actions, r = 0.0, [], None
    while True:
        a = policy.act(obs, info, reward=r if reward else None)
        actions.append(a)
        obs, r, term, trunc, info = env.step(a)
        total += float(r)
        if term or trunc:
            return total, np.array(actions)


@pytest.mark.parametrize("algo", ["guided-sac", "recurrent-sac"])
def test_load_policy_acts_in_env_units_and_matches_guidedrl_eval(runs, algo):
    policy = guidedrl.load_policy(runs[algo])
    assert isinstance(policy, guidedrl.DeployedPolicy)
    assert policy.env_id == "guidedrl/POMDP-Hopper-v4" and policy.algo == algo
    env = policy.make_env()
    total, actions = episode(policy, env, seed=5)
    low, high = env.action_space.low, env.action_space.high
    assert np.all(actions >= low) and np.all(actions <= high)
    # the evaluation the CLI and the training loop run is this very loop
    assert evaluate(policy, env, [5]).returns[0] == total
    # the file inside the run directory loads the same policy
    again = guidedrl.load_policy(runs[algo] / "policy.safetensors")
    assert episode(again, env, seed=5)[0] == total


def test_predict_is_sb3s_for_one_observation_and_a_batch(runs):
    policy = guidedrl.load_policy(runs["guided-sac"])
    envs = [policy.make_env() for _ in range(2)]
    obs = [e.reset(seed=s)[0] for e, s in zip(envs, (1, 2), strict=True)]
    single = [guidedrl.load_policy(runs["guided-sac"]) for _ in envs]
    start = np.ones(2, bool)
    for _ in range(20):  # the batch of two acts as two separate policies, history and all
        batch, state = policy.predict(np.stack(obs), episode_start=start)
        assert state is None and batch.shape == (2, policy.act_dim)
        for i in range(2):
            a, _ = single[i].predict(obs[i], deterministic=True)
            np.testing.assert_array_equal(batch[i], a)
            obs[i] = envs[i].step(a)[0]
        start = np.zeros(2, bool)
    with pytest.raises(GuidedRLError, match=r"state must be None"):
        policy.predict(np.stack(obs), state=np.zeros(3))
    with pytest.raises(GuidedRLError, match=r"expected an observation of shape \(11,\)"):
        policy.predict(np.zeros(5))


def test_sb3_evaluate_policy_runs_unchanged(runs):
    from stable_baselines3.common.evaluation import evaluate_policy

    policy = guidedrl.load_policy(runs["guided-sac"])
    env = policy.make_env()
    mean, std = evaluate_policy(policy, env, n_eval_episodes=2, deterministic=True)
    assert np.isfinite(mean) and np.isfinite(std)
    # deterministic=False samples the actor's exploration action, within bounds
    a, _ = policy.predict(env.reset(seed=0)[0], episode_start=np.ones(1), deterministic=False)
    b, _ = policy.predict(env.reset(seed=0)[0], episode_start=np.ones(1), deterministic=True)
    assert not np.array_equal(a, b)
    assert np.all(np.abs(a) <= env.action_space.high)


def test_a_recurrent_policy_is_never_given_a_silent_zero_reward(runs):
    policy = guidedrl.load_policy(runs["recurrent-sac"])
    assert policy.reads_reward
    env = policy.make_env()
    obs, _ = env.reset(seed=0)
    policy.reset()
    obs, r, *_ = env.step(policy.act(obs))  # the first step needs no reward
    with pytest.raises(GuidedRLError, match=r"reads the last reward r_\{t-1\}") as e:
        policy.act(obs)
    assert "\n" not in str(e.value)
    policy.observe_reward(r)  # either way of passing it works
    obs, r, *_ = env.step(policy.act(obs))
    policy.act(obs, reward=r)
    with pytest.raises(GuidedRLError, match="reads the last reward"):
        policy.predict(obs)  # SB3's predict has no reward: observe_reward between calls
    # a reward that is not a number of the right count is refused by name
    with pytest.raises(GuidedRLError, match=r"expected 1 finite reward\(s\), got nan"):
        policy.observe_reward(float("nan"))
    # the reward matters: given, it changes the actions (so 0 would be a silent error)
    env2 = policy.make_env()
    zero = guidedrl.load_policy(runs["recurrent-sac"])
    _, given = episode(policy, env2, seed=3)
    o, _ = env2.reset(seed=3)
    zero.reset()
    acts = []
    for _ in range(len(given)):
        acts.append(zero.act(o, reward=0.0))
        o, _, term, trunc, _ = env2.step(acts[-1])
        if term or trunc:
            break
    assert not np.allclose(np.array(acts), given[: len(acts)])


def test_bad_input_is_one_line(runs, tmp_path):
    policy = guidedrl.load_policy(runs["guided-sac"])
    policy.reset()
    with pytest.raises(GuidedRLError, match="non-finite entries"):
        policy.act(np.full(11, np.nan))
    with pytest.raises(GuidedRLError, match=r"shape \(11,\), got \(3,\)"):
        policy.act(np.zeros(3))
    with pytest.raises(GuidedRLError, match="has no policy.safetensors"):
        guidedrl.load_policy(tmp_path)
    (tmp_path / "x.safetensors").write_bytes(b"not a file")
    with pytest.raises(PolicyFileError, match="not a valid safetensors file"):
        guidedrl.load_policy(tmp_path / "x.safetensors")


def test_import_guidedrl_does_not_import_jax():
    code = (
        "import sys, guidedrl; guidedrl.TrainConfig, guidedrl.load_policy, guidedrl.make;"
        "print('jax' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr
    assert guidedrl.train is train
    with pytest.raises(AttributeError, match="no attribute 'trian'"):
        guidedrl.trian  # noqa: B018


def test_from_flags_takes_flat_cli_names():
    cfg = guidedrl.TrainConfig.from_flags(
        algo="guided-sac", tune_alpha=True, imitation="none", steps=5000, hidden_sizes=[16]
    )
    assert cfg.sac.tune_alpha and cfg.guided.imitation == "none"
    assert (cfg.steps, cfg.hidden_sizes) == (5000, (16,))
    assert guidedrl.TrainConfig.from_flags(**{"start-steps": 7}).start_steps == 7
    with pytest.raises(ConfigError, match=r"applies to --algo guided-sac, not --algo sac"):
        guidedrl.TrainConfig.from_flags(algo="sac", imitation="none")
    with pytest.raises(ConfigError, match=r"unknown flag 'tune_alpa'; did you mean tune_alpha"):
        guidedrl.TrainConfig.from_flags(tune_alpa=True)
    with pytest.raises(ConfigError, match=r"--actor-lr must be a positive number, got -1"):
        guidedrl.TrainConfig.from_flags(actor_lr=-1)

"""SAC and TD3: targets by hand on a tiny batch, losses that go down, one compile."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import random_batch

from guidedrl.algos import Settings
from guidedrl.algos.base import critic_mse, soft_td_target, td_target, temperature_loss
from guidedrl.algos.sac import SAC
from guidedrl.algos.td3 import TD3
from guidedrl.config import SACConfig, TD3Config


def tiny_batch(rng, n=4, x_dim=3, a_dim=2, lead=()):
    terminated = (rng.random(lead + (n,)) < 0.5).astype(np.float32)
    return random_batch(rng, n, x_dim, x_dim, a_dim, lead, terminated)


def np_mlp(params, x):
    """The twin critic's MLP in NumPy: params with a leading axis of 2."""
    n = len([k for k in params if k.startswith("hidden_")])
    h = x
    for i in range(n):
        h = np.maximum(h @ params[f"hidden_{i}"]["kernel"] + params[f"hidden_{i}"]["bias"], 0)
    return h @ params["out"]["kernel"] + params["out"]["bias"]


def np_twin_q(critic, x, a):
    p = jax.device_get(critic)["params"]["q"]
    xa = np.concatenate([x, a], -1)
    return np.stack([np_mlp(jax.tree.map(lambda v, i=i: v[i], p), xa)[:, 0] for i in range(2)])


def test_soft_and_td3_backups_by_hand():
    r = jnp.array([1.0, -2.0])
    d = jnp.array([0.0, 1.0])
    next_q = jnp.array([[3.0, 5.0], [4.0, 1.0]])  # min over critics: [3, 1]
    logp = jnp.array([0.5, -1.0])
    # y = r + 0.9 (1 - d) (min Q - 0.2 logp)
    np.testing.assert_allclose(
        soft_td_target(r, d, 0.9, next_q, 0.2, logp), [1.0 + 0.9 * (3.0 - 0.1), -2.0]
    )
    np.testing.assert_allclose(td_target(r, d, 0.9, next_q), [1.0 + 0.9 * 3.0, -2.0])
    q = jnp.array([[1.0, 2.0], [0.0, 0.0]])
    y = jnp.array([0.0, 1.0])
    # (1^2 + 1^2) / 2 + (0 + 1) / 2
    np.testing.assert_allclose(critic_mse(q, y), 1.5)
    # d/dlog_alpha of -log_alpha * (logp + H*) = -(mean(logp) + H*)
    g = jax.grad(temperature_loss)(jnp.float32(0.0), logp, -2.0)
    np.testing.assert_allclose(g, -(np.mean([0.5, -1.0]) - 2.0))


def test_sac_target_on_tiny_batch_matches_numpy():
    sac = SAC(Settings(gamma=0.9, hidden_sizes=(8, 8)), SACConfig(), 2)
    st = sac.init(jax.random.key(0), 3, 3)
    b = tiny_batch(np.random.default_rng(0))
    key = jax.random.key(7)
    y = np.asarray(sac.critic_target(st, b, key))
    # By hand: the same reparameterised sample, the target critics in NumPy.
    mean, log_std = sac.core.actor_net.apply(st.actor, b.next_history)
    eps = np.asarray(jax.random.normal(key, mean.shape))
    u = np.asarray(mean) + np.exp(np.asarray(log_std)) * eps
    a2 = np.tanh(u)
    gauss = (-0.5 * eps**2 - np.asarray(log_std) - 0.5 * np.log(2 * np.pi)).sum(-1)
    logp = gauss - np.log(1 - a2**2 + 1e-12).sum(-1)  # naive formula, fine for small |u|
    q = np_twin_q(st.critic_target, b.next_history, a2).min(0)
    expect = b.reward + 0.9 * (1 - b.terminated) * (q - 0.2 * logp)
    np.testing.assert_allclose(y, expect, rtol=1e-4, atol=1e-4)


def test_td3_target_on_tiny_batch_matches_numpy():
    settings = Settings(gamma=0.8, hidden_sizes=(8,))
    td3 = TD3(settings, TD3Config(target_noise=0.0), 2)
    st = td3.init(jax.random.key(0), 3, 3)
    b = tiny_batch(np.random.default_rng(1))
    y = np.asarray(td3.critic_target(st, b, jax.random.key(0)))
    p = jax.device_get(st.actor_target)["params"]["mlp"]
    a2 = np.tanh(np_mlp(p, b.next_history))
    q = np_twin_q(st.critic_target, b.next_history, a2).min(0)
    np.testing.assert_allclose(y, b.reward + 0.8 * (1 - b.terminated) * q, rtol=1e-5, atol=1e-5)
    # With smoothing noise the noise is clipped to +-0.5 and the action to [-1, 1]
    # (Fujimoto et al. eq. 14): the same numbers by hand, from the same key.
    noisy = TD3(settings, TD3Config(target_noise=10.0, noise_clip=0.5), 2)
    key = jax.random.key(3)
    y2 = np.asarray(noisy.critic_target(st, b, key))
    mu = np.tanh(np_mlp(p, b.next_history))
    eps = np.asarray(jax.random.normal(key, mu.shape))
    assert np.abs(10.0 * eps).max() > 0.5  # the clip is exercised
    a_noisy = np.clip(mu + np.clip(10.0 * eps, -0.5, 0.5), -1.0, 1.0)
    q2 = np_twin_q(st.critic_target, b.next_history, a_noisy).min(0)
    expect = b.reward + 0.8 * (1 - b.terminated) * q2
    np.testing.assert_allclose(y2, expect, rtol=1e-5, atol=1e-5)
    unclipped = np.clip(mu + 10.0 * eps, -1.0, 1.0)
    q3 = np_twin_q(st.critic_target, b.next_history, unclipped).min(0)
    assert not np.allclose(y2, b.reward + 0.8 * (1 - b.terminated) * q3, atol=1e-3)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_update_compiles_once_and_reduces_critic_loss(algo):
    settings = Settings(hidden_sizes=(32, 32), critic_lr=3e-3)
    agent = SAC(settings, SACConfig(), 2) if algo == "sac" else TD3(settings, TD3Config(), 2)
    st = agent.init(jax.random.key(0), 3, 3)
    rng = np.random.default_rng(0)
    fixed = tiny_batch(rng, n=8, lead=(10,))
    fixed = fixed._replace(terminated=np.ones_like(fixed.terminated))  # y = r: a fixed target
    losses = []
    for _ in range(20):
        st, m = agent.update(st, fixed)
        losses.append(float(m["critic_loss"]))
    assert losses[-1] < 0.5 * losses[0]
    assert agent.update._cache_size() == 1
    assert int(st.step) == 200
    assert st.step.dtype == jnp.int32


def test_td3_actor_moves_only_on_delayed_steps():
    td3 = TD3(Settings(hidden_sizes=(8,)), TD3Config(policy_delay=3), 1)
    st = td3.init(jax.random.key(0), 3, 3)
    rng = np.random.default_rng(0)
    before = jax.device_get(st.actor)
    st, _ = td3.update(st, tiny_batch(rng, a_dim=1, lead=(2,)))  # critic steps 1, 2
    same = jax.tree.map(np.array_equal, before, jax.device_get(st.actor))
    assert all(jax.tree.leaves(same))
    st, m = td3.update(st, tiny_batch(rng, a_dim=1, lead=(1,)))  # step 3: actor moves
    moved = jax.tree.map(np.array_equal, before, jax.device_get(st.actor))
    assert not all(jax.tree.leaves(moved))
    assert np.isfinite(float(m["actor_loss"]))


def test_sac_tuned_temperature_moves_toward_target_entropy():
    settings = Settings(hidden_sizes=(8,), actor_lr=1e-9)
    sac = SAC(settings, SACConfig(tune_alpha=True, alpha_lr=0.05, target_entropy=-50.0), 2)
    st = sac.init(jax.random.key(0), 3, 3)
    # Entropy of the initial policy (~ +1) is far above -50: alpha must shrink.
    st, m = sac.update(st, tiny_batch(np.random.default_rng(0), lead=(20,)))
    assert float(jnp.exp(st.log_alpha)) < 0.2 * 0.5
    fixed = SAC(settings, SACConfig(), 2)
    st = fixed.init(jax.random.key(0), 3, 3)
    st, _ = fixed.update(st, tiny_batch(np.random.default_rng(0), lead=(20,)))
    np.testing.assert_allclose(float(jnp.exp(st.log_alpha)), 0.2, rtol=1e-6)


def test_temperature_can_wait_for_the_end_of_random_actions():
    """--tune-alpha-from start-steps: alpha holds still for the gradient steps taken while
    actions are uniform random (their entropy is not the policy's), then moves."""
    from guidedrl.algos import tune_from
    from guidedrl.config import TrainConfig

    cfg = TrainConfig(env="Pendulum-v1", sac=SACConfig(tune_alpha_from="start-steps"))
    # Update phases at t = 1,000, 1,050, ..., 10,000: 181 phases of 50 gradient steps.
    assert tune_from(cfg) == 181 * 50
    assert tune_from(TrainConfig(env="Pendulum-v1")) == 0
    sac = SAC(
        Settings(hidden_sizes=(8,)),
        SACConfig(tune_alpha=True, alpha_lr=0.05, target_entropy=-50.0),
        2,
        tune_from=30,
    )
    st = sac.init(jax.random.key(0), 3, 3)
    st, _ = sac.update(st, tiny_batch(np.random.default_rng(0), lead=(20,)))  # steps 0-19
    assert float(jnp.exp(st.log_alpha)) == pytest.approx(0.2, rel=1e-6)
    st, _ = sac.update(st, tiny_batch(np.random.default_rng(1), lead=(20,)))  # 20-39
    assert float(jnp.exp(st.log_alpha)) < 0.2 * 0.9


def test_target_entropy_scale_sets_the_same_target_for_every_tuned_algorithm():
    """--target-entropy-scale k: target -k dim(A) nats for SAC, asymmetric, guided and
    recurrent SAC alike; --target-entropy stays absolute, and the two do not mix."""
    from guidedrl.algos.guided_sac import GuidedSAC
    from guidedrl.algos.recurrent_sac import RecurrentSAC
    from guidedrl.algos.sac import AsymmetricSAC
    from guidedrl.config import ConfigError, GuidedSACConfig, RecurrentConfig

    settings = Settings(hidden_sizes=(8,))
    for act_dim in (1, 6):
        for sac in (SACConfig(target_entropy_scale=0.5), SACConfig(target_entropy=-0.5 * act_dim)):
            made = (
                SAC(settings, sac, act_dim),
                AsymmetricSAC(settings, sac, act_dim),
                GuidedSAC(settings, sac, GuidedSACConfig(), act_dim),
                RecurrentSAC(settings, sac, RecurrentConfig(), act_dim),
            )
            assert [a.core.target_entropy for a in made] == [-0.5 * act_dim] * 4
        assert SAC(settings, SACConfig(), act_dim).core.target_entropy == -act_dim
    with pytest.raises(ConfigError, match="not both"):
        SACConfig(target_entropy=-3.0, target_entropy_scale=0.5)
    with pytest.raises(ConfigError, match="--target-entropy-scale must be a positive number"):
        SACConfig(target_entropy_scale=0.0)
    # A fixed temperature has no target: the flag would be read by nothing.
    from guidedrl.config import TrainConfig

    for algo in ("sac", "asym-sac"):
        with pytest.raises(ConfigError, match="need --tune-alpha"):
            TrainConfig(algo=algo, sac=SACConfig(target_entropy_scale=0.5))
    TrainConfig(algo="sac", sac=SACConfig(tune_alpha=True, target_entropy_scale=0.5))

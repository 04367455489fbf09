"""Squashed Gaussian, twin critic, and the NumPy policy's agreement with Flax."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import norm

from guidedrl.networks import (
    DeterministicActor,
    GaussianActor,
    TwinCritic,
    first_q,
    squashed_gaussian_log_prob,
    squashed_gaussian_sample,
)
from guidedrl.policy import Policy, PolicyInput


def numerical_log_density(a, mean, std, h=1e-6):
    """log p(a) of a = tanh(u), u ~ N(mean, std), by differentiating the CDF numerically."""
    cdf = lambda x: norm.cdf((np.arctanh(x) - mean) / std)  # noqa: E731
    return np.log((cdf(a + h) - cdf(a - h)) / (2 * h))


@pytest.mark.parametrize("mean,log_std", [(0.0, 0.0), (0.7, -1.0), (-1.5, 0.5)])
def test_squashed_log_prob_matches_numerical_density(mean, log_std):
    u = np.array([-2.0, -0.3, 0.0, 0.4, 1.7])
    a = np.tanh(u)
    ours = squashed_gaussian_log_prob(
        jnp.asarray(u)[:, None], jnp.full((5, 1), mean), jnp.full((5, 1), log_std)
    )
    ref = numerical_log_density(a, mean, np.exp(log_std))
    np.testing.assert_allclose(np.asarray(ours), ref, rtol=2e-4, atol=2e-4)


def test_squashed_log_prob_sums_over_dims_and_stays_finite():
    u = jnp.array([[30.0, -30.0]])  # 1 - tanh(u)^2 underflows here
    lp = squashed_gaussian_log_prob(u, jnp.zeros((1, 2)), jnp.zeros((1, 2)))
    assert np.isfinite(np.asarray(lp)).all()
    one = squashed_gaussian_log_prob(u[:, :1], jnp.zeros((1, 1)), jnp.zeros((1, 1)))
    two = squashed_gaussian_log_prob(u[:, 1:], jnp.zeros((1, 1)), jnp.zeros((1, 1)))
    np.testing.assert_allclose(np.asarray(lp), np.asarray(one + two), rtol=1e-6)


def test_sample_is_reparameterised_and_in_bounds():
    mean, log_std = jnp.zeros((1000, 2)), jnp.zeros((1000, 2))
    a, lp = squashed_gaussian_sample(jax.random.key(0), mean, log_std)
    assert a.shape == (1000, 2) and lp.shape == (1000,)
    assert float(jnp.abs(a).max()) <= 1.0
    g = jax.grad(lambda m: squashed_gaussian_sample(jax.random.key(0), m, log_std)[0].sum())(mean)
    assert float(jnp.abs(g).sum()) > 0


def test_twin_critic_has_two_independent_heads():
    net = TwinCritic((8, 8))
    p = net.init(jax.random.key(0), jnp.zeros((1, 3)), jnp.zeros((1, 2)))
    k = p["params"]["q"]["hidden_0"]["kernel"]
    assert k.shape == (2, 5, 8)
    assert not np.allclose(k[0], k[1])
    q = net.apply(p, jnp.ones((4, 3)), jnp.ones((4, 2)))
    assert q.shape == (2, 4) and not np.allclose(q[0], q[1])


def test_first_critic_alone_matches_the_twin_output():
    net = TwinCritic((8, 8))
    p = net.init(jax.random.key(0), jnp.zeros((1, 3)), jnp.zeros((1, 2)))
    x, a = (
        jax.random.normal(jax.random.key(1), (6, 3)),
        jax.random.normal(jax.random.key(2), (6, 2)),
    )
    np.testing.assert_allclose(first_q(net, p, x, a), net.apply(p, x, a)[0], rtol=1e-6)
    # and the gradient with respect to the action (TD3's actor loss) is Q_1's alone
    g1 = jax.grad(lambda a: first_q(net, p, x, a).sum())(a)
    g = jax.grad(lambda a: net.apply(p, x, a)[0].sum())(a)
    np.testing.assert_allclose(g1, g, rtol=1e-5, atol=1e-7)


def test_numpy_policy_matches_flax_gaussian():
    net = GaussianActor((16, 16), 3)
    x = np.random.default_rng(0).standard_normal((7, 5)).astype(np.float32)
    p = net.init(jax.random.key(1), x)
    mean, log_std = net.apply(p, x)
    pol = Policy(
        "gaussian", jax.device_get(p), PolicyInput("observation", 5, 3), -np.ones(3), np.ones(3)
    )
    np.testing.assert_allclose(pol.act(x), np.tanh(np.asarray(mean)), rtol=1e-5, atol=1e-6)
    # Exploration uses the same std: reproduce it with the same generator.
    eps = np.random.default_rng(3).standard_normal((7, 3)).astype(np.float32)
    ref = np.tanh(np.asarray(mean) + np.exp(np.asarray(log_std)) * eps)
    np.testing.assert_allclose(pol.explore(x, np.random.default_rng(3)), ref, rtol=1e-5, atol=1e-6)


def test_numpy_policy_matches_flax_deterministic():
    net = DeterministicActor((16,), 2)
    x = np.random.default_rng(0).standard_normal((4, 6)).astype(np.float32)
    p = net.init(jax.random.key(1), x)
    pol = Policy(
        "deterministic",
        jax.device_get(p),
        PolicyInput("observation", 6, 2),
        -np.ones(2),
        np.ones(2),
        act_noise=0.0,
    )
    np.testing.assert_allclose(pol.act(x), np.asarray(net.apply(p, x)), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(pol.explore(x, np.random.default_rng(0)), pol.act(x), atol=1e-7)


def test_action_scaling_to_env_bounds():
    pol = Policy(
        "deterministic",
        {
            "hidden_0": {"kernel": np.zeros((1, 1)), "bias": np.zeros(1)},
            "out": {"kernel": np.zeros((1, 2)), "bias": np.zeros(2)},
        },
        PolicyInput("observation", 1, 2),
        np.array([-2.0, 0.0]),
        np.array([2.0, 1.0]),
    )
    np.testing.assert_allclose(pol.to_env(np.array([-1.0, 1.0])), [-2.0, 1.0])
    np.testing.assert_allclose(pol.to_env(np.array([0.0, 0.0])), [0.0, 0.5])

"""Flax networks: MLPs, the squashed-Gaussian and deterministic actors, the twin critic.

Layer names are explicit (``hidden_0``, ..., ``mean``, ``log_std``, ``out``) because the
deployable policy (:mod:`guidedrl.policy`) re-implements the actor forward pass in NumPy
from the same parameter names.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from guidedrl.policy import LOG_STD_MAX, LOG_STD_MIN  # Spinning Up's clip of the log-std

_LOG2 = 0.6931471805599453


def hidden_layers(x: jax.Array, hidden_sizes: Sequence[int]) -> jax.Array:
    """The ReLU layers ``hidden_0, hidden_1, ...``, called inside a compact module (they
    become its submodules, with these names)."""
    for i, width in enumerate(hidden_sizes):
        x = nn.relu(nn.Dense(width, name=f"hidden_{i}")(x))
    return x


class MLP(nn.Module):
    """ReLU MLP with a linear output layer; with ``features``, ``(output, last hidden
    layer)`` (the same parameters either way)."""

    hidden_sizes: Sequence[int]
    out_dim: int
    features: bool = False

    @nn.compact
    def __call__(self, x: jax.Array):
        h = hidden_layers(x, self.hidden_sizes)
        out = nn.Dense(self.out_dim, name="out")(h)
        return (out, h) if self.features else out


class GaussianActor(nn.Module):
    """Outputs the mean and clipped log-std of the pre-squash Gaussian ``u``; ``a = tanh(u)``."""

    hidden_sizes: Sequence[int]
    act_dim: int

    @nn.compact
    def __call__(self, x: jax.Array, features: bool = False):
        """``(mean, log_std)``; with ``features``, also the trunk's output (the last
        hidden layer, which a belief head reads: :mod:`guidedrl.algos.belief`)."""
        x = hidden_layers(x, self.hidden_sizes)
        mean = nn.Dense(self.act_dim, name="mean")(x)
        log_std = jnp.clip(nn.Dense(self.act_dim, name="log_std")(x), LOG_STD_MIN, LOG_STD_MAX)
        return (mean, log_std, x) if features else (mean, log_std)


class DeterministicActor(nn.Module):
    """``a = tanh(MLP(x))`` in [-1, 1] (TD3). Its layers sit under ``mlp/`` (the name of
    every TD3 checkpoint since 0.1); the NumPy policy reads them without that prefix."""

    hidden_sizes: Sequence[int]
    act_dim: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        return jnp.tanh(MLP(self.hidden_sizes, self.act_dim, name="mlp")(x))


class TwinCritic(nn.Module):
    """Two Q-networks as one module: parameters carry a leading axis of size 2.

    Returns ``(2, batch)`` Q-values; callers take ``min(axis=0)`` for the clipped double-Q.
    With ``features`` (the same parameters), also each Q-network's trunk output, ``(2,
    batch, width)``: what a belief head on the critic reads (:mod:`guidedrl.algos.belief`).
    """

    hidden_sizes: Sequence[int]
    features: bool = False

    @nn.compact
    def __call__(self, x: jax.Array, action: jax.Array) -> jax.Array:
        batched = nn.vmap(
            MLP,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=None,
            out_axes=0,
            axis_size=2,
        )
        net = batched(self.hidden_sizes, 1, features=self.features, name="q")
        out = net(jnp.concatenate([x, action], axis=-1))
        if self.features:
            q, h = out
            return q[..., 0], h
        return out[..., 0]


def first_q(critic: TwinCritic, params, x: jax.Array, action: jax.Array) -> jax.Array:
    """``Q_1(x, action)`` alone, shape ``(batch,)``: the same numbers as
    ``critic.apply(params, x, action)[0]`` at half the cost (TD3's actor loss reads only
    Q_1; slicing the twin output afterwards still computes, and differentiates, both)."""
    first = jax.tree.map(lambda p: p[0], params["params"]["q"])
    q = MLP(critic.hidden_sizes, 1).apply({"params": first}, jnp.concatenate([x, action], -1))
    return q[..., 0]


def squashed_gaussian_sample(
    key: jax.Array, mean: jax.Array, log_std: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Reparameterised sample ``a = tanh(mean + std * eps)`` and its log-probability.

    The tanh change of variables (Haarnoja et al. 2018, appendix C, eq. 21) subtracts
    ``sum log(1 - tanh(u)^2)``; written as ``2 (log 2 - u - softplus(-2u))`` it stays
    finite when ``|u|`` is large, where ``1 - tanh(u)^2`` underflows to 0 (Spinning Up).
    """
    std = jnp.exp(log_std)
    u = mean + std * jax.random.normal(key, mean.shape, mean.dtype)
    return jnp.tanh(u), squashed_gaussian_log_prob(u, mean, log_std)


def squashed_gaussian_log_prob(u: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """log pi(tanh(u)) for the pre-squash value ``u``, summed over action dimensions."""
    z = (u - mean) * jnp.exp(-log_std)
    gauss = -0.5 * z**2 - log_std - 0.5 * jnp.log(2.0 * jnp.pi)
    correction = 2.0 * (_LOG2 - u - jax.nn.softplus(-2.0 * u))
    return jnp.sum(gauss - correction, axis=-1)

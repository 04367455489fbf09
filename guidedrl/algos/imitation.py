"""The pure losses of guided SAC's imitation and of its remedies (tested on hand-computed
values, ``tests/test_remedies.py``): the divergences ``D(pi_f, pi_g)`` of the published
update, ADVISOR's per-sample weight, COSIL's dual step for the imitation weight, GPO's
trust-region term and TGRL's multiplier step. The objects that use them are in
:mod:`guidedrl.algos.signals` and :mod:`guidedrl.algos.guided_sac`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def mse_imitation(mean_f, log_std_f, mean_g, log_std_g) -> jax.Array:
    """Mean squared error of the two deterministic actions ``tanh(mean)`` (at most 4)."""
    return jnp.mean((jnp.tanh(mean_f) - jnp.tanh(mean_g)) ** 2)


def kl_imitation(mean_f, log_std_f, mean_g, log_std_g) -> jax.Array:
    """Closed-form ``KL(N_f || N_g)`` of the pre-squash diagonal Gaussians, batch mean."""
    var_f, var_g = jnp.exp(2 * log_std_f), jnp.exp(2 * log_std_g)
    kl = log_std_g - log_std_f + (var_f + (mean_f - mean_g) ** 2) / (2 * var_g) - 0.5
    return jnp.mean(jnp.sum(kl, axis=-1))


IMITATION = {"mse": mse_imitation, "kl": kl_imitation}


def mse_per_sample(mean_f, log_std_f, mean_g, log_std_g) -> jax.Array:
    """:func:`mse_imitation` of each sample, ``(B,)``: mean over action dimensions."""
    return jnp.mean((jnp.tanh(mean_f) - jnp.tanh(mean_g)) ** 2, axis=-1)


def kl_per_sample(mean_f, log_std_f, mean_g, log_std_g) -> jax.Array:
    """:func:`kl_imitation` of each sample, ``(B,)``: sum over action dimensions."""
    var_f, var_g = jnp.exp(2 * log_std_f), jnp.exp(2 * log_std_g)
    kl = log_std_g - log_std_f + (var_f + (mean_f - mean_g) ** 2) / (2 * var_g) - 0.5
    return jnp.sum(kl, axis=-1)


PER_SAMPLE = {"mse": mse_per_sample, "kl": kl_per_sample}


def advisor_weight(mean_aux, mean_g, kappa: float, floor: float = 0.0) -> jax.Array:
    """ADVISOR's per-sample weight ``exp(-kappa mean_d (tanh mu_aux - tanh mu_g)^2)``, 0
    below ``floor``, detached: near 1 where a history-only imitator matches the guide,
    near 0 where it cannot."""
    miss = jnp.mean((jnp.tanh(mean_aux) - jnp.tanh(mean_g)) ** 2, axis=-1)
    w = jnp.exp(-kappa * miss)
    return jax.lax.stop_gradient(jnp.where(w < floor, 0.0, w))


def imitation_weight_loss(log_beta, divergence, target) -> jax.Array:
    """COSIL's dual step for ``beta``, written as our temperature's: ``-log_beta (D -
    target)`` with ``D`` detached, so gradient descent raises ``beta`` while ``D >
    target``."""
    return -log_beta * jax.lax.stop_gradient(divergence - target)


def gaussian_kl_mean(mean_p, log_std_p, mean_q, log_std_q) -> jax.Array:
    """``KL(N_p || N_q)`` of diagonal Gaussians per sample, ``(B,)``: mean over action
    dimensions (GPO's ``kl_divergence``)."""
    var_p, var_q = jnp.exp(2 * log_std_p), jnp.exp(2 * log_std_q)
    kl = log_std_q - log_std_p + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5
    return jnp.mean(kl, axis=-1)


def gaussian_log_ratio(u, mean_p, log_std_p, mean_q, log_std_q) -> jax.Array:
    """``log N_p(u) - log N_q(u)`` summed over action dimensions: the log-ratio of two
    squashed Gaussians at ``tanh(u)`` (the tanh corrections cancel)."""
    zp = (u - mean_p) * jnp.exp(-log_std_p)
    zq = (u - mean_q) * jnp.exp(-log_std_q)
    return jnp.sum(-0.5 * zp**2 - log_std_p + 0.5 * zq**2 + log_std_q, axis=-1)


def trust_region_loss(u, mean_g, log_std_g, mean_f, log_std_f, eps: float):
    """GPO's backtracking term of the guide: ``KL(pi_g || stop-grad pi_f)`` on the samples
    whose log-ratio at ``u`` leaves ``[log(1 - eps), log(1 + eps)]``, averaged over the
    whole batch; returns the loss and the fraction of samples outside."""
    mean_f, log_std_f = jax.lax.stop_gradient((mean_f, log_std_f))
    ratio = jax.lax.stop_gradient(gaussian_log_ratio(u, mean_g, log_std_g, mean_f, log_std_f))
    outside = (ratio > jnp.log1p(eps)) | (ratio < jnp.log1p(-eps))
    m = outside.astype(mean_g.dtype)
    return jnp.mean(m * gaussian_kl_mean(mean_g, log_std_g, mean_f, log_std_f)), jnp.mean(m)


def tgrl_weight_update(
    beta: float, control_return: float, reference_return: float, step: float
) -> float:
    """TGRL's multiplier step: ``beta + step`` when the control actor's return beats the
    reference's, else ``beta - step``; never below 0."""
    return max(0.0, beta + step if control_return > reference_return else beta - step)

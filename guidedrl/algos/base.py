"""What every algorithm shares: the batch it learns from, its interface, and the losses.

An algorithm owns its networks, losses and optimisers, and exposes one jitted
``update(agent, batches) -> (agent, metrics)`` that runs ``G`` gradient steps in a
``lax.scan`` over a ``(G, B, ...)`` stack of batches sampled once in NumPy. The acting
policy is separate (:mod:`guidedrl.policy`): the loop asks an algorithm only for the
deployable actor's parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp
import optax

from guidedrl.inputs import Source


class Batch(NamedTuple):
    """Transitions as arrays with leading ``(G, B)`` (or ``(B,)``) axes.

    ``history``/``next_history`` are the flat histories ``h_t``/``h_{t+1}`` (``o_t`` and
    ``o_{t+1}`` when H = 0). ``state``/``next_state`` are the privileged full states.
    ``action`` is in [-1, 1]; ``terminated`` is 1.0 only for a true terminal state
    (never for time-limit truncation, which bootstraps). :meth:`Source.select
    <guidedrl.inputs.Source.select>` picks a network's input from it.
    """

    history: Any
    action: Any
    reward: Any
    next_history: Any
    terminated: Any
    state: Any
    next_state: Any


@dataclass(frozen=True)
class Settings:
    """What every algorithm reads besides its own section: discount, polyak rate, learning
    rates and network widths (jaxrl_m's ``create_learner(..., discount, tau)``). Built
    from a :class:`~guidedrl.config.TrainConfig` by :func:`guidedrl.algos.make_algorithm`,
    or directly in a unit test, which then needs no environment id or output directory."""

    gamma: float = 0.99
    tau: float = 0.005
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    hidden_sizes: tuple[int, ...] = (256, 256)


class Algorithm(Protocol):
    """The contract between an algorithm and the training loop."""

    name: str
    policy_kind: str  # "gaussian" (SAC family) or "deterministic" (TD3)
    actor_names: tuple[str, ...]  # acting policies; the first is the deployed control actor
    metric_names: tuple[str, ...]

    actor_inputs: tuple[Source, ...]  # what each acting policy reads

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> Any:
        """A fresh agent (every network, optimiser state, temperature and PRNG key) for
        inputs ``history_dim`` (``h_t``) and ``state_dim`` (``s_t``) wide."""
        ...

    def update(self, agent: Any, batches: Batch) -> tuple[Any, dict[str, jax.Array]]: ...

    def actor_params(self, agent: Any) -> list[Any]:
        """Parameters of each acting policy, in :attr:`actor_names` order."""
        ...


# --- losses, as small pure functions (tested on hand-computed fixtures) -------------


def clipped_double_q(q: jax.Array) -> jax.Array:
    """``min_i Q_i`` over the leading critic axis (Fujimoto et al. 2018, eq. 10)."""
    return jnp.min(q, axis=0)


def soft_td_target(reward, terminated, gamma, next_q, alpha, next_logp) -> jax.Array:
    """Soft Bellman backup ``r + gamma (1 - d) (min_i Q'_i - alpha log pi(a'|s'))``.

    Haarnoja et al. 2018 (SAC v2), eq. 3 with the clipped double-Q of eq. 10 in TD3.
    """
    return reward + gamma * (1.0 - terminated) * (clipped_double_q(next_q) - alpha * next_logp)


def td_target(reward, terminated, gamma, next_q) -> jax.Array:
    """TD3 backup ``r + gamma (1 - d) min_i Q'_i(s', a')`` (Fujimoto et al. 2018, eq. 15)."""
    return reward + gamma * (1.0 - terminated) * clipped_double_q(next_q)


def critic_mse(q: jax.Array, target: jax.Array) -> jax.Array:
    """Sum over the twin critics of the mean squared TD error (Spinning Up's loss_q)."""
    return jnp.sum(jnp.mean((q - jax.lax.stop_gradient(target)) ** 2, axis=-1))


def sac_actor_loss(alpha, logp, q) -> jax.Array:
    """``E[alpha log pi(a~|s) - min_i Q_i(s, a~)]`` (Haarnoja et al. 2018, eq. 7)."""
    return jnp.mean(alpha * logp - clipped_double_q(q))


def temperature_loss(log_alpha, logp, target_entropy) -> jax.Array:
    """``-log(alpha) E[log pi + target_entropy]`` (Haarnoja et al. 2018b, eq. 18; SB3 form)."""
    return -jnp.mean(log_alpha * jax.lax.stop_gradient(logp + target_entropy))


def temperature_step(tx, log_alpha, alpha_opt, loss_fn, *logps):
    """One Adam step of ``log_alpha`` on ``loss_fn(log_alpha, *logps)``."""
    grad = jax.grad(loss_fn)(log_alpha, *logps)
    return adam_step(tx, log_alpha, alpha_opt, grad)


def polyak(target, online, tau):
    """``target <- (1 - tau) target + tau online`` over a whole parameter tree."""
    return optax.incremental_update(online, target, tau)


def adam_step(tx: optax.GradientTransformation, params, opt_state, grads):
    updates, opt_state = tx.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state


def scan_gradient_steps(gradient_step, agent, batches: Batch):
    """Run ``gradient_step`` over the leading ``G`` axis of ``batches`` in one ``lax.scan``;
    the metrics are averaged over the G steps (NaN entries, such as TD3's actor loss on
    critic-only steps, are skipped)."""
    agent, metrics = jax.lax.scan(gradient_step, agent, batches)
    return agent, jax.tree.map(lambda m: jnp.nanmean(m, axis=0), metrics)


def copy_tree(tree):
    """A real copy, so target parameters never alias (or get donated with) the online ones."""
    return jax.tree.map(jnp.array, tree)


class SequenceBatch(NamedTuple):
    """Windows of ``L`` consecutive steps, arrays with leading ``(G, B, L)`` (or
    ``(B, L)``) axes, for recurrent algorithms.

    Step ``t`` of a window holds ``obs`` ``o_t``, ``prev_action``/``prev_reward``
    ``a_{t-1}``/``r_{t-1}`` (zero at an episode's first step), ``action`` ``a_t``,
    ``reward`` ``r_t``, ``next_obs`` ``o_{t+1}`` and ``terminated`` (1.0 only for a true
    terminal state; truncation bootstraps). ``mask`` is 1.0 for the steps of the window's
    own episode and 0.0 for earlier steps of another episode (zero padding).
    """

    obs: Any
    prev_action: Any
    prev_reward: Any
    action: Any
    reward: Any
    next_obs: Any
    terminated: Any
    mask: Any


def masked_mean(x: jax.Array, mask: jax.Array) -> jax.Array:
    """Mean of ``x`` over the entries where ``mask`` is 1 (0 if there are none)."""
    return jnp.sum(x * mask) / jnp.maximum(jnp.sum(mask), 1.0)

"""What every algorithm shares: its interface and the losses (the batch it learns from,
:class:`~guidedrl.batches.Batch`, is imported here from :mod:`guidedrl.batches`).

An algorithm owns its networks, losses and optimisers, and exposes one jitted
``update(agent, batches) -> (agent, metrics)`` that runs ``G`` gradient steps in a
``lax.scan`` over a ``(G, B, ...)`` stack of batches sampled once in NumPy. The acting
policy is separate (:mod:`guidedrl.policy`): the loop asks an algorithm only for the
deployable actor's parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from guidedrl.batches import Batch, Replay
from guidedrl.inputs import Source
from guidedrl.policy import Policy, PolicyInput

if TYPE_CHECKING:
    from guidedrl.config import TrainConfig


@dataclass(frozen=True)
class Settings:
    """What every algorithm reads besides its own section: discount, polyak rate, learning
    rates and network widths (jaxrl_m's ``create_learner(..., discount, tau)``). Built
    from a :class:`~guidedrl.config.TrainConfig` by :meth:`of`, or directly in a unit
    test, which then needs no environment id or output directory."""

    gamma: float = 0.99
    tau: float = 0.005
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    hidden_sizes: tuple[int, ...] = (256, 256)

    @classmethod
    def of(cls, cfg: TrainConfig) -> Settings:
        return cls(cfg.gamma, cfg.tau, cfg.actor_lr, cfg.critic_lr, cfg.hidden_sizes)


class Algorithm:
    """The contract between an algorithm and the training loop, with its defaults.

    An algorithm is a row of :data:`guidedrl.config.algorithms.ALGORITHMS` whose class
    derives from this one. The wiring (:mod:`guidedrl.training.wiring`) asks it for
    nothing but what is declared here: it never looks for optional attributes.
    """

    name: str
    policy_kind: str  # "gaussian" (SAC family) or "deterministic" (TD3)
    actor_names: tuple[str, ...]  # acting policies; the first is the deployed control actor
    actor_inputs: tuple[Source, ...]  # what each acting policy reads
    metric_names: tuple[str, ...]
    # Metrics that are NaN in a phase without the step that computes them (TD3's delayed
    # actor loss): a NaN there is no divergence.
    sparse_metrics: tuple[str, ...] = ()

    @classmethod
    def from_config(cls, cfg: TrainConfig, act_dim: int) -> Algorithm:
        """The algorithm of run ``cfg`` for an action space of ``act_dim`` dimensions."""
        raise NotImplementedError

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> Any:
        """A fresh agent (every network, optimiser state, temperature and PRNG key) for
        inputs ``history_dim`` (``h_t``) and ``state_dim`` (``s_t``) wide."""
        raise NotImplementedError

    def update(self, agent: Any, batches: Any) -> tuple[Any, dict[str, jax.Array]]:
        """``G`` gradient steps on a ``(G, ...)`` stack of what :meth:`sample` drew."""
        raise NotImplementedError

    def actor_params(self, agent: Any) -> list[Any]:
        """Parameters of each acting policy, in :attr:`actor_names` order."""
        raise NotImplementedError

    def sample(self, buffer: Replay, rng: np.random.Generator, batch_size: int, count: int):
        """``count`` minibatches for one update phase: uniform transitions by default."""
        return buffer.sample(rng, batch_size, count)

    def policy(self, params, input: PolicyInput, low, high, meta: dict) -> Policy:
        """The NumPy policy that acts (and is deployed) with actor parameters ``params``."""
        return Policy(self.policy_kind, params, input, low, high, meta=meta)

    def second_actor_share(self) -> tuple[float, float, int] | None:
        """``(start, final, steps)``: the second acting policy acts with a probability
        that falls linearly from ``start`` to ``final`` over the first ``steps``
        environment steps (the distilled student's teacher), where the algorithm sets
        it; None (default): the wiring's own schedule (one actor, or guided SAC's)."""
        return None

    def after_evaluation(self, agent: Any, row: dict[str, Any], steps: int) -> Any:
        """The agent after the progress row ``row`` of an evaluation, ``steps`` environment
        steps after the previous one (TGRL moves its imitation weight here); by default
        the agent unchanged."""
        return agent

    def split_metrics_by(self, name: str, index: int) -> None:
        """Entry ``index`` of the history input is a 0/1 entry of the observation called
        ``name`` (the driving task's ``seen``): an algorithm may log metrics split by it.
        Called before :meth:`init`; by default it does nothing."""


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


def split_means(
    values: jax.Array, h: jax.Array, index: int, prefix: str, weight: jax.Array | None = None
) -> dict:
    """The mean of per-sample ``values`` where entry ``index`` of the inputs ``h`` is 0
    and where it is 1 (``{prefix}0``, ``{prefix}1``; NaN where a side is empty): metrics
    split by a 0/1 observation such as the driving task's ``seen``. ``weight`` (one 0/1
    per sample): only the samples where it is 1."""
    on = (h[:, index] > 0.5).astype(values.dtype)
    out = {}
    masks = (1.0 - on, on)
    if weight is not None:
        masks = tuple(m * weight for m in masks)
    for name, m in zip(split_names(prefix), masks, strict=True):
        n = jnp.sum(m)
        mean = jnp.sum(m * values) / jnp.maximum(n, 1.0)
        out[name] = jnp.where(n > 0, mean, jnp.nan)
    return out


def split_names(prefix: str) -> tuple[str, str]:
    """The names :func:`split_means` gives its two means (``{prefix}0``, ``{prefix}1``):
    sparse metrics, NaN in a step whose batch has no sample on a side."""
    return f"{prefix}0", f"{prefix}1"


def copy_tree(tree):
    """A real copy, so target parameters never alias (or get donated with) the online ones."""
    return jax.tree.map(jnp.array, tree)

"""Soft actor-critic: twin critics, squashed-Gaussian actor, fixed or tuned temperature.

Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications" (the twin-Q form
without a value network), with Spinning Up's defaults. Each gradient step: critic on the
soft backup, actor on the freshly updated critic, temperature (if tuned), polyak.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from guidedrl.algos.base import (
    Batch,
    adam_step,
    copy_tree,
    critic_mse,
    polyak,
    sac_actor_loss,
    scan_gradient_steps,
    select_input,
    soft_td_target,
    temperature_loss,
)
from guidedrl.config import TrainConfig
from guidedrl.networks import GaussianActor, TwinCritic, squashed_gaussian_sample


class SACState(struct.PyTreeNode):
    actor: Any
    actor_opt: Any
    critic: Any
    critic_target: Any
    critic_opt: Any
    log_alpha: jax.Array
    alpha_opt: Any
    key: jax.Array
    step: jax.Array  # int32 gradient-step counter


class SAC:
    """SAC on a chosen input: history (``observation``), full ``state``, or both for the critic."""

    name = "sac"
    policy_kind = "gaussian"
    actor_names = ("control",)
    metric_names = ("critic_loss", "actor_loss", "alpha", "entropy", "q_mean")

    def __init__(
        self,
        cfg: TrainConfig,
        act_dim: int,
        *,
        actor_input: str | None = None,
        critic_input: str | None = None,
    ):
        self.cfg = cfg
        self.act_dim = act_dim
        self.actor_input = actor_input or cfg.policy_input
        self.critic_input = critic_input or cfg.policy_input
        self.actor_net = GaussianActor(cfg.hidden_sizes, act_dim)
        self.critic_net = TwinCritic(cfg.hidden_sizes)
        self.actor_tx = optax.adam(cfg.actor_lr)
        self.critic_tx = optax.adam(cfg.critic_lr)
        self.alpha_tx = optax.adam(cfg.sac.alpha_lr)
        te = cfg.sac.target_entropy
        self.target_entropy = float(-act_dim if te is None else te)
        self.update = jax.jit(self._update, donate_argnums=0)

    # --- construction ----------------------------------------------------------------

    def init(self, key: jax.Array, obs_dim: int, state_dim: int) -> SACState:
        k_actor, k_critic, key = jax.random.split(key, 3)
        dims = {
            "observation": obs_dim,
            "state": state_dim,
            "observation+state": obs_dim + state_dim,
        }
        x = jnp.zeros((1, dims[self.actor_input]))
        cx = jnp.zeros((1, dims[self.critic_input]))
        a = jnp.zeros((1, self.act_dim))
        actor = self.actor_net.init(k_actor, x)
        critic = self.critic_net.init(k_critic, cx, a)
        log_alpha = jnp.asarray(jnp.log(self.cfg.sac.alpha), jnp.float32)
        return SACState(
            actor=actor,
            actor_opt=self.actor_tx.init(actor),
            critic=critic,
            critic_target=copy_tree(critic),
            critic_opt=self.critic_tx.init(critic),
            log_alpha=log_alpha,
            alpha_opt=self.alpha_tx.init(log_alpha),
            key=key,
            step=jnp.zeros((), jnp.int32),
        )

    @property
    def actor_inputs(self) -> tuple[str, ...]:
        return (self.actor_input,)

    def actor_params(self, state: SACState) -> list[Any]:
        return [state.actor]

    # --- pieces (pure; reused by guided SAC) -----------------------------------------

    def sample_with_stats(self, actor_params, x, key):
        """``(a~, log pi(a~|x), mean, log_std)``: a reparameterised action and the
        distribution it came from."""
        mean, log_std = self.actor_net.apply(actor_params, x)
        a, logp = squashed_gaussian_sample(key, mean, log_std)
        return a, logp, mean, log_std

    def sample_action(self, actor_params, x, key):
        """``(a~, log pi(a~|x))``."""
        return self.sample_with_stats(actor_params, x, key)[:2]

    def soft_target(self, actor, actor_input, alpha, critic_target, batch: Batch, key):
        """The soft backup ``y`` with ``a' ~ actor(. | x')`` (stop-gradient)."""
        next_a, next_logp = self.sample_action(
            actor, select_input(batch, actor_input, next_=True), key
        )
        next_q = self.critic_net.apply(
            critic_target, select_input(batch, self.critic_input, next_=True), next_a
        )
        y = soft_td_target(batch.reward, batch.terminated, self.cfg.gamma, next_q, alpha, next_logp)
        return jax.lax.stop_gradient(y)

    def critic_target(self, state: SACState, batch: Batch, key: jax.Array) -> jax.Array:
        """The soft backup ``y`` for every transition of ``batch``."""
        alpha = jnp.exp(state.log_alpha)
        return self.soft_target(
            state.actor, self.actor_input, alpha, state.critic_target, batch, key
        )

    def critic_step(self, critic, critic_opt, batch: Batch, y: jax.Array):
        """One gradient step of the twin critics toward ``y``."""
        cx = select_input(batch, self.critic_input)

        def loss_fn(params):
            q = self.critic_net.apply(params, cx, batch.action)
            return critic_mse(q, y), q

        (loss, q), grads = jax.value_and_grad(loss_fn, has_aux=True)(critic)
        critic, critic_opt = adam_step(self.critic_tx, critic, critic_opt, grads)
        return critic, critic_opt, loss, jnp.mean(q)

    def actor_objective(self, params, critic, alpha, x, cx, key):
        """``E[alpha log pi(a~|x) - min_i Q_i(cx, a~)]`` with ``a~`` reparameterised.

        Returns the loss and ``(logp, q, mean, log_std)`` so that a caller can add terms
        that read the same forward pass (guided SAC's imitation).
        """
        a, logp, mean, log_std = self.sample_with_stats(params, x, key)
        q = self.critic_net.apply(critic, cx, a)
        return sac_actor_loss(alpha, logp, q), (logp, q, mean, log_std)

    def actor_step(self, actor, actor_opt, critic, alpha, x, cx, key):
        """One gradient step of :meth:`actor_objective`; returns new params, loss, logp."""
        grad_fn = jax.value_and_grad(self.actor_objective, has_aux=True)
        (loss, (logp, *_)), grads = grad_fn(actor, critic, alpha, x, cx, key)
        actor, actor_opt = adam_step(self.actor_tx, actor, actor_opt, grads)
        return actor, actor_opt, loss, logp

    def temperature_step(self, log_alpha, alpha_opt, logp):
        if not self.cfg.sac.tune_alpha:
            return log_alpha, alpha_opt
        grad = jax.grad(temperature_loss)(log_alpha, logp, self.target_entropy)
        return adam_step(self.alpha_tx, log_alpha, alpha_opt, grad)

    # --- the update --------------------------------------------------------------------

    def _gradient_step(self, state: SACState, batch: Batch):
        key, k_target, k_actor = jax.random.split(state.key, 3)
        y = self.critic_target(state, batch, k_target)
        critic, critic_opt, critic_loss, q_mean = self.critic_step(
            state.critic, state.critic_opt, batch, y
        )
        alpha = jnp.exp(state.log_alpha)
        actor, actor_opt, actor_loss, logp = self.actor_step(
            state.actor,
            state.actor_opt,
            critic,
            alpha,
            select_input(batch, self.actor_input),
            select_input(batch, self.critic_input),
            k_actor,
        )
        log_alpha, alpha_opt = self.temperature_step(state.log_alpha, state.alpha_opt, logp)
        state = state.replace(
            actor=actor,
            actor_opt=actor_opt,
            critic=critic,
            critic_opt=critic_opt,
            critic_target=polyak(state.critic_target, critic, self.cfg.tau),
            log_alpha=log_alpha,
            alpha_opt=alpha_opt,
            key=key,
            step=state.step + 1,
        )
        metrics = {
            "critic_loss": critic_loss,
            "actor_loss": actor_loss,
            "alpha": alpha,
            "entropy": -jnp.mean(logp),
            "q_mean": q_mean,
        }
        return state, metrics

    def _update(self, state: SACState, batches: Batch):
        return scan_gradient_steps(self._gradient_step, state, batches)

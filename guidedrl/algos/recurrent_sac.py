"""Recurrent SAC: SAC whose actor and critic each read the episode so far through their
own recurrent encoder (Ni, Eysenbach & Salakhutdinov 2022).

Each gradient step learns from ``B`` windows of ``L`` consecutive steps
(:class:`~guidedrl.algos.base.SequenceBatch`); every valid step of a window is a
transition. The critic's target for step ``t`` reads the encoders' outputs at ``t + 1``
(:func:`guidedrl.recurrent.encode`): the online actor encoder for ``a' ~ pi(.|z_{t+1})``
and the target critic's encoder for ``Q'``. The SAC losses, temperature and polyak are
those of :mod:`guidedrl.algos.soft`, each averaged over the valid steps only.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from guidedrl.algos.base import (
    SequenceBatch,
    Settings,
    adam_step,
    clipped_double_q,
    masked_mean,
    scan_gradient_steps,
    soft_td_target,
    temperature_loss,
)
from guidedrl.algos.sac import SACAgent
from guidedrl.algos.soft import SoftCore
from guidedrl.config import RecurrentConfig, SACConfig
from guidedrl.inputs import Source
from guidedrl.networks import squashed_gaussian_sample
from guidedrl.recurrent import EncoderSpec, Steps, encode, init_encoder


def encoder_spec(rc: RecurrentConfig) -> EncoderSpec:
    return EncoderSpec(
        rc.rnn,
        rc.rnn_hidden,
        rc.embed_dim,
        rc.embed_dim // 2,
        rc.embed_dim // 2 * rc.rnn_reward_input,
    )


def window_steps(seq: SequenceBatch) -> tuple[Steps, Steps]:
    """The encoder inputs at ``t`` (``o_t, a_{t-1}, r_{t-1}``) and ``t + 1``."""
    return (
        Steps(seq.obs, seq.prev_action, seq.prev_reward),
        Steps(seq.next_obs, seq.action, seq.reward),
    )


def masked_critic_mse(q: jax.Array, y: jax.Array, mask: jax.Array) -> jax.Array:
    """Sum over the twin critics of the masked mean squared TD error."""
    return jnp.sum(jax.vmap(lambda qi: masked_mean((qi - jax.lax.stop_gradient(y)) ** 2, mask))(q))


def window_critic_step(critic_net, spec, tx, critic, critic_opt, seq: SequenceBatch, y):
    """One Adam step of a recurrent twin critic (``{"encoder", "head"}``) toward ``y`` on
    the valid steps of the windows; returns the critic, its optimiser state, the loss
    and the mean Q."""
    steps, next_steps = window_steps(seq)

    def loss_fn(params):
        zq, _ = encode(spec, params["encoder"], steps, next_steps, seq.mask)
        q = critic_net.apply(params["head"], zq, seq.action)
        return masked_critic_mse(q, y, seq.mask), masked_mean(jnp.mean(q, axis=0), seq.mask)

    (loss, q_mean), g = jax.value_and_grad(loss_fn, has_aux=True)(critic)
    critic, critic_opt = adam_step(tx, critic, critic_opt, g)
    return critic, critic_opt, loss, q_mean


class RecurrentSAC:
    """Parameters: ``actor = {"encoder", "head"}``, ``critic = {"encoder", "head"}``."""

    name = "recurrent-sac"
    policy_kind = "gaussian"
    actor_names = ("control",)
    actor_inputs = (Source.HISTORY,)
    metric_names = ("critic_loss", "actor_loss", "alpha", "entropy", "q_mean")

    def __init__(
        self,
        settings: Settings,
        sac: SACConfig,
        rc: RecurrentConfig,
        act_dim: int,
        tune_from: int = 0,
    ):
        self.rc = rc
        self.spec = encoder_spec(rc)
        self.window = rc.seq_len
        self.window_batch = rc.seq_batch
        self.core = SoftCore(settings, sac, act_dim, Source.HISTORY, tune_from)
        self.update = jax.jit(self._update, donate_argnums=0)

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> SACAgent:
        """``history_dim`` is the observation's width (a recurrent policy has H = 0)."""
        core, spec = self.core, self.spec
        ka, kb, kc, kd, key = jax.random.split(key, 5)
        actor = {
            "encoder": init_encoder(spec, ka, history_dim, core.act_dim),
            "head": core.init_actor(kb, spec.hidden),
        }
        critic = {
            "encoder": init_encoder(spec, kc, history_dim, core.act_dim),
            "head": core.init_critic(kd, spec.hidden),
        }
        log_alpha = jnp.asarray(jnp.log(core.initial_alpha), jnp.float32)
        return core.fresh_agent(SACAgent, critic, log_alpha, key, actor=actor)

    def actor_params(self, agent: SACAgent) -> list[Any]:
        return [agent.actor]

    def _temperature_loss(self, log_alpha, logp, mask):
        return temperature_loss(log_alpha, masked_mean(logp, mask), self.core.target_entropy)

    def _gradient_step(self, agent: SACAgent, seq: SequenceBatch):
        core, spec = self.core, self.spec
        key, k_target, k_actor = jax.random.split(agent.key, 3)
        alpha = jnp.exp(agent.log_alpha)
        steps, next_steps = window_steps(seq)
        m = seq.mask

        # Target: a' from the online actor at t+1, Q' from the target critic at t+1.
        _, za_next = encode(spec, agent.actor["encoder"], steps, next_steps, m)
        mean, log_std = core.actor_net.apply(agent.actor["head"], za_next)
        next_a, next_logp = squashed_gaussian_sample(k_target, mean, log_std)
        _, zq_next = encode(spec, agent.critic_target["encoder"], steps, next_steps, m)
        next_q = core.critic_net.apply(agent.critic_target["head"], zq_next, next_a)
        y = soft_td_target(seq.reward, seq.terminated, core.gamma, next_q, alpha, next_logp)
        y = jax.lax.stop_gradient(y)

        critic, critic_opt, critic_loss, q_mean = window_critic_step(
            core.critic_net, spec, core.critic_tx, agent.critic, agent.critic_opt, seq, y
        )

        zq_new, _ = encode(spec, critic["encoder"], steps, next_steps, m)
        zq_new = jax.lax.stop_gradient(zq_new)

        def actor_loss_fn(actor):
            za, _ = encode(spec, actor["encoder"], steps, next_steps, m)
            mean, log_std = core.actor_net.apply(actor["head"], za)
            a, logp = squashed_gaussian_sample(k_actor, mean, log_std)
            q = clipped_double_q(core.critic_net.apply(critic["head"], zq_new, a))
            return masked_mean(alpha * logp - q, m), logp

        (actor_loss, logp), g = jax.value_and_grad(actor_loss_fn, has_aux=True)(agent.actor)
        actor, actor_opt = adam_step(core.actor_tx, agent.actor, agent.actor_opt, g)
        log_alpha, alpha_opt = core.tune(agent, self._temperature_loss, logp, m)
        agent = core.advance(
            agent, critic, critic_opt, log_alpha, alpha_opt, key, actor=actor, actor_opt=actor_opt
        )
        values = (critic_loss, actor_loss, alpha, -masked_mean(logp, m), q_mean)
        return agent, dict(zip(self.metric_names, values, strict=True))

    def _update(self, agent: SACAgent, batches: SequenceBatch):
        return scan_gradient_steps(self._gradient_step, agent, batches)

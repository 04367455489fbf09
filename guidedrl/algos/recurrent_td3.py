"""Recurrent TD3: TD3 whose actor and critic each read the episode through their own
recurrent encoder (Ni, Eysenbach & Salakhutdinov 2022), on windows of consecutive steps.

As :mod:`~guidedrl.algos.td3` (target-policy smoothing, clipped double-Q, the actor and
the targets updated every ``policy_delay`` critic steps) with every loss averaged over
the valid steps of the windows, and as :mod:`~guidedrl.algos.recurrent_sac` for the
encoders: the target of step ``t`` reads the target actor's and the target critic's
encoders at ``t + 1``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

from guidedrl.algos.base import (
    SequenceBatch,
    Settings,
    masked_mean,
    scan_gradient_steps,
    td_target,
)
from guidedrl.algos.recurrent_sac import encoder_spec, window_critic_step, window_steps
from guidedrl.algos.td3 import TD3Agent, delayed_actor_step, fresh_agent
from guidedrl.config import RecurrentConfig, TD3Config
from guidedrl.inputs import Source
from guidedrl.networks import DeterministicActor, TwinCritic, first_q
from guidedrl.recurrent import encode, init_encoder


class RecurrentTD3:
    """Parameters: ``actor = {"encoder", "head"}``, ``critic = {"encoder", "head"}``."""

    name = "recurrent-td3"
    policy_kind = "deterministic"
    actor_names = ("control",)
    actor_inputs = (Source.HISTORY,)
    sparse_metrics = ("actor_loss",)  # NaN in a phase without a delayed actor step
    metric_names = ("critic_loss", "actor_loss", "q_mean")

    def __init__(self, settings: Settings, td3: TD3Config, rc: RecurrentConfig, act_dim: int):
        self.td3 = td3
        self.gamma, self.tau = settings.gamma, settings.tau
        self.act_dim = act_dim
        self.spec = encoder_spec(rc)
        self.window, self.window_batch = rc.seq_len, rc.seq_batch
        self.actor_net = DeterministicActor(settings.hidden_sizes, act_dim)
        self.critic_net = TwinCritic(settings.hidden_sizes)
        self.actor_tx = optax.adam(settings.actor_lr)
        self.critic_tx = optax.adam(settings.critic_lr)
        self.update = jax.jit(self._update, donate_argnums=0)

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> TD3Agent:
        """``history_dim`` is the observation's width (a recurrent policy has H = 0)."""
        ka, kb, kc, kd, key = jax.random.split(key, 5)
        hid = jnp.zeros((1, self.spec.hidden))
        actor = {
            "encoder": init_encoder(self.spec, ka, history_dim, self.act_dim),
            "head": self.actor_net.init(kb, hid),
        }
        critic = {
            "encoder": init_encoder(self.spec, kc, history_dim, self.act_dim),
            "head": self.critic_net.init(kd, hid, jnp.zeros((1, self.act_dim))),
        }
        return fresh_agent(self.actor_tx, self.critic_tx, actor, critic, key)

    def actor_params(self, agent: TD3Agent) -> list[Any]:
        return [agent.actor]

    def _gradient_step(self, agent: TD3Agent, seq: SequenceBatch):
        spec, c = self.spec, self.td3
        key, k_target = jax.random.split(agent.key)
        steps, next_steps = window_steps(seq)
        m = seq.mask

        _, za_next = encode(spec, agent.actor_target["encoder"], steps, next_steps, m)
        mu = self.actor_net.apply(agent.actor_target["head"], za_next)
        noise = jnp.clip(
            c.target_noise * jax.random.normal(k_target, mu.shape), -c.noise_clip, c.noise_clip
        )
        next_a = jnp.clip(mu + noise, -1.0, 1.0)
        _, zq_next = encode(spec, agent.critic_target["encoder"], steps, next_steps, m)
        next_q = self.critic_net.apply(agent.critic_target["head"], zq_next, next_a)
        y = jax.lax.stop_gradient(td_target(seq.reward, seq.terminated, self.gamma, next_q))

        critic, critic_opt, critic_loss, q_mean = window_critic_step(
            self.critic_net, spec, self.critic_tx, agent.critic, agent.critic_opt, seq, y
        )
        agent = agent.replace(critic=critic, critic_opt=critic_opt, key=key, step=agent.step + 1)

        def actor_loss_fn(params, s: TD3Agent):
            zq, _ = encode(spec, s.critic["encoder"], steps, next_steps, m)
            za, _ = encode(spec, params["encoder"], steps, next_steps, m)
            a = self.actor_net.apply(params["head"], za)
            q1 = first_q(self.critic_net, s.critic["head"], jax.lax.stop_gradient(zq), a)
            return -masked_mean(q1, m)

        agent, actor_loss = delayed_actor_step(
            agent, c.policy_delay, actor_loss_fn, self.actor_tx, self.tau
        )
        return agent, {"critic_loss": critic_loss, "actor_loss": actor_loss, "q_mean": q_mean}

    def _update(self, agent: TD3Agent, batches: SequenceBatch):
        return scan_gradient_steps(self._gradient_step, agent, batches)

"""TD3: twin critics, target-policy smoothing, delayed actor and target updates.

Fujimoto et al. 2018, "Addressing Function Approximation Error in Actor-Critic Methods",
with Spinning Up's defaults (actor loss on Q1; targets updated on the delayed step).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from guidedrl.algos.base import (
    Batch,
    Settings,
    adam_step,
    copy_tree,
    critic_mse,
    polyak,
    scan_gradient_steps,
    td_target,
)
from guidedrl.config import TD3Config
from guidedrl.inputs import Source
from guidedrl.networks import DeterministicActor, TwinCritic, first_q


class TD3Agent(struct.PyTreeNode):
    actor: Any
    actor_target: Any
    actor_opt: Any
    critic: Any
    critic_target: Any
    critic_opt: Any
    key: jax.Array
    step: jax.Array  # int32 gradient-step counter


def fresh_agent(actor_tx, critic_tx, actor, critic, key: jax.Array) -> TD3Agent:
    """A new TD3 agent: online and target copies, fresh Adam states, step 0."""
    return TD3Agent(
        actor=actor,
        actor_target=copy_tree(actor),
        actor_opt=actor_tx.init(actor),
        critic=critic,
        critic_target=copy_tree(critic),
        critic_opt=critic_tx.init(critic),
        key=key,
        step=jnp.zeros((), jnp.int32),
    )


def delayed_actor_step(agent: TD3Agent, policy_delay: int, actor_loss_fn, actor_tx, tau):
    """TD3's delayed policy update (Fujimoto et al. 2018, section 5.2): every
    ``policy_delay``-th critic step, one actor step on ``actor_loss_fn(params, agent)`` and
    polyak of both targets; otherwise nothing, and the actor loss is NaN.

    ``agent.step`` was incremented by the critic step: step 1 is the first critic update,
    so the actor moves on critic updates 2, 4, ... for delay 2 (Spinning Up's ``j % 2``).
    """

    def delayed(s: TD3Agent):
        loss, g = jax.value_and_grad(actor_loss_fn)(s.actor, s)
        actor, actor_opt = adam_step(actor_tx, s.actor, s.actor_opt, g)
        s = s.replace(
            actor=actor,
            actor_opt=actor_opt,
            actor_target=polyak(s.actor_target, actor, tau),
            critic_target=polyak(s.critic_target, s.critic, tau),
        )
        return s, loss

    def skip(s: TD3Agent):
        return s, jnp.asarray(jnp.nan, jnp.float32)

    return jax.lax.cond(agent.step % policy_delay == 0, delayed, skip, agent)


class TD3:
    name = "td3"
    policy_kind = "deterministic"
    actor_names = ("control",)
    sparse_metrics = ("actor_loss",)  # NaN in a phase without a delayed actor step
    metric_names = ("critic_loss", "actor_loss", "q_mean")

    def __init__(
        self, settings: Settings, td3: TD3Config, act_dim: int, *, input: Source = Source.HISTORY
    ):
        self.td3 = td3
        self.gamma, self.tau = settings.gamma, settings.tau
        self.act_dim = act_dim
        self.input = input
        self.actor_inputs = (input,)
        self.actor_net = DeterministicActor(settings.hidden_sizes, act_dim)
        self.critic_net = TwinCritic(settings.hidden_sizes)
        self.actor_tx = optax.adam(settings.actor_lr)
        self.critic_tx = optax.adam(settings.critic_lr)
        self.update = jax.jit(self._update, donate_argnums=0)

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> TD3Agent:
        k_actor, k_critic, key = jax.random.split(key, 3)
        x = jnp.zeros((1, self.input.width(history_dim, state_dim)))
        a = jnp.zeros((1, self.act_dim))
        actor = self.actor_net.init(k_actor, x)
        critic = self.critic_net.init(k_critic, x, a)
        return fresh_agent(self.actor_tx, self.critic_tx, actor, critic, key)

    def actor_params(self, agent: TD3Agent) -> list[Any]:
        return [agent.actor]

    def critic_target(self, agent: TD3Agent, batch: Batch, key: jax.Array) -> jax.Array:
        """``y`` with target-policy smoothing: ``a' = clip(mu'(s') + clip(eps), -1, 1)``."""
        c = self.td3
        next_x = self.input.select(batch, next_=True)
        mu = self.actor_net.apply(agent.actor_target, next_x)
        noise = jnp.clip(
            c.target_noise * jax.random.normal(key, mu.shape), -c.noise_clip, c.noise_clip
        )
        next_a = jnp.clip(mu + noise, -1.0, 1.0)
        next_q = self.critic_net.apply(agent.critic_target, next_x, next_a)
        return jax.lax.stop_gradient(td_target(batch.reward, batch.terminated, self.gamma, next_q))

    def _gradient_step(self, agent: TD3Agent, batch: Batch):
        key, k_target = jax.random.split(agent.key)
        x = self.input.select(batch)
        y = self.critic_target(agent, batch, k_target)

        def critic_loss_fn(params):
            q = self.critic_net.apply(params, x, batch.action)
            return critic_mse(q, y), q

        (critic_loss, q), grads = jax.value_and_grad(critic_loss_fn, has_aux=True)(agent.critic)
        critic, critic_opt = adam_step(self.critic_tx, agent.critic, agent.critic_opt, grads)
        agent = agent.replace(critic=critic, critic_opt=critic_opt, key=key, step=agent.step + 1)

        def actor_loss_fn(params, s: TD3Agent):
            return -jnp.mean(first_q(self.critic_net, s.critic, x, self.actor_net.apply(params, x)))

        agent, actor_loss = delayed_actor_step(
            agent, self.td3.policy_delay, actor_loss_fn, self.actor_tx, self.tau
        )
        return agent, {"critic_loss": critic_loss, "actor_loss": actor_loss, "q_mean": jnp.mean(q)}

    def _update(self, agent: TD3Agent, batches: Batch):
        return scan_gradient_steps(self._gradient_step, agent, batches)

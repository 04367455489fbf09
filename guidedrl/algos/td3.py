"""TD3: twin critics, target-policy smoothing, delayed actor and target updates.

Fujimoto et al. 2018, "Addressing Function Approximation Error in Actor-Critic Methods",
with Spinning Up's defaults (actor loss on Q1; targets updated on the delayed step).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from guidedrl.algos.base import (
    Algorithm,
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
from guidedrl.policy import Policy, PolicyInput

if TYPE_CHECKING:
    from guidedrl.config import TrainConfig


class TD3Agent(struct.PyTreeNode):
    actor: Any
    actor_target: Any
    actor_opt: Any
    critic: Any
    critic_target: Any
    critic_opt: Any
    key: jax.Array
    step: jax.Array  # int32 gradient-step counter


class TD3Core:
    """What TD3 and recurrent TD3 share: the deterministic actor, the twin critic, their
    optimisers, target-policy smoothing, the backup and the delayed actor step. Like
    :class:`~guidedrl.algos.soft.SoftCore`, it owns no agent: its pieces are pure
    functions of ``(parameters, inputs)``."""

    def __init__(self, settings: Settings, td3: TD3Config, act_dim: int):
        self.td3 = td3
        self.gamma, self.tau = settings.gamma, settings.tau
        self.act_dim = act_dim
        self.actor_net = DeterministicActor(settings.hidden_sizes, act_dim)
        self.critic_net = TwinCritic(settings.hidden_sizes)
        self.actor_tx = optax.adam(settings.actor_lr)
        self.critic_tx = optax.adam(settings.critic_lr)

    def init_actor(self, key: jax.Array, width: int):
        return self.actor_net.init(key, jnp.zeros((1, width)))

    def init_critic(self, key: jax.Array, width: int):
        return self.critic_net.init(key, jnp.zeros((1, width)), jnp.zeros((1, self.act_dim)))

    def fresh_agent(self, actor, critic, key: jax.Array) -> TD3Agent:
        """A new TD3 agent: online and target copies, fresh Adam states, step 0."""
        return TD3Agent(
            actor=actor,
            actor_target=copy_tree(actor),
            actor_opt=self.actor_tx.init(actor),
            critic=critic,
            critic_target=copy_tree(critic),
            critic_opt=self.critic_tx.init(critic),
            key=key,
            step=jnp.zeros((), jnp.int32),
        )

    def smoothed(self, mu: jax.Array, key: jax.Array) -> jax.Array:
        """Target-policy smoothing: ``clip(mu'(s') + clip(eps, -c, c), -1, 1)``, ``eps ~
        N(0, target_noise)`` (Fujimoto et al. 2018, eq. 14)."""
        c = self.td3
        noise = jnp.clip(
            c.target_noise * jax.random.normal(key, mu.shape), -c.noise_clip, c.noise_clip
        )
        return jnp.clip(mu + noise, -1.0, 1.0)

    def backup(self, reward, terminated, next_q) -> jax.Array:
        """The TD3 target ``y`` (stop-gradient)."""
        return jax.lax.stop_gradient(td_target(reward, terminated, self.gamma, next_q))

    def after_critic_step(self, agent: TD3Agent, critic, critic_opt, key) -> TD3Agent:
        return agent.replace(critic=critic, critic_opt=critic_opt, key=key, step=agent.step + 1)

    def delayed_actor_step(self, agent: TD3Agent, actor_loss_fn):
        """TD3's delayed policy update (Fujimoto et al. 2018, section 5.2): every
        ``policy_delay``-th critic step, one actor step on ``actor_loss_fn(params, agent)``
        and polyak of both targets; otherwise nothing, and the actor loss is NaN.

        ``agent.step`` was incremented by the critic step: step 1 is the first critic
        update, so the actor moves on critic updates 2, 4, ... for delay 2 (Spinning Up's
        ``j % 2``).
        """
        tau, tx = self.tau, self.actor_tx

        def delayed(s: TD3Agent):
            loss, g = jax.value_and_grad(actor_loss_fn)(s.actor, s)
            actor, actor_opt = adam_step(tx, s.actor, s.actor_opt, g)
            s = s.replace(
                actor=actor,
                actor_opt=actor_opt,
                actor_target=polyak(s.actor_target, actor, tau),
                critic_target=polyak(s.critic_target, s.critic, tau),
            )
            return s, loss

        def skip(s: TD3Agent):
            return s, jnp.asarray(jnp.nan, jnp.float32)

        return jax.lax.cond(agent.step % self.td3.policy_delay == 0, delayed, skip, agent)


class TD3(Algorithm):
    name = "td3"
    policy_kind = "deterministic"
    actor_names = ("control",)
    sparse_metrics = ("actor_loss",)  # NaN in a phase without a delayed actor step
    metric_names = ("critic_loss", "actor_loss", "q_mean")

    def __init__(
        self, settings: Settings, td3: TD3Config, act_dim: int, *, input: Source = Source.HISTORY
    ):
        self.core = TD3Core(settings, td3, act_dim)
        self.input = input
        self.actor_inputs = (input,)
        self.update = jax.jit(self._update, donate_argnums=0)

    @classmethod
    def from_config(cls, cfg: TrainConfig, act_dim: int) -> TD3:
        return cls(Settings.of(cfg), cfg.td3, act_dim, input=Source.parse(cfg.policy_input))

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> TD3Agent:
        core = self.core
        k_actor, k_critic, key = jax.random.split(key, 3)
        width = self.input.width(history_dim, state_dim)
        actor, critic = core.init_actor(k_actor, width), core.init_critic(k_critic, width)
        return core.fresh_agent(actor, critic, key)

    def actor_params(self, agent: TD3Agent) -> list[Any]:
        return [agent.actor]

    def policy(self, params, input: PolicyInput, low, high, meta: dict) -> Policy:
        act_noise = self.core.td3.act_noise
        return Policy(self.policy_kind, params, input, low, high, act_noise=act_noise, meta=meta)

    def critic_target(self, agent: TD3Agent, batch: Batch, key: jax.Array) -> jax.Array:
        """``y`` with target-policy smoothing: ``a' = clip(mu'(s') + clip(eps), -1, 1)``."""
        core = self.core
        next_x = self.input.select(batch, next_=True)
        next_a = core.smoothed(core.actor_net.apply(agent.actor_target, next_x), key)
        next_q = core.critic_net.apply(agent.critic_target, next_x, next_a)
        return core.backup(batch.reward, batch.terminated, next_q)

    def _gradient_step(self, agent: TD3Agent, batch: Batch):
        core = self.core
        key, k_target = jax.random.split(agent.key)
        x = self.input.select(batch)
        y = self.critic_target(agent, batch, k_target)

        def critic_loss_fn(params):
            q = core.critic_net.apply(params, x, batch.action)
            return critic_mse(q, y), q

        (critic_loss, q), grads = jax.value_and_grad(critic_loss_fn, has_aux=True)(agent.critic)
        critic, critic_opt = adam_step(core.critic_tx, agent.critic, agent.critic_opt, grads)
        agent = core.after_critic_step(agent, critic, critic_opt, key)

        def actor_loss_fn(params, s: TD3Agent):
            a = core.actor_net.apply(params, x)
            return -jnp.mean(first_q(core.critic_net, s.critic, x, a))

        agent, actor_loss = core.delayed_actor_step(agent, actor_loss_fn)
        return agent, {"critic_loss": critic_loss, "actor_loss": actor_loss, "q_mean": jnp.mean(q)}

    def _update(self, agent: TD3Agent, batches: Batch):
        return scan_gradient_steps(self._gradient_step, agent, batches)

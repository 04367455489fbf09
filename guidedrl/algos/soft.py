"""The soft actor-critic core that SAC, asymmetric SAC and guided SAC are built from.

Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications" (the twin-Q form
without a value network). :class:`SoftCore` holds the squashed-Gaussian actor network,
the twin critic, their optimisers and the temperature's, and the pieces of a gradient
step as pure methods of ``(parameters, inputs) -> outputs``; it owns no agent. An
algorithm (:mod:`~guidedrl.algos.sac`, :mod:`~guidedrl.algos.guided_sac`) chooses which
actors and inputs these pieces run on.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import optax

from guidedrl.algos.base import (
    Batch,
    Settings,
    adam_step,
    copy_tree,
    critic_mse,
    polyak,
    sac_actor_loss,
    soft_td_target,
    temperature_step,
)
from guidedrl.config import SACConfig
from guidedrl.inputs import Source
from guidedrl.networks import GaussianActor, TwinCritic, squashed_gaussian_sample

if TYPE_CHECKING:
    from guidedrl.config import TrainConfig


def tune_from(cfg: TrainConfig) -> int:
    """Gradient steps before a tuned temperature moves: 0 (``--tune-alpha-from
    update-after``), or those taken while actions are uniform random (``start-steps``):
    ``update_every`` for each update phase at a step ``update_after <= t <= start_steps``."""
    if cfg.sac.tune_alpha_from == "update-after":
        return 0
    e = cfg.update_every
    first = -(-max(cfg.update_after, 1) // e)  # the first update phase's step / e
    return max(0, cfg.start_steps // e - first + 1) * e


class SoftCore:
    def __init__(
        self,
        settings: Settings,
        sac: SACConfig,
        act_dim: int,
        critic_input: Source,
        tune_from: int = 0,
    ):
        self.gamma = settings.gamma
        self.tau = settings.tau
        self.act_dim = act_dim
        self.critic_input = critic_input
        self.initial_alpha = sac.alpha
        self.actor_net = GaussianActor(settings.hidden_sizes, act_dim)
        self.critic_net = TwinCritic(settings.hidden_sizes)
        self.actor_tx = optax.adam(settings.actor_lr)
        self.critic_tx = optax.adam(settings.critic_lr)
        self.alpha_tx = optax.adam(sac.alpha_lr)
        self.target_entropy = sac.target_entropy_for(act_dim)
        self.tune_from = tune_from  # gradient steps before the temperature starts to move

    def initial_log_alpha(self, shape: tuple[int, ...] = ()) -> jax.Array:
        """``log(--alpha)`` (one per actor with ``shape=(n,)``), float32."""
        return jnp.full(shape, jnp.log(self.initial_alpha), jnp.float32)

    def init_actor(self, key: jax.Array, width: int):
        return self.actor_net.init(key, jnp.zeros((1, width)))

    def init_critic(self, key: jax.Array, width: int):
        return self.critic_net.init(key, jnp.zeros((1, width)), jnp.zeros((1, self.act_dim)))

    def tune(self, agent, loss_fn, *logps):
        """``(log_alpha, alpha_opt)`` after one temperature step on ``loss_fn(log_alpha,
        *logps)``, held where fewer than ``tune_from`` gradient steps have been taken
        (``--tune-alpha-from start-steps``: not while every action is uniform random)."""
        log_alpha, alpha_opt = temperature_step(
            self.alpha_tx, agent.log_alpha, agent.alpha_opt, loss_fn, *logps
        )
        if self.tune_from:
            go = agent.step >= self.tune_from
            log_alpha, alpha_opt = jax.tree.map(
                lambda new, old: jnp.where(go, new, old),
                (log_alpha, alpha_opt),
                (agent.log_alpha, agent.alpha_opt),
            )
        return log_alpha, alpha_opt

    def fresh_agent(self, cls, critic, log_alpha, key, **actors):
        """A new agent of type ``cls``: each actor (name -> params) with a fresh Adam state
        ``<name>_opt``, the critic and its target copy, the temperature, key, step 0."""
        opts = {f"{name}_opt": self.actor_tx.init(p) for name, p in actors.items()}
        return cls(
            **actors,
            **opts,
            critic=critic,
            critic_target=copy_tree(critic),
            critic_opt=self.critic_tx.init(critic),
            log_alpha=log_alpha,
            alpha_opt=self.alpha_tx.init(log_alpha),
            key=key,
            step=jnp.zeros((), jnp.int32),
        )

    def sample_with_stats(self, actor_params, x, key):
        """``(a~, log pi(a~|x), mean, log_std)``: a reparameterised action and the
        distribution it came from."""
        mean, log_std = self.actor_net.apply(actor_params, x)
        a, logp = squashed_gaussian_sample(key, mean, log_std)
        return a, logp, mean, log_std

    def sample_with_features(self, actor_params, x, key):
        """``(a~, log pi(a~|x), mean, log_std, features)``: :meth:`sample_with_stats` and
        the actor's trunk output, from one forward pass."""
        mean, log_std, features = self.actor_net.apply(actor_params, x, features=True)
        a, logp = squashed_gaussian_sample(key, mean, log_std)
        return a, logp, mean, log_std, features

    def soft_target(self, actor, actor_input: Source, alpha, critic_target, batch: Batch, key):
        """The soft backup ``y`` with ``a' ~ actor(. | x')`` (stop-gradient)."""
        next_a, next_logp = self.sample_with_stats(
            actor, actor_input.select(batch, next_=True), key
        )[:2]
        next_q = self.critic_net.apply(
            critic_target, self.critic_input.select(batch, next_=True), next_a
        )
        y = soft_td_target(batch.reward, batch.terminated, self.gamma, next_q, alpha, next_logp)
        return jax.lax.stop_gradient(y)

    def critic_step(self, critic, critic_opt, batch: Batch, y: jax.Array):
        """One gradient step of the twin critics toward ``y``; returns the loss and mean Q."""
        cx = self.critic_input.select(batch)

        def loss_fn(params):
            q = self.critic_net.apply(params, cx, batch.action)
            return critic_mse(q, y), q

        (loss, q), grads = jax.value_and_grad(loss_fn, has_aux=True)(critic)
        critic, critic_opt = adam_step(self.critic_tx, critic, critic_opt, grads)
        return critic, critic_opt, loss, jnp.mean(q)

    def actor_objective(self, params, critic, alpha, x, cx, key):
        """``E[alpha log pi(a~|x) - min_i Q_i(cx, a~)]`` with ``a~`` reparameterised;
        returns the loss and ``log pi(a~|x)``."""
        a, logp, _, _ = self.sample_with_stats(params, x, key)
        q = self.critic_net.apply(critic, cx, a)
        return sac_actor_loss(alpha, logp, q), logp

    def advance(self, agent, critic, critic_opt, log_alpha, alpha_opt, key, **actors):
        """The agent after one gradient step: new actors (``actors``: name -> params or
        optimiser state), critic and temperature, the target critic moved by polyak, the
        PRNG key and the step counter advanced."""
        return agent.replace(
            **actors,
            critic=critic,
            critic_opt=critic_opt,
            critic_target=polyak(agent.critic_target, critic, self.tau),
            log_alpha=log_alpha,
            alpha_opt=alpha_opt,
            key=key,
            step=agent.step + 1,
        )

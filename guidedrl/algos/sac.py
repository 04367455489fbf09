"""Soft actor-critic: twin critics, squashed-Gaussian actor, fixed or tuned temperature.

Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications" (the twin-Q form
without a value network), with Spinning Up's defaults. Each gradient step: critic on the
soft backup, actor on the freshly updated critic, temperature (if tuned), polyak.
Asymmetric SAC is the same algorithm with the critic on ``history+state``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
from flax import struct

from guidedrl.algos.base import (
    Algorithm,
    Batch,
    Settings,
    adam_step,
    critic_mse,
    sac_actor_loss,
    scan_gradient_steps,
    temperature_loss,
)
from guidedrl.algos.belief import Belief, CarriesBelief, normalise, update_stats
from guidedrl.algos.soft import SoftCore, tune_from
from guidedrl.config import SACConfig
from guidedrl.inputs import Source
from guidedrl.networks import TwinCritic

if TYPE_CHECKING:
    from guidedrl.config import TrainConfig


class SACAgent(struct.PyTreeNode):
    actor: Any
    actor_opt: Any
    critic: Any
    critic_target: Any
    critic_opt: Any
    log_alpha: jax.Array
    alpha_opt: Any
    key: jax.Array
    step: jax.Array  # int32 gradient-step counter
    # --belief-weight: the belief head, its Adam state and its normalisation; None (no
    # leaves: the published agent and its checkpoints are unchanged) without it
    belief: Any = None
    belief_opt: Any = None
    belief_stats: Any = None


class SAC(CarriesBelief, Algorithm):
    """SAC with its actor on ``actor_input`` and its critic on ``critic_input``; with
    ``--belief-weight``, a belief head on the actor's trunk (:mod:`guidedrl.algos.belief`),
    or with ``--belief-trunk critic`` one on each twin critic's trunk."""

    name = "sac"
    policy_kind = "gaussian"
    actor_names = ("control",)
    base_metrics = ("critic_loss", "actor_loss", "alpha", "entropy", "q_mean")

    def __init__(
        self,
        settings: Settings,
        sac: SACConfig,
        act_dim: int,
        *,
        actor_input: Source = Source.HISTORY,
        critic_input: Source | None = None,
        tune_from: int = 0,
    ):
        self.tune_alpha = sac.tune_alpha
        self.actor_input = actor_input
        self.core = SoftCore(settings, sac, act_dim, critic_input or actor_input, tune_from)
        self.actor_inputs = (actor_input,)
        self.belief = Belief(sac.belief_weight) if sac.belief_weight > 0 else None
        self.belief_on_critic = self.belief is not None and sac.belief_trunk == "critic"
        if self.belief_on_critic and self.core.critic_input != actor_input:
            raise ValueError("a belief head on the critic needs a critic on the history alone")
        self.update = jax.jit(self._update, donate_argnums=0)

    @classmethod
    def from_config(cls, cfg: TrainConfig, act_dim: int) -> SAC:
        source = Source.parse(cfg.policy_input)
        return cls(Settings.of(cfg), cfg.sac, act_dim, actor_input=source, tune_from=tune_from(cfg))

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> SACAgent:
        core = self.core
        k_actor, k_critic, key = jax.random.split(key, 3)
        actor = core.init_actor(k_actor, self.actor_input.width(history_dim, state_dim))
        critic = core.init_critic(k_critic, core.critic_input.width(history_dim, state_dim))
        agent = core.fresh_agent(SACAgent, critic, core.initial_log_alpha(), key, actor=actor)
        if self.belief_on_critic:  # one head per twin critic, at the critic's rate
            k_belief = jax.random.fold_in(k_critic, 3)
            width = core.critic_net.hidden_sizes[-1]
            fields = self.belief.init_twin(k_belief, width, state_dim, core.critic_tx)
            agent = agent.replace(**fields)
        elif self.belief is not None:  # its own key, derived: the published keys are unchanged
            k_belief = jax.random.fold_in(k_actor, 3)
            width = core.actor_net.hidden_sizes[-1]
            agent = agent.replace(**self.belief.init(k_belief, width, state_dim, core.actor_tx))
        return agent

    def actor_params(self, agent: SACAgent) -> list[Any]:
        return [agent.actor]

    def critic_target(self, agent: SACAgent, batch: Batch, key: jax.Array) -> jax.Array:
        """The soft backup ``y`` for every transition of ``batch``."""
        alpha = jnp.exp(agent.log_alpha)
        return self.core.soft_target(
            agent.actor, self.actor_input, alpha, agent.critic_target, batch, key
        )

    def _temperature_loss(self, log_alpha, logp):
        return temperature_loss(log_alpha, logp, self.core.target_entropy)

    def _gradient_step(self, agent: SACAgent, batch: Batch):
        core = self.core
        key, k_target, k_actor = jax.random.split(agent.key, 3)
        y = self.critic_target(agent, batch, k_target)
        alpha = jnp.exp(agent.log_alpha)
        x, cx = self.actor_input.select(batch), core.critic_input.select(batch)
        extra = {}
        if self.belief_on_critic:
            critic, critic_opt, critic_loss, q_mean, head, extra = self._belief_critic_step(
                agent, batch, cx, y
            )
            agent = agent.replace(**head)
        else:
            critic, critic_opt, critic_loss, q_mean = core.critic_step(
                agent.critic, agent.critic_opt, batch, y
            )
        if self.belief is None or self.belief_on_critic:
            grad_fn = jax.value_and_grad(core.actor_objective, has_aux=True)
            (actor_loss, logp), grads = grad_fn(agent.actor, critic, alpha, x, cx, k_actor)
            actor, actor_opt = adam_step(core.actor_tx, agent.actor, agent.actor_opt, grads)
            updates = {"actor": actor, "actor_opt": actor_opt}
        else:
            actor_loss, logp, updates, extra = self._belief_actor_step(
                agent, batch, critic, alpha, x, cx, k_actor
            )
        log_alpha, alpha_opt = agent.log_alpha, agent.alpha_opt
        if self.tune_alpha:
            log_alpha, alpha_opt = core.tune(agent, self._temperature_loss, logp)
        agent = core.advance(agent, critic, critic_opt, log_alpha, alpha_opt, key, **updates)
        values = (critic_loss, actor_loss, alpha, -jnp.mean(logp), q_mean)
        return agent, dict(zip(self.base_metrics, values, strict=True)) | extra

    def _belief_critic_step(self, agent: SACAgent, batch: Batch, cx, y):
        """The critics' step with each one's belief head on its trunk (``--belief-trunk
        critic``): the published TD loss plus the heads' NLL, one Adam step of the
        critics and one of the heads at the critic's rate. Returns the critic, its
        optimiser state, the TD loss alone, mean Q, the head's new fields and metrics."""
        core, belief = self.core, self.belief
        stats = update_stats(agent.belief_stats, batch.state)
        target = normalise(stats, batch.state)
        net = TwinCritic(core.critic_net.hidden_sizes, features=True)

        def loss_fn(critic, heads):
            q, features = net.apply(critic, cx, batch.action)
            td = critic_mse(q, y)
            term, out = belief.twin_loss(heads, features, target)
            return td + term, (td, q, out)

        td, q, fields, out = self.belief_step(agent, loss_fn, stats, "critic", core.critic_tx)
        critic, critic_opt = fields.pop("critic"), fields.pop("critic_opt")
        return critic, critic_opt, td, jnp.mean(q), fields, belief.metrics(out, cx)

    def _belief_actor_step(self, agent: SACAgent, batch: Batch, critic, alpha, x, cx, key):
        """The actor's step with the belief head's NLL on its trunk (one forward pass);
        returns the SAC loss, log pi, the agent's new fields and the head's metrics."""
        core, belief = self.core, self.belief
        stats = update_stats(agent.belief_stats, batch.state)
        target = normalise(stats, batch.state)

        def objective(actor, head):
            a, logp, _, _, features = core.sample_with_features(actor, x, key)
            sac = sac_actor_loss(alpha, logp, core.critic_net.apply(critic, cx, a))
            term, out = belief.loss(head, features, target)
            return sac + term, (sac, logp, out)

        actor_loss, logp, updates, out = self.belief_step(agent, objective, stats)
        return actor_loss, logp, updates, belief.metrics(out, x)

    def _update(self, agent: SACAgent, batches: Batch):
        return scan_gradient_steps(self._gradient_step, agent, batches)


class AsymmetricSAC(SAC):
    """Asymmetric actor-critic (Pinto et al. 2018): the actor on ``h_t``, the critic on
    ``(h_t, s_t)``, no guide — guided SAC's ablation."""

    name = "asym-sac"

    def __init__(self, settings: Settings, sac: SACConfig, act_dim: int, tune_from: int = 0):
        super().__init__(
            settings,
            sac,
            act_dim,
            actor_input=Source.HISTORY,
            critic_input=Source.HISTORY_STATE,
            tune_from=tune_from,
        )

    @classmethod
    def from_config(cls, cfg: TrainConfig, act_dim: int) -> AsymmetricSAC:
        return cls(Settings.of(cfg), cfg.sac, act_dim, tune_from=tune_from(cfg))

"""Recurrent SAC: SAC whose actor and critic each read the episode so far through their
own recurrent encoder (Ni, Eysenbach & Salakhutdinov 2022).

Each gradient step learns from ``B`` windows of ``L`` consecutive steps
(:class:`~guidedrl.batches.SequenceBatch`); every valid step of a window is a
transition. The critic's target for step ``t`` reads the encoders' outputs at ``t + 1``
(:func:`guidedrl.algos.recurrent.encode`): the online actor encoder for ``a' ~ pi(.|z_{t+1})``
and the target critic's encoder for ``Q'``. The SAC losses, temperature and polyak are
those of :mod:`guidedrl.algos.soft`, each averaged over the valid steps only.

With ``--belief-weight``, a belief head (:mod:`guidedrl.algos.belief`) on the actor
encoder's output ``z_t`` predicts the normalised state ``s_t`` of every valid step of a
window; its NLL, scaled by the weight, trains the actor's encoder beside the SAC loss
(Nguyen et al. 2020 put theirs on a recurrent actor-critic's features too). The MLP head
under it and the critic never see the state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp

from guidedrl.algos.base import (
    Settings,
    adam_step,
    clipped_double_q,
    scan_gradient_steps,
    soft_td_target,
    temperature_loss,
)
from guidedrl.algos.belief import Belief, CarriesBelief, normalise, update_stats
from guidedrl.algos.recurrent import (
    RecurrentAlgorithm,
    SequenceBatch,
    encode,
    encoder_spec,
    init_networks,
    masked_mean,
    window_critic_step,
    window_steps,
)
from guidedrl.algos.sac import SACAgent
from guidedrl.algos.soft import SoftCore, tune_from
from guidedrl.config import RecurrentConfig, SACConfig
from guidedrl.inputs import Source
from guidedrl.networks import squashed_gaussian_sample

if TYPE_CHECKING:
    from guidedrl.config import TrainConfig


class RecurrentSAC(CarriesBelief, RecurrentAlgorithm):
    """Parameters: ``actor = {"encoder", "head"}``, ``critic = {"encoder", "head"}``;
    with ``--belief-weight``, the agent's ``belief*`` fields as SAC's."""

    name = "recurrent-sac"
    policy_kind = "gaussian"
    actor_names = ("control",)
    actor_inputs = (Source.HISTORY,)
    base_metrics = ("critic_loss", "actor_loss", "alpha", "entropy", "q_mean")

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
        self.belief = Belief(sac.belief_weight) if sac.belief_weight > 0 else None
        self.needs_state = self.belief is not None
        self.update = jax.jit(self._update, donate_argnums=0)

    @classmethod
    def from_config(cls, cfg: TrainConfig, act_dim: int) -> RecurrentSAC:
        return cls(Settings.of(cfg), cfg.sac, cfg.recurrent, act_dim, tune_from=tune_from(cfg))

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> SACAgent:
        """``history_dim`` is the observation's width (a recurrent policy has H = 0)."""
        core = self.core
        k_belief = jax.random.fold_in(key, 3)  # derived: the published keys are unchanged
        actor, critic, key = init_networks(
            self.spec, key, history_dim, core.act_dim, core.init_actor, core.init_critic
        )
        agent = core.fresh_agent(SACAgent, critic, core.initial_log_alpha(), key, actor=actor)
        if self.belief is not None:
            fields = self.belief.init(k_belief, self.spec.hidden, state_dim, core.actor_tx)
            agent = agent.replace(**fields)
        return agent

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
            return masked_mean(alpha * logp - q, m), (logp, za)

        if self.belief is None:
            grad_fn = jax.value_and_grad(actor_loss_fn, has_aux=True)
            (actor_loss, (logp, _)), g = grad_fn(agent.actor)
            actor, actor_opt = adam_step(core.actor_tx, agent.actor, agent.actor_opt, g)
            updates, extra = {"actor": actor, "actor_opt": actor_opt}, {}
        else:
            actor_loss, logp, updates, extra = self._belief_actor_step(agent, seq, actor_loss_fn)
        log_alpha, alpha_opt = core.tune(agent, self._temperature_loss, logp, m)
        agent = core.advance(agent, critic, critic_opt, log_alpha, alpha_opt, key, **updates)
        values = (critic_loss, actor_loss, alpha, -masked_mean(logp, m), q_mean)
        return agent, dict(zip(self.base_metrics, values, strict=True)) | extra

    def _belief_actor_step(self, agent: SACAgent, seq: SequenceBatch, actor_loss_fn):
        """The actor's step with the belief head's NLL on the encoder's output at every
        valid step (one encoder pass); returns the SAC loss, log pi, the agent's new
        fields and the head's metrics."""
        belief = self.belief
        flat = seq.mask.reshape(-1)
        state = seq.state.reshape(flat.shape[0], -1)
        stats = update_stats(agent.belief_stats, state, flat)
        target = normalise(stats, state)

        def objective(actor, head):
            sac, (logp, za) = actor_loss_fn(actor)
            term, out = belief.loss(head, za.reshape(flat.shape[0], -1), target, flat)
            return sac + term, (sac, logp, out)

        actor_loss, logp, updates, out = self.belief_step(agent, objective, stats)
        obs = seq.obs.reshape(flat.shape[0], -1)
        return actor_loss, logp, updates, belief.metrics(out, obs)

    def _update(self, agent: SACAgent, batches: SequenceBatch):
        return scan_gradient_steps(self._gradient_step, agent, batches)

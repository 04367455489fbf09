"""Guided SAC: a guiding actor with privileged state teaches a control actor on histories.

Two squashed-Gaussian actors share one twin-Q critic (``../shared/spec/guided-sac.md``):

- the control actor ``pi_f(a | h_t)`` sees the history only and is the deployed policy;
- the guide ``pi_g(a | h_t, s_t)`` also sees the privileged full state;
- the critic ``Q_i(x, a)`` sees ``x = (h_t, s_t)`` by default (``--critic-input``).

One gradient step: (1) soft backup with ``a' ~ pi_f(.|h')`` (or the guide's, with
``--target-actor guide``); (2) critic MSE; (3) an SAC actor step for each actor on the new
critic; (4) the control actor also minimises ``beta * D(pi_f, pi_g)`` with the guide
detached (``--imitation``); (5) both temperatures toward ``-dim(A)``; (6) polyak. The SAC
pieces (backup, critic step, temperature loss) are :class:`~guidedrl.algos.soft.SoftCore`'s,
shared with SAC.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from guidedrl.algos.base import (
    Batch,
    Settings,
    adam_step,
    sac_actor_loss,
    scan_gradient_steps,
    temperature_loss,
)
from guidedrl.algos.soft import SoftCore
from guidedrl.config import GuidedSACConfig, SACConfig
from guidedrl.inputs import Source

CONTROL_INPUT, GUIDE_INPUT = Source.HISTORY, Source.HISTORY_STATE


class GuidedSACAgent(struct.PyTreeNode):
    control: Any
    control_opt: Any
    guide: Any
    guide_opt: Any
    critic: Any
    critic_target: Any
    critic_opt: Any
    log_alpha: jax.Array  # (2,): [control, guide]; equal entries when shared
    alpha_opt: Any
    key: jax.Array
    step: jax.Array


def mse_imitation(mean_f, log_std_f, mean_g, log_std_g) -> jax.Array:
    """Mean squared error of the two deterministic actions ``tanh(mean)`` (at most 4)."""
    return jnp.mean((jnp.tanh(mean_f) - jnp.tanh(mean_g)) ** 2)


def kl_imitation(mean_f, log_std_f, mean_g, log_std_g) -> jax.Array:
    """Closed-form ``KL(N_f || N_g)`` of the pre-squash diagonal Gaussians, batch mean."""
    var_f, var_g = jnp.exp(2 * log_std_f), jnp.exp(2 * log_std_g)
    kl = log_std_g - log_std_f + (var_f + (mean_f - mean_g) ** 2) / (2 * var_g) - 0.5
    return jnp.mean(jnp.sum(kl, axis=-1))


IMITATION = {"mse": mse_imitation, "kl": kl_imitation}


class GuidedSAC:
    name = "guided-sac"
    policy_kind = "gaussian"
    actor_names = ("control", "guide")
    actor_inputs = (CONTROL_INPUT, GUIDE_INPUT)
    metric_names = (
        "critic_loss",
        "actor_loss",
        "guide_actor_loss",
        "imitation_loss",
        "alpha",
        "guide_alpha",
        "entropy",
        "guide_entropy",
        "q_mean",
    )

    def __init__(
        self,
        settings: Settings,
        sac: SACConfig,
        guided: GuidedSACConfig,
        act_dim: int,
        tune_from: int = 0,
    ):
        self.g = guided
        self.core = SoftCore(settings, sac, act_dim, Source.parse(guided.critic_input), tune_from)
        self.update = jax.jit(self._update, donate_argnums=0)

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> GuidedSACAgent:
        k_f, k_g, k_c, key = jax.random.split(key, 4)
        core = self.core
        control = core.init_actor(k_f, CONTROL_INPUT.width(history_dim, state_dim))
        guide = core.init_actor(k_g, GUIDE_INPUT.width(history_dim, state_dim))
        critic = core.init_critic(k_c, core.critic_input.width(history_dim, state_dim))
        log_alpha = jnp.full((2,), jnp.log(core.initial_alpha), jnp.float32)
        return core.fresh_agent(
            GuidedSACAgent, critic, log_alpha, key, control=control, guide=guide
        )

    def actor_params(self, agent: GuidedSACAgent) -> list[Any]:
        return [agent.control, agent.guide]

    # --- pieces --------------------------------------------------------------------------

    def critic_target(self, agent: GuidedSACAgent, batch: Batch, key: jax.Array) -> jax.Array:
        alpha = jnp.exp(agent.log_alpha)
        if self.g.target_actor == "control":
            actor, source, a = agent.control, CONTROL_INPUT, alpha[0]
        else:
            actor, source, a = agent.guide, GUIDE_INPUT, alpha[1]
        return self.core.soft_target(actor, source, a, agent.critic_target, batch, key)

    def actors_objective(self, actors, critic, alpha, h, hs, cx, k_f, k_g):
        """Both actors' losses, summed: the guide's SAC loss on ``(h, s)``, and the control
        actor's SAC loss on ``h`` plus ``beta * D(pi_f, pi_g)`` with the guide detached.

        The two losses share no parameters (the imitation target is stop-gradient), so
        the gradient of the sum with respect to ``(control, guide)`` is each actor's own
        gradient. Computing them together lets the critic score both actors' actions in
        one call on a double batch: this CPU's matmuls run faster per row at 200 rows
        than at 100 (benchmarks/update_ceiling.py), and the guided update gained 1.05x
        (benchmarks/README.md). Returns the sum and ``(logp_f, logp_g, control SAC loss,
        imitation, guide loss)``.
        """
        core = self.core
        control, guide = actors
        a_f, logp_f, mean_f, log_std_f = core.sample_with_stats(control, h, k_f)
        a_g, logp_g, mean_g, log_std_g = core.sample_with_stats(guide, hs, k_g)
        q = core.critic_net.apply(critic, jnp.concatenate([cx, cx]), jnp.concatenate([a_f, a_g]))
        q_f, q_g = jnp.split(q, 2, axis=-1)
        guide_loss = sac_actor_loss(alpha[1], logp_g, q_g)
        control_loss = sac_actor_loss(alpha[0], logp_f, q_f)
        if self.g.imitation == "none":
            imitation, beta = jnp.zeros(()), 0.0
        else:
            imitation = IMITATION[self.g.imitation](
                mean_f, log_std_f, jax.lax.stop_gradient(mean_g), jax.lax.stop_gradient(log_std_g)
            )
            beta = self.g.imitation_weight
            if self.g.imitation_normalize:
                # TD3+BC's balance (Fujimoto & Gu 2021): the Q term's gradient grows with the
                # returns, so the imitation weight grows with them too.
                beta = beta * jax.lax.stop_gradient(jnp.mean(jnp.abs(q_f)))
        total = guide_loss + control_loss + beta * imitation
        return total, (logp_f, logp_g, control_loss, imitation, guide_loss)

    def temperature_loss(self, log_alpha, logp_f, logp_g):
        te = self.core.target_entropy
        if self.g.alpha_mode == "shared":
            return 0.5 * (
                temperature_loss(log_alpha[0], logp_f, te)
                + temperature_loss(log_alpha[0], logp_g, te)
            )
        return temperature_loss(log_alpha[0], logp_f, te) + temperature_loss(
            log_alpha[1], logp_g, te
        )

    # --- the update ----------------------------------------------------------------------

    def _gradient_step(self, agent: GuidedSACAgent, batch: Batch):
        core = self.core
        key, k_target, k_f, k_g = jax.random.split(agent.key, 4)
        y = self.critic_target(agent, batch, k_target)
        critic, critic_opt, critic_loss, q_mean = core.critic_step(
            agent.critic, agent.critic_opt, batch, y
        )
        alpha = jnp.exp(agent.log_alpha)
        h = CONTROL_INPUT.select(batch)
        hs = GUIDE_INPUT.select(batch)
        cx = core.critic_input.select(batch)

        # Both actors' SAC steps; the guide's forward pass (pre-update parameters) also
        # gives the imitation target, so the guide is not run twice.
        grad_fn = jax.value_and_grad(self.actors_objective, has_aux=True)
        (_, (logp_f, logp_g, control_loss, imitation, guide_loss)), (g_f, g_g) = grad_fn(
            (agent.control, agent.guide), critic, alpha, h, hs, cx, k_f, k_g
        )
        guide, guide_opt = adam_step(core.actor_tx, agent.guide, agent.guide_opt, g_g)
        control, control_opt = adam_step(core.actor_tx, agent.control, agent.control_opt, g_f)

        log_alpha, alpha_opt = core.tune(agent, self.temperature_loss, logp_f, logp_g)
        if self.g.alpha_mode == "shared":
            log_alpha = log_alpha.at[1].set(log_alpha[0])

        actors = {"control": control, "control_opt": control_opt}
        actors |= {"guide": guide, "guide_opt": guide_opt}
        agent = core.advance(agent, critic, critic_opt, log_alpha, alpha_opt, key, **actors)
        metrics = {
            "critic_loss": critic_loss,
            "actor_loss": control_loss,
            "guide_actor_loss": guide_loss,
            "imitation_loss": imitation,
            "alpha": alpha[0],
            "guide_alpha": alpha[1],
            "entropy": -jnp.mean(logp_f),
            "guide_entropy": -jnp.mean(logp_g),
            "q_mean": q_mean,
        }
        return agent, metrics

    def _update(self, agent: GuidedSACAgent, batches: Batch):
        return scan_gradient_steps(self._gradient_step, agent, batches)

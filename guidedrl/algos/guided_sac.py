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

This module holds only what every guided SAC does. Each remedy for the imitation gap
(``../shared/spec/imitation-gap.md``) is a training signal of :mod:`guidedrl.algos.signals`
(its flags, agent fields, loss terms, metrics and hooks in one object), off by default,
so that the published update is unchanged (bit for bit: the goldens pin it). What each
adapts from its paper:

- ``--imitation-weighting advisor`` (Weihs et al. 2021, ADVISOR): a third, history-only
  actor ``pi_aux(h)`` learns by imitation alone; its miss gives each sample the weight
  ``w = exp(-kappa mean_d (tanh mu_aux - tanh mu_g)^2)`` (detached; the continuous form of
  COSIL's ADVISOR baseline), cut to 0 below ``--advisor-floor``. Where even a pure
  imitator of the history cannot match the guide, ``w`` is small and the control actor
  does not copy it there. Adapted: the paper's teacher is fixed; ours trains alongside,
  so ``pi_aux`` chases a moving guide at the actors' learning rate. ``--advisor-rl
  complement`` weights the control actor's SAC loss by ``1 - w`` as the paper does; the
  default keeps it whole, so that where imitation is possible the update is the published
  one (the guide's own SAC loss is never weighted).
- ``--imitation-target eps`` (Nguyen et al. 2022, COSIL): ``beta = exp(log_beta)`` is a
  dual variable, one Adam step per gradient step on ``-log_beta (D - eps)`` (our
  temperature's form): it rises while the batch divergence is above ``eps`` and falls
  below it. COSIL's code also adds ``+beta D`` to the critic's target, a bonus for
  diverging that contradicts its own actor penalty; we add no divergence to the target:
  the critic is shared with the guide, whose values must not price the control actor's
  divergence. Neither paper bounds ``beta``; where the target is out of reach (our guide
  sees what the control actor cannot) it grows until it overflows, so it is held at
  ``--imitation-weight-max`` (default 100).
- ``--guide-trust-region eps`` (Li et al. 2025, GPO): on the samples where the guide's
  reparameterised action ``a_g`` has a log-ratio ``log pi_g(a_g) - log pi_f(a_g)``
  outside ``[log(1 - eps), log(1 + eps)]``, the guide also minimises
  ``KL(pi_g || stop-grad pi_f)`` (pre-squash Gaussians, mean over action dimensions, mean
  over the batch, weight ``--guide-trust-weight``): the guide may not drift where the
  control actor cannot follow. Adapted: GPO is PPO with stored actions; ours is
  off-policy, so the ratio is taken at the guide's fresh sample (the tanh corrections of
  the two log-densities cancel, so it is exact in pre-squash space).
- ``--tgrl`` (Shenfeld et al. 2023, TGRL): ``beta`` is the multiplier of the constraint
  "the control actor does at least as well as a reward-only learner of the same input".
  The reference ``pi_ref(h)`` is a third actor trained by SAC alone on the shared critic
  (the control actor's temperature, as TGRL's two actors share one) and drives every
  other episode whole; after each evaluation ``beta`` moves by ``--tgrl-weight-step`` per
  1,000 steps, up when the control actor's deterministic return beats the reference's on
  the same seeds and down when it does not, never below 0. Adapted: TGRL compares the
  last 20 training returns of each every 1,000 steps; our control actor shares its
  episodes with the guide, so its own return is its evaluation's, which is paired with
  the reference's on the same seeds (the step is scaled to keep TGRL's rate). TGRL's
  second critic for the discounted teacher divergence is not built: the imitation term
  stays the published one-step ``D`` (that critic bootstraps from the reward critic's
  target in TGRL's code, and would cost a second twin critic). The teacher is fixed in
  the paper; ours trains alongside.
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
    sac_actor_loss,
    scan_gradient_steps,
    temperature_loss,
)
from guidedrl.algos.imitation import IMITATION
from guidedrl.algos.signals import GUIDED_SIGNALS, SAC_SIGNALS, ActorStep, Signal
from guidedrl.algos.soft import SoftCore, tune_from
from guidedrl.config import GuidedSACConfig, SACConfig
from guidedrl.inputs import Source

if TYPE_CHECKING:
    from guidedrl.config import TrainConfig

CONTROL_INPUT, GUIDE_INPUT = Source.HISTORY, Source.HISTORY_STATE


class _CoreAgent(struct.PyTreeNode):
    """What every guided SAC's agent holds."""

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


def _agent_type(signals: tuple[type[Signal], ...]) -> type:
    """The core's fields plus every signal's (``Signal.owns``), each None while its
    signal is off (no leaves: the published agent and its checkpoints are unchanged),
    named as before the signals were objects, so that earlier checkpoints resume."""
    owned = tuple(name for s in signals for name in s.owns)
    space = {"__annotations__": dict.fromkeys(owned, Any), **dict.fromkeys(owned)}
    space |= {"__module__": __name__, "__qualname__": "GuidedSACAgent"}
    return type("GuidedSACAgent", (_CoreAgent,), space)


GuidedSACAgent = _agent_type(GUIDED_SIGNALS + SAC_SIGNALS)


class GuidedSAC(Algorithm):
    name = "guided-sac"
    policy_kind = "gaussian"
    base_metrics = (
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
        self.signals: tuple[Signal, ...] = tuple(
            s(guided) for s in GUIDED_SIGNALS if s.wanted(guided)
        ) + tuple(s(sac) for s in SAC_SIGNALS if s.wanted(sac))
        acting = tuple(a for s in self.signals for a in s.acting)
        self.actor_names = ("control", "guide", *(name for name, _ in acting))
        self.actor_inputs = (CONTROL_INPUT, GUIDE_INPUT, *(source for _, source in acting))
        # the actors the objective trains, in the order of its ``actors`` argument
        self.trained = ("control", "guide", *(a for s in self.signals for a in s.actors))
        self.update = jax.jit(self._update, donate_argnums=0)

    @classmethod
    def from_config(cls, cfg: TrainConfig, act_dim: int) -> GuidedSAC:
        return cls(Settings.of(cfg), cfg.sac, cfg.guided, act_dim, tune_from=tune_from(cfg))

    def has(self, name: str) -> bool:
        """Whether the signal called ``name`` is on."""
        return any(s.name == name for s in self.signals)

    advisor = property(lambda self: self.has("advisor"))
    tuned_beta = property(lambda self: self.has("tuned-weight"))
    trust = property(lambda self: self.has("guide-trust-region"))
    tgrl = property(lambda self: self.has("reference-actor"))

    def split_metrics_by(self, name: str, index: int) -> None:
        """Entry ``index`` of the history input is the 0/1 observation ``name``: every
        signal may split its metrics by it (ADVISOR's weight). Call before the first
        update."""
        for s in self.signals:
            s.split_by(name, index)

    @property
    def metric_names(self) -> tuple[str, ...]:
        """The published update's metrics, then each signal's."""
        extra = ("beta",) if self.remedied else ()
        return self.base_metrics + extra + tuple(m for s in self.signals for m in s.metric_names)

    @property
    def sparse_metrics(self) -> tuple[str, ...]:
        """Each signal's metrics split by a 0/1 input (NaN where a batch has no sample on
        a side), beside the base's."""
        return super().sparse_metrics + tuple(m for s in self.signals for m in s.split_names)

    @property
    def remedied(self) -> bool:
        """Whether a signal that logs beta is on."""
        return any(s.logs_beta for s in self.signals)

    def init(self, key: jax.Array, history_dim: int, state_dim: int):
        k_f, k_g, k_c, key = jax.random.split(key, 4)
        core = self.core
        width = CONTROL_INPUT.width(history_dim, state_dim)
        control = core.init_actor(k_f, width)
        guide = core.init_actor(k_g, GUIDE_INPUT.width(history_dim, state_dim))
        critic = core.init_critic(k_c, core.critic_input.width(history_dim, state_dim))
        log_alpha = core.initial_log_alpha((2,))
        extra = {}
        for s in self.signals:  # their own keys, derived: the published keys are unchanged
            extra |= s.init_actors(core, k_f, width, state_dim)
        agent = core.fresh_agent(
            GuidedSACAgent, critic, log_alpha, key, control=control, guide=guide,
            **extra,
        )  # fmt: skip
        for s in self.signals:
            agent = agent.replace(**s.init_values(agent, state_dim))
        return agent

    def actor_params(self, agent) -> list[Any]:
        return [getattr(agent, name) for name in self.actor_names]

    def after_evaluation(self, agent, row: dict, steps: int):
        """Each signal's fields after the evaluation ``row`` (TGRL's multiplier)."""
        for s in self.signals:
            agent = s.after_evaluation(agent, row, steps)
        return agent

    def weight(self, agent):
        """The imitation weight a signal holds (COSIL's, TGRL's), or None: the flag's."""
        return next((w for s in self.signals if (w := s.weight(agent)) is not None), None)

    # --- pieces --------------------------------------------------------------------------

    def critic_target(self, agent, batch: Batch, key: jax.Array) -> jax.Array:
        alpha = jnp.exp(agent.log_alpha)
        if self.g.target_actor == "control":
            actor, source, a = agent.control, CONTROL_INPUT, alpha[0]
        else:
            actor, source, a = agent.guide, GUIDE_INPUT, alpha[1]
        return self.core.soft_target(actor, source, a, agent.critic_target, batch, key)

    def _scored_step(self, actors, critic, alpha, h, hs, cx, k_f, k_g):
        """Sample every trained actor that acts and score all in one critic call on a
        stacked batch (this CPU's matmuls run faster per row at 200 rows than at 100:
        benchmarks/update_ceiling.py; the guided update gained 1.05x); returns the
        :class:`ActorStep` and the guide's SAC loss."""
        core = self.core
        step = ActorStep(core, dict(zip(self.trained, actors, strict=True)), critic, alpha,
                         h, hs, cx, k_f, k_g)  # fmt: skip
        if any(s.needs_features for s in self.signals):  # the same pass, its trunk too
            a_f, step.logp_f, step.mean_f, step.log_std_f, step.features_f = (
                core.sample_with_features(step.actors["control"], h, k_f)
            )
        else:
            a_f, step.logp_f, step.mean_f, step.log_std_f = core.sample_with_stats(
                step.actors["control"], h, k_f
            )
        a_g, logp_g, step.mean_g, step.log_std_g = core.sample_with_stats(
            step.actors["guide"], hs, k_g
        )
        extra = [s.sample(step) for s in self.signals]
        acted = [a_f, a_g, *(a for e in extra for a in e)]
        n = len(acted)
        q = core.critic_net.apply(critic, jnp.concatenate([cx] * n), jnp.concatenate(acted))
        step.q_f, q_g, *rest = jnp.split(q, n, axis=-1)
        guide_loss = sac_actor_loss(alpha[1], logp_g, q_g)
        step.control_loss = sac_actor_loss(alpha[0], step.logp_f, step.q_f)
        step.target = jax.lax.stop_gradient(step.mean_g), jax.lax.stop_gradient(step.log_std_g)
        for s, e in zip(self.signals, extra, strict=True):
            if e:
                s.scored(step, rest[: len(e)])
                rest = rest[len(e) :]
        return step, logp_g, guide_loss

    def actors_objective(self, actors, critic, alpha, beta, h, hs, cx, k_f, k_g, extras=None):
        """Every actor's loss, summed: the guide's SAC loss on ``(h, s)``, the control
        actor's SAC loss on ``h`` plus ``beta * D(pi_f, pi_g)`` with the guide detached,
        and each signal's terms (ADVISOR's imitator, GPO's trust region, TGRL's
        reference), in signal order.

        ``actors`` is ``(control, guide)``, then each signal's trained actors
        (:attr:`trained`); ``beta`` is a signal's weight (:meth:`weight`) or None (the
        flag's). The losses share no parameters (the imitation targets and weights are
        stop-gradient), so the gradient of the sum with respect to ``actors`` is each
        actor's own gradient. ``extras`` are the signals' inputs (:meth:`Signal.inputs`).
        Returns the sum and ``(logp_f, logp_g, control SAC loss, imitation, guide loss,
        stats)``.
        """
        g = self.g
        step, logp_g, guide_loss = self._scored_step(actors, critic, alpha, h, hs, cx, k_f, k_g)
        step.extras = extras or {}
        if g.imitation == "none":
            imitation, weighted, beta = jnp.zeros(()), jnp.zeros(()), 0.0
        else:
            own = next((r for s in self.signals if (r := s.imitation(step)) is not None), None)
            if own is None:
                imitation = IMITATION[g.imitation](step.mean_f, step.log_std_f, *step.target)
                weighted = imitation
            else:
                imitation, weighted = own
            beta = g.imitation_weight if beta is None else beta
            for s in self.signals:
                beta = s.scale_beta(step, beta)
        step.stats["beta"] = beta
        total = guide_loss + step.control_loss + beta * weighted
        for s in self.signals:
            term = s.loss(step)
            if term is not None:
                total = total + term
        return total, (step.logp_f, logp_g, step.control_loss, imitation, guide_loss, step.stats)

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

    def _diagnostics(self, stats: dict, h: jax.Array) -> dict[str, jax.Array]:
        """The signals' metrics of one gradient step (NaN where a split is empty)."""
        out = {"beta": jnp.asarray(stats["beta"], jnp.float32)} if self.remedied else {}
        for s in self.signals:
            out |= s.diagnostics(stats, h)
        return out

    # --- the update ----------------------------------------------------------------------

    def _gradient_step(self, agent, batch: Batch):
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

        # Every actor's step; the guide's forward pass (pre-update parameters) also gives
        # the imitation target, so the guide is not run twice.
        actors = tuple(getattr(agent, name) for name in self.trained)
        extras = {}
        for s in self.signals:
            extras |= s.inputs(agent, batch)
        grad_fn = jax.value_and_grad(self.actors_objective, has_aux=True)
        (_, (logp_f, logp_g, control_loss, imitation, guide_loss, stats)), grads = grad_fn(
            actors, critic, alpha, self.weight(agent), h, hs, cx, k_f, k_g, extras
        )
        grads = dict(zip(self.trained, grads, strict=True))
        guide, guide_opt = adam_step(core.actor_tx, agent.guide, agent.guide_opt, grads["guide"])
        control, control_opt = adam_step(
            core.actor_tx, agent.control, agent.control_opt, grads["control"]
        )

        log_alpha, alpha_opt = core.tune(agent, self.temperature_loss, logp_f, logp_g)
        if self.g.alpha_mode == "shared":
            log_alpha = log_alpha.at[1].set(log_alpha[0])

        updates = {"control": control, "control_opt": control_opt}
        updates |= {"guide": guide, "guide_opt": guide_opt}
        for s in self.signals:
            updates |= s.apply(core, agent, grads, {"imitation": imitation, **extras})
        agent = core.advance(agent, critic, critic_opt, log_alpha, alpha_opt, key, **updates)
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
        metrics |= self._diagnostics(stats, h)
        return agent, metrics

    def _update(self, agent, batches: Batch):
        return scan_gradient_steps(self._gradient_step, agent, batches)

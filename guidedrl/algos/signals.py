"""Training signals: each extra loss, weight or schedule an actor-critic can carry is one
object that owns its flags, its part of the agent, its loss terms, its metrics and its
hooks. An algorithm is its core plus a tuple of signals; the core calls every hook of
every signal in order and never asks which signal it holds.

A signal declares

- ``fields``: the flags of the configuration section it owns (``GuidedSACConfig``'s, for
  the remedies below), and :meth:`wanted`, whether those flags turn it on;
- ``owns``: its fields of the agent (parameters, optimiser states, weights), ``None``
  while it is off, so that an agent without it has no such leaves and its checkpoints
  are those of the published update; ``actors``: which of them are actor parameters
  trained by the actors' objective (each with an Adam state ``<name>_opt``);
  ``acting``: the acting policies it adds (actor field, input);
- ``metric_names`` and ``logs_beta`` (whether the imitation weight is logged);

and implements the hooks it needs (the defaults do nothing):

=====================  =================================================================
``init_actors``        its actors' initial parameters (keys derived from the control
                       actor's, so that the published keys are unchanged)
``init_values``        its other fields' initial values
``weight``             the imitation weight ``beta`` it holds (COSIL, TGRL), or None
``sample``             actions of its own actors for the critic to score with the others'
                       (one critic call on a stacked batch)
``scored``             their Q values
``imitation``          the imitation term, where it computes it itself (ADVISOR)
``scale_beta``         ``beta`` rescaled (TD3+BC's normalisation)
``loss``               its term of the actors' objective (summed in signal order)
``apply``              its fields after the gradient step
``diagnostics``        its metrics of one gradient step
``after_evaluation``   its fields after an evaluation row (TGRL's multiplier)
``split_by``           a 0/1 input entry (the driving task's ``seen``) to split metrics by
=====================  =================================================================

The objective's traced values are an :class:`ActorStep`: the signals read it and add to
``step.stats``. The remedies of the imitation gap (``../shared/spec/imitation-gap.md``;
what each adapts from its paper is in :mod:`guidedrl.algos.guided_sac`'s docs) are
:class:`Advisor`, :class:`TunedWeight` (COSIL), :class:`NormalizedWeight`,
:class:`GuideTrustRegion` (GPO) and :class:`ReferenceActor` (TGRL); :data:`GUIDED_SIGNALS`
is their order, which fixes the order of the agent's fields, the metrics and the sum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import optax

from guidedrl.algos.base import (
    adam_step,
    clipped_double_q,
    sac_actor_loss,
    split_means,
    split_names,
)
from guidedrl.algos.belief import Belief, fresh_stats, normalise, update_stats
from guidedrl.algos.imitation import (
    IMITATION,
    PER_SAMPLE,
    advisor_weight,
    imitation_weight_loss,
    tgrl_weight_update,
    trust_region_loss,
)
from guidedrl.inputs import Source


@dataclass
class ActorStep:
    """What the actors' objective of one gradient step has computed (traced values):
    the inputs, the control actor's and the guide's samples and distributions, their
    SAC losses, and ``stats``, where each signal leaves what its other hooks need."""

    core: Any
    actors: dict[str, Any]  # name -> parameters, differentiated
    critic: Any
    alpha: Any
    h: Any
    hs: Any
    cx: Any
    k_f: Any
    k_g: Any
    logp_f: Any = None
    mean_f: Any = None
    log_std_f: Any = None
    q_f: Any = None
    mean_g: Any = None
    log_std_g: Any = None
    target: tuple = ()  # the guide's distribution, stop-gradient: the imitation target
    control_loss: Any = None
    features_f: Any = None  # the control actor's trunk output, where a signal reads it
    extras: dict[str, Any] = field(default_factory=dict)  # the signals' inputs (:meth:`inputs`)
    stats: dict[str, Any] = field(default_factory=dict)


class Signal:
    """One training signal (module docs). Subclasses set the class attributes and
    override the hooks they need."""

    name: ClassVar[str] = ""
    fields: ClassVar[tuple[str, ...]] = ()
    owns: ClassVar[tuple[str, ...]] = ()
    actors: ClassVar[tuple[str, ...]] = ()
    acting: ClassVar[tuple[tuple[str, Source], ...]] = ()
    logs_beta: ClassVar[bool] = False
    needs_features: ClassVar[bool] = False  # reads the control actor's trunk output

    def __init__(self, config: Any):
        self.config = config

    @classmethod
    def wanted(cls, config: Any) -> bool:
        """Whether the flags of ``config`` turn this signal on."""
        raise NotImplementedError

    @property
    def metric_names(self) -> tuple[str, ...]:
        return ()

    @property
    def split_names(self) -> tuple[str, ...]:
        """Those of :attr:`metric_names` split by :meth:`split_by`'s entry: NaN in a step
        whose batch has no sample on a side (sparse metrics, not divergence)."""
        return ()

    def init_actors(self, core, k_f: jax.Array, width: int, state_dim: int) -> dict[str, Any]:
        return {}

    def init_values(self, agent, state_dim: int) -> dict[str, Any]:
        return {}

    def inputs(self, agent, batch) -> dict[str, Any]:
        """Values the objective reads (``step.extras``) and :meth:`apply` gets back."""
        return {}

    def weight(self, agent):
        return None

    def sample(self, step: ActorStep) -> list:
        return []

    def scored(self, step: ActorStep, qs: list) -> None:
        pass

    def imitation(self, step: ActorStep):
        return None

    def scale_beta(self, step: ActorStep, beta):
        return beta

    def loss(self, step: ActorStep):
        return None

    def apply(self, core, agent, grads: dict[str, Any], out: dict[str, Any]) -> dict[str, Any]:
        return {}

    def diagnostics(self, stats: dict[str, Any], h: jax.Array) -> dict[str, jax.Array]:
        return {}

    def after_evaluation(self, agent, row: dict[str, Any], steps: int):
        return agent

    def split_by(self, name: str, index: int) -> None:
        pass


def _actor_step(core, name: str, agent, grads: dict[str, Any]) -> dict[str, Any]:
    """One Adam step of actor ``name`` on its own gradient."""
    opt = getattr(agent, f"{name}_opt")
    params, opt = adam_step(core.actor_tx, getattr(agent, name), opt, grads[name])
    return {name: params, f"{name}_opt": opt}


class Advisor(Signal):
    """``--imitation-weighting advisor`` (Weihs et al. 2021): a history-only imitator
    ``pi_aux`` whose miss weights each sample's imitation term; ``--advisor-rl
    complement`` weights the control actor's SAC loss by ``1 - w``."""

    name = "advisor"
    fields = ("imitation_weighting", "advisor_kappa", "advisor_floor", "advisor_rl")
    owns = ("aux", "aux_opt")
    actors = ("aux",)
    logs_beta = True

    def __init__(self, config):
        super().__init__(config)
        self.split: tuple[str, int] | None = None

    @classmethod
    def wanted(cls, config) -> bool:
        return config.imitation_weighting == "advisor"

    @property
    def metric_names(self) -> tuple[str, ...]:
        return ("imitation_weight", "aux_imitation_loss") + self.split_names

    @property
    def split_names(self) -> tuple[str, ...]:
        return () if self.split is None else split_names(f"imitation_weight_{self.split[0]}")

    def split_by(self, name: str, index: int) -> None:
        self.split = (name, index)

    def init_actors(self, core, k_f, width, state_dim):
        return {"aux": core.init_actor(jax.random.fold_in(k_f, 1), width)}

    def imitation(self, step: ActorStep):
        g, core, target = self.config, step.core, step.target
        mean_aux, log_std_aux = core.actor_net.apply(step.actors["aux"], step.h)
        step.stats["aux_imitation_loss"] = IMITATION[g.imitation](mean_aux, log_std_aux, *target)
        w = advisor_weight(mean_aux, target[0], g.advisor_kappa, g.advisor_floor)
        step.stats["w"] = w
        d = PER_SAMPLE[g.imitation](step.mean_f, step.log_std_f, *target)
        if g.advisor_rl == "complement":
            per_sample = step.alpha[0] * step.logp_f - clipped_double_q(step.q_f)
            step.control_loss = jnp.mean((1.0 - w) * per_sample)
        return jnp.mean(d), jnp.mean(w * d)

    def loss(self, step: ActorStep):
        return step.stats["aux_imitation_loss"]

    def apply(self, core, agent, grads, out):
        return _actor_step(core, "aux", agent, grads)

    def diagnostics(self, stats, h):
        w = stats["w"]
        out = {"imitation_weight": jnp.mean(w), "aux_imitation_loss": stats["aux_imitation_loss"]}
        if self.split is not None:
            name, index = self.split
            out |= split_means(w, h, index, f"imitation_weight_{name}")
        return out


class TunedWeight(Signal):
    """``--imitation-target eps`` (Nguyen et al. 2022, COSIL): ``beta = exp(log_beta)``, a
    dual variable moved by one Adam step per gradient step on ``-log_beta (D - eps)``,
    held at ``--imitation-weight-max``."""

    name = "tuned-weight"
    fields = ("imitation_target", "imitation_weight_lr", "imitation_weight_max")
    owns = ("log_beta", "beta_opt")
    logs_beta = True

    def __init__(self, config):
        super().__init__(config)
        self.tx = optax.adam(config.imitation_weight_lr)
        self.log_beta_max = float(math.log(config.imitation_weight_max))

    @classmethod
    def wanted(cls, config) -> bool:
        return config.imitation_target is not None

    def init_values(self, agent, state_dim):
        log_beta = jnp.log(jnp.asarray(self.config.imitation_weight, jnp.float32))
        return {"log_beta": log_beta, "beta_opt": self.tx.init(log_beta)}

    def weight(self, agent):
        return jnp.exp(agent.log_beta)

    def apply(self, core, agent, grads, out):
        g_beta = jax.grad(imitation_weight_loss)(
            agent.log_beta, out["imitation"], self.config.imitation_target
        )
        log_beta, beta_opt = adam_step(self.tx, agent.log_beta, agent.beta_opt, g_beta)
        log_beta = jnp.minimum(log_beta, self.log_beta_max)  # an infeasible target
        return {"log_beta": log_beta, "beta_opt": beta_opt}


class NormalizedWeight(Signal):
    """``--imitation-normalize`` (TD3+BC's balance, Fujimoto & Gu 2021): ``beta x
    mean|Q|``, so that the imitation term grows with the returns as the Q term does."""

    name = "normalized-weight"
    fields = ("imitation_normalize",)

    @classmethod
    def wanted(cls, config) -> bool:
        return bool(config.imitation_normalize)

    def scale_beta(self, step, beta):
        return beta * jax.lax.stop_gradient(jnp.mean(jnp.abs(step.q_f)))


class GuideTrustRegion(Signal):
    """``--guide-trust-region eps`` (Li et al. 2025, GPO): where the guide's fresh sample
    has a log-ratio to the control actor outside ``[log(1 - eps), log(1 + eps)]``, the
    guide also minimises ``KL(pi_g || stop-grad pi_f)`` (weight ``--guide-trust-weight``)."""

    name = "guide-trust-region"
    fields = ("guide_trust_region", "guide_trust_weight")
    logs_beta = True
    metric_names = ("guide_trust_loss", "guide_trust_fraction")

    @classmethod
    def wanted(cls, config) -> bool:
        return config.guide_trust_region is not None

    def loss(self, step: ActorStep):
        g, mean_g, log_std_g = self.config, step.mean_g, step.log_std_g
        noise = jax.random.normal(step.k_g, mean_g.shape, mean_g.dtype)
        u_g = mean_g + jnp.exp(log_std_g) * noise
        trust, outside = trust_region_loss(
            jax.lax.stop_gradient(u_g), mean_g, log_std_g, step.mean_f, step.log_std_f,
            g.guide_trust_region,
        )  # fmt: skip
        step.stats |= {"guide_trust_loss": trust, "guide_trust_fraction": outside}
        return g.guide_trust_weight * trust

    def diagnostics(self, stats, h):
        return {k: stats[k] for k in self.metric_names}


class ReferenceActor(Signal):
    """``--tgrl`` (Shenfeld et al. 2023, TGRL): a reward-only reference actor on the
    history (SAC on the shared critic at the control actor's temperature) drives every
    other episode; the imitation weight is the multiplier of "the control actor does at
    least as well as the reference", moved after each evaluation."""

    name = "reference-actor"
    fields = ("tgrl", "tgrl_weight_step")
    owns = ("ref", "ref_opt", "tgrl_beta")
    actors = ("ref",)
    acting = (("ref", Source.HISTORY),)
    logs_beta = True
    metric_names = ("ref_actor_loss", "ref_entropy")

    @classmethod
    def wanted(cls, config) -> bool:
        return bool(config.tgrl)

    def init_actors(self, core, k_f, width, state_dim):
        return {"ref": core.init_actor(jax.random.fold_in(k_f, 2), width)}

    def init_values(self, agent, state_dim):
        return {"tgrl_beta": jnp.asarray(self.config.imitation_weight, jnp.float32)}

    def weight(self, agent):
        return agent.tgrl_beta

    def sample(self, step: ActorStep):
        # its own key, derived so that the published keys are unchanged
        key = jax.random.fold_in(step.k_f, 1)
        a_r, logp_r, _, _ = step.core.sample_with_stats(step.actors["ref"], step.h, key)
        step.stats["logp_r"] = logp_r
        return [a_r]

    def scored(self, step: ActorStep, qs):
        logp_r = step.stats.pop("logp_r")
        step.stats["ref_actor_loss"] = sac_actor_loss(step.alpha[0], logp_r, qs[0])
        step.stats["ref_entropy"] = -jnp.mean(logp_r)

    def loss(self, step: ActorStep):
        return step.stats["ref_actor_loss"]

    def apply(self, core, agent, grads, out):
        return _actor_step(core, "ref", agent, grads)

    def diagnostics(self, stats, h):
        return {k: stats[k] for k in self.metric_names}

    def after_evaluation(self, agent, row, steps):
        """Move beta by the constraint's verdict on this evaluation, once learning has
        started (before the first gradient step both actors are their initial weights
        and the verdict means nothing)."""
        if int(agent.step) == 0:
            return agent
        step = self.config.tgrl_weight_step * steps / 1000.0
        beta = tgrl_weight_update(
            float(agent.tgrl_beta), row["eval_return_mean"], row["eval_ref_return_mean"], step
        )
        return agent.replace(tgrl_beta=jnp.asarray(beta, jnp.float32))


class BeliefSignal(Signal):
    """``--belief-weight`` on guided SAC's control actor (:mod:`guidedrl.algos.belief`):
    the head predicts the normalised state from the control actor's trunk, its NLL into
    the trunk; the guide, the critic and the imitation term are untouched."""

    name = "belief"
    fields = ("belief_weight",)  # of the sac section
    owns = Belief.owns
    actors = ("belief",)
    needs_features = True

    def __init__(self, config):
        super().__init__(config)
        self.belief = Belief(config.belief_weight)

    @classmethod
    def wanted(cls, config) -> bool:
        return config.belief_weight > 0

    @property
    def metric_names(self) -> tuple[str, ...]:
        return self.belief.metric_names

    @property
    def split_names(self) -> tuple[str, ...]:
        return self.belief.split_names

    def split_by(self, name: str, index: int) -> None:
        self.belief.split_by(name, index)

    def init_actors(self, core, k_f, width, state_dim):
        features = core.actor_net.hidden_sizes[-1]
        return {"belief": self.belief.init_head(jax.random.fold_in(k_f, 3), features, state_dim)}

    def init_values(self, agent, state_dim):
        return {"belief_stats": fresh_stats(state_dim)}

    def inputs(self, agent, batch):
        stats = update_stats(agent.belief_stats, batch.state)
        return {"belief_stats": stats, "belief_target": normalise(stats, batch.state)}

    def loss(self, step: ActorStep):
        target = step.extras["belief_target"]
        term, step.stats["belief"] = self.belief.loss(
            step.actors["belief"], step.features_f, target
        )
        return term

    def apply(self, core, agent, grads, out):
        return _actor_step(core, "belief", agent, grads) | {"belief_stats": out["belief_stats"]}

    def diagnostics(self, stats, h):
        return self.belief.metrics(stats["belief"], h)


SAC_SIGNALS: tuple[type[Signal], ...] = (BeliefSignal,)
"""Signals of the sac section that guided SAC carries too (after :data:`GUIDED_SIGNALS`)."""

GUIDED_SIGNALS: tuple[type[Signal], ...] = (
    Advisor,
    TunedWeight,
    NormalizedWeight,
    GuideTrustRegion,
    ReferenceActor,
)
"""Guided SAC's signals, in the order of the agent's fields, the metrics and the sum."""

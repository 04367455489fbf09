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

Remedies for the imitation gap (``../shared/spec/imitation-gap.md``), each off by default,
so that the published update is unchanged (bit for bit: the goldens pin it):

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

import math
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
    clipped_double_q,
    sac_actor_loss,
    scan_gradient_steps,
    temperature_loss,
)
from guidedrl.algos.soft import SoftCore, tune_from
from guidedrl.config import GuidedSACConfig, SACConfig
from guidedrl.inputs import Source

if TYPE_CHECKING:
    from guidedrl.config import TrainConfig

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
    # The remedies' state; None (no leaves, so the published agent and its checkpoints are
    # unchanged) when their flags are off.
    aux: Any = None  # --imitation-weighting advisor: the history-only auxiliary imitator
    aux_opt: Any = None
    log_beta: Any = None  # --imitation-target: the tuned imitation weight, log
    beta_opt: Any = None
    ref: Any = None  # --tgrl: the reward-only reference actor on the history
    ref_opt: Any = None
    tgrl_beta: Any = None  # --tgrl: the imitation weight, moved after each evaluation


def mse_imitation(mean_f, log_std_f, mean_g, log_std_g) -> jax.Array:
    """Mean squared error of the two deterministic actions ``tanh(mean)`` (at most 4)."""
    return jnp.mean((jnp.tanh(mean_f) - jnp.tanh(mean_g)) ** 2)


def kl_imitation(mean_f, log_std_f, mean_g, log_std_g) -> jax.Array:
    """Closed-form ``KL(N_f || N_g)`` of the pre-squash diagonal Gaussians, batch mean."""
    var_f, var_g = jnp.exp(2 * log_std_f), jnp.exp(2 * log_std_g)
    kl = log_std_g - log_std_f + (var_f + (mean_f - mean_g) ** 2) / (2 * var_g) - 0.5
    return jnp.mean(jnp.sum(kl, axis=-1))


IMITATION = {"mse": mse_imitation, "kl": kl_imitation}


def mse_per_sample(mean_f, log_std_f, mean_g, log_std_g) -> jax.Array:
    """:func:`mse_imitation` of each sample, ``(B,)``: mean over action dimensions."""
    return jnp.mean((jnp.tanh(mean_f) - jnp.tanh(mean_g)) ** 2, axis=-1)


def kl_per_sample(mean_f, log_std_f, mean_g, log_std_g) -> jax.Array:
    """:func:`kl_imitation` of each sample, ``(B,)``: sum over action dimensions."""
    var_f, var_g = jnp.exp(2 * log_std_f), jnp.exp(2 * log_std_g)
    kl = log_std_g - log_std_f + (var_f + (mean_f - mean_g) ** 2) / (2 * var_g) - 0.5
    return jnp.sum(kl, axis=-1)


PER_SAMPLE = {"mse": mse_per_sample, "kl": kl_per_sample}


def advisor_weight(mean_aux, mean_g, kappa: float, floor: float = 0.0) -> jax.Array:
    """ADVISOR's per-sample weight ``exp(-kappa mean_d (tanh mu_aux - tanh mu_g)^2)``, 0
    below ``floor``, detached: near 1 where a history-only imitator matches the guide,
    near 0 where it cannot."""
    miss = jnp.mean((jnp.tanh(mean_aux) - jnp.tanh(mean_g)) ** 2, axis=-1)
    w = jnp.exp(-kappa * miss)
    return jax.lax.stop_gradient(jnp.where(w < floor, 0.0, w))


def imitation_weight_loss(log_beta, divergence, target) -> jax.Array:
    """COSIL's dual step for ``beta``, written as our temperature's: ``-log_beta (D -
    target)`` with ``D`` detached, so gradient descent raises ``beta`` while ``D >
    target``."""
    return -log_beta * jax.lax.stop_gradient(divergence - target)


def gaussian_kl_mean(mean_p, log_std_p, mean_q, log_std_q) -> jax.Array:
    """``KL(N_p || N_q)`` of diagonal Gaussians per sample, ``(B,)``: mean over action
    dimensions (GPO's ``kl_divergence``)."""
    var_p, var_q = jnp.exp(2 * log_std_p), jnp.exp(2 * log_std_q)
    kl = log_std_q - log_std_p + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5
    return jnp.mean(kl, axis=-1)


def gaussian_log_ratio(u, mean_p, log_std_p, mean_q, log_std_q) -> jax.Array:
    """``log N_p(u) - log N_q(u)`` summed over action dimensions: the log-ratio of two
    squashed Gaussians at ``tanh(u)`` (the tanh corrections cancel)."""
    zp = (u - mean_p) * jnp.exp(-log_std_p)
    zq = (u - mean_q) * jnp.exp(-log_std_q)
    return jnp.sum(-0.5 * zp**2 - log_std_p + 0.5 * zq**2 + log_std_q, axis=-1)


def trust_region_loss(u, mean_g, log_std_g, mean_f, log_std_f, eps: float):
    """GPO's backtracking term of the guide: ``KL(pi_g || stop-grad pi_f)`` on the samples
    whose log-ratio at ``u`` leaves ``[log(1 - eps), log(1 + eps)]``, averaged over the
    whole batch; returns the loss and the fraction of samples outside."""
    mean_f, log_std_f = jax.lax.stop_gradient((mean_f, log_std_f))
    ratio = jax.lax.stop_gradient(gaussian_log_ratio(u, mean_g, log_std_g, mean_f, log_std_f))
    outside = (ratio > jnp.log1p(eps)) | (ratio < jnp.log1p(-eps))
    m = outside.astype(mean_g.dtype)
    return jnp.mean(m * gaussian_kl_mean(mean_g, log_std_g, mean_f, log_std_f)), jnp.mean(m)


def tgrl_weight_update(
    beta: float, control_return: float, reference_return: float, step: float
) -> float:
    """TGRL's multiplier step: ``beta + step`` when the control actor's return beats the
    reference's, else ``beta - step``; never below 0."""
    return max(0.0, beta + step if control_return > reference_return else beta - step)


class GuidedSAC(Algorithm):
    name = "guided-sac"
    policy_kind = "gaussian"
    actor_names = ("control", "guide")
    actor_inputs = (CONTROL_INPUT, GUIDE_INPUT)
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
        self.advisor = guided.imitation_weighting == "advisor"
        self.tuned_beta = guided.imitation_target is not None
        self.trust = guided.guide_trust_region is not None
        self.tgrl = guided.tgrl
        if self.tgrl:  # the reference acts too: a third acting policy, on the history
            self.actor_names = (*self.actor_names, "ref")
            self.actor_inputs = (*self.actor_inputs, CONTROL_INPUT)
        self.beta_tx = optax.adam(guided.imitation_weight_lr)
        self.log_beta_max = float(math.log(guided.imitation_weight_max))
        self.split = None  # (name, index into h) of a 0/1 entry to split the weight by
        self.update = jax.jit(self._update, donate_argnums=0)

    @classmethod
    def from_config(cls, cfg: TrainConfig, act_dim: int) -> GuidedSAC:
        return cls(Settings.of(cfg), cfg.sac, cfg.guided, act_dim, tune_from=tune_from(cfg))

    def split_metrics_by(self, name: str, index: int) -> None:
        """Also log the mean ADVISOR weight where entry ``index`` of the history input
        (a 0/1 entry of the current observation, such as the driving task's ``seen``) is 0
        and where it is 1, as ``imitation_weight_<name>0`` / ``..1``. Call before the first
        update; no effect without ADVISOR."""
        self.split = (name, index)

    @property
    def metric_names(self) -> tuple[str, ...]:
        """The published update's metrics, then those of each remedy that is on."""
        extra = ()
        if self.remedied:
            extra += ("beta",)
        if self.advisor:
            extra += ("imitation_weight", "aux_imitation_loss")
            if self.split is not None:
                extra += tuple(f"imitation_weight_{self.split[0]}{b}" for b in (0, 1))
        if self.trust:
            extra += ("guide_trust_loss", "guide_trust_fraction")
        if self.tgrl:
            extra += ("ref_actor_loss", "ref_entropy")
        return self.base_metrics + extra

    @property
    def remedied(self) -> bool:
        """Whether any remedy that logs beta is on."""
        return self.advisor or self.tuned_beta or self.trust or self.tgrl

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> GuidedSACAgent:
        k_f, k_g, k_c, key = jax.random.split(key, 4)
        core = self.core
        control = core.init_actor(k_f, CONTROL_INPUT.width(history_dim, state_dim))
        guide = core.init_actor(k_g, GUIDE_INPUT.width(history_dim, state_dim))
        critic = core.init_critic(k_c, core.critic_input.width(history_dim, state_dim))
        log_alpha = core.initial_log_alpha((2,))
        extra = {}
        if self.advisor:  # its own key, derived so that the published keys are unchanged
            k_aux = jax.random.fold_in(k_f, 1)
            extra["aux"] = core.init_actor(k_aux, CONTROL_INPUT.width(history_dim, state_dim))
        if self.tgrl:
            k_ref = jax.random.fold_in(k_f, 2)
            extra["ref"] = core.init_actor(k_ref, CONTROL_INPUT.width(history_dim, state_dim))
        agent = core.fresh_agent(
            GuidedSACAgent, critic, log_alpha, key, control=control, guide=guide, **extra
        )
        if self.tuned_beta:
            log_beta = jnp.log(jnp.asarray(self.g.imitation_weight, jnp.float32))
            agent = agent.replace(log_beta=log_beta, beta_opt=self.beta_tx.init(log_beta))
        if self.tgrl:
            agent = agent.replace(tgrl_beta=jnp.asarray(self.g.imitation_weight, jnp.float32))
        return agent

    def actor_params(self, agent: GuidedSACAgent) -> list[Any]:
        return [agent.control, agent.guide] + ([agent.ref] if self.tgrl else [])

    def after_evaluation(self, agent: GuidedSACAgent, row: dict, steps: int) -> GuidedSACAgent:
        """TGRL: move beta by the constraint's verdict on this evaluation, once learning
        has started (before the first gradient step both actors are their initial
        weights and the verdict means nothing)."""
        if not self.tgrl or int(agent.step) == 0:
            return agent
        step = self.g.tgrl_weight_step * steps / 1000.0
        beta = tgrl_weight_update(
            float(agent.tgrl_beta), row["eval_return_mean"], row["eval_ref_return_mean"], step
        )
        return agent.replace(tgrl_beta=jnp.asarray(beta, jnp.float32))

    # --- pieces --------------------------------------------------------------------------

    def critic_target(self, agent: GuidedSACAgent, batch: Batch, key: jax.Array) -> jax.Array:
        alpha = jnp.exp(agent.log_alpha)
        if self.g.target_actor == "control":
            actor, source, a = agent.control, CONTROL_INPUT, alpha[0]
        else:
            actor, source, a = agent.guide, GUIDE_INPUT, alpha[1]
        return self.core.soft_target(actor, source, a, agent.critic_target, batch, key)

    def actors_objective(self, actors, critic, alpha, beta, h, hs, cx, k_f, k_g):
        """Every actor's loss, summed: the guide's SAC loss on ``(h, s)`` (plus GPO's trust
        term), the control actor's SAC loss on ``h`` plus ``beta * D(pi_f, pi_g)`` with the
        guide detached (each sample's ``D`` weighted by ADVISOR's ``w``), and, with
        ADVISOR, the auxiliary imitator's ``D(pi_aux, pi_g)``.

        ``actors`` is ``(control, guide)``, then ``aux`` with ADVISOR, then ``ref`` with
        TGRL (its SAC loss at the control actor's temperature joins the sum); ``beta`` is
        the tuned weight (``--imitation-target``, ``--tgrl``) or None. The losses share no
        parameters (the imitation targets and weights are stop-gradient), so the gradient
        of the sum with respect to ``actors`` is each actor's own gradient. Computing them
        together lets the critic score every actor's actions in one call on a double (with
        TGRL, triple) batch: this CPU's
        matmuls run faster per row at 200 rows than at 100 (benchmarks/update_ceiling.py),
        and the guided update gained 1.05x (benchmarks/README.md). Returns the sum and
        ``(logp_f, logp_g, control SAC loss, imitation, guide loss, diagnostics)``.
        """
        core, g = self.core, self.g
        control, guide = actors[:2]
        a_f, logp_f, mean_f, log_std_f = core.sample_with_stats(control, h, k_f)
        a_g, logp_g, mean_g, log_std_g = core.sample_with_stats(guide, hs, k_g)
        acted = [a_f, a_g]
        if self.tgrl:  # its own key, derived so that the published keys are unchanged
            a_r, logp_r, _, _ = core.sample_with_stats(actors[-1], h, jax.random.fold_in(k_f, 1))
            acted.append(a_r)
        n = len(acted)
        q = core.critic_net.apply(critic, jnp.concatenate([cx] * n), jnp.concatenate(acted))
        q_f, q_g, *q_r = jnp.split(q, n, axis=-1)
        guide_loss = sac_actor_loss(alpha[1], logp_g, q_g)
        control_loss = sac_actor_loss(alpha[0], logp_f, q_f)
        target = jax.lax.stop_gradient(mean_g), jax.lax.stop_gradient(log_std_g)
        stats = {}
        if self.tgrl:
            stats["ref_actor_loss"] = sac_actor_loss(alpha[0], logp_r, q_r[0])
            stats["ref_entropy"] = -jnp.mean(logp_r)
        if g.imitation == "none":
            imitation, beta = jnp.zeros(()), 0.0
        elif self.advisor:
            mean_aux, log_std_aux = core.actor_net.apply(actors[2], h)
            stats["aux_imitation_loss"] = IMITATION[g.imitation](mean_aux, log_std_aux, *target)
            w = advisor_weight(mean_aux, target[0], g.advisor_kappa, g.advisor_floor)
            stats["w"] = w
            d = PER_SAMPLE[g.imitation](mean_f, log_std_f, *target)
            imitation = jnp.mean(d)
            stats["weighted_imitation"] = jnp.mean(w * d)
            if g.advisor_rl == "complement":
                per_sample = alpha[0] * logp_f - clipped_double_q(q_f)
                control_loss = jnp.mean((1.0 - w) * per_sample)
        else:
            imitation = IMITATION[g.imitation](mean_f, log_std_f, *target)
        if g.imitation != "none":
            beta = g.imitation_weight if beta is None else beta
            if g.imitation_normalize:
                # TD3+BC's balance (Fujimoto & Gu 2021): the Q term's gradient grows with the
                # returns, so the imitation weight grows with them too.
                beta = beta * jax.lax.stop_gradient(jnp.mean(jnp.abs(q_f)))
        stats["beta"] = beta
        weighted = stats.get("weighted_imitation", imitation)
        total = guide_loss + control_loss + beta * weighted
        if self.advisor:
            total = total + stats["aux_imitation_loss"]
        if self.trust:
            u_g = mean_g + jnp.exp(log_std_g) * jax.random.normal(k_g, mean_g.shape, mean_g.dtype)
            trust, outside = trust_region_loss(
                jax.lax.stop_gradient(u_g), mean_g, log_std_g, mean_f, log_std_f,
                g.guide_trust_region,
            )  # fmt: skip
            stats |= {"guide_trust_loss": trust, "guide_trust_fraction": outside}
            total = total + g.guide_trust_weight * trust
        if self.tgrl:
            total = total + stats["ref_actor_loss"]
        return total, (logp_f, logp_g, control_loss, imitation, guide_loss, stats)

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
        """The remedies' metrics of one gradient step (NaN where a split is empty)."""
        out = {}
        if not self.remedied:
            return out
        out["beta"] = jnp.asarray(stats["beta"], jnp.float32)
        if self.advisor:
            w = stats["w"]
            out["imitation_weight"] = jnp.mean(w)
            out["aux_imitation_loss"] = stats["aux_imitation_loss"]
            if self.split is not None:
                name, index = self.split
                on = (h[:, index] > 0.5).astype(w.dtype)
                for bit, m in ((0, 1.0 - on), (1, on)):
                    n = jnp.sum(m)
                    mean = jnp.sum(m * w) / jnp.maximum(n, 1.0)
                    out[f"imitation_weight_{name}{bit}"] = jnp.where(n > 0, mean, jnp.nan)
        if self.trust:
            out["guide_trust_loss"] = stats["guide_trust_loss"]
            out["guide_trust_fraction"] = stats["guide_trust_fraction"]
        if self.tgrl:
            out["ref_actor_loss"] = stats["ref_actor_loss"]
            out["ref_entropy"] = stats["ref_entropy"]
        return out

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

        # Every actor's step; the guide's forward pass (pre-update parameters) also gives
        # the imitation target, so the guide is not run twice.
        actors = (agent.control, agent.guide) + ((agent.aux,) if self.advisor else ())
        actors += (agent.ref,) if self.tgrl else ()
        beta = jnp.exp(agent.log_beta) if self.tuned_beta else agent.tgrl_beta
        grad_fn = jax.value_and_grad(self.actors_objective, has_aux=True)
        (_, (logp_f, logp_g, control_loss, imitation, guide_loss, stats)), grads = grad_fn(
            actors, critic, alpha, beta, h, hs, cx, k_f, k_g
        )
        g_f, g_g = grads[:2]
        guide, guide_opt = adam_step(core.actor_tx, agent.guide, agent.guide_opt, g_g)
        control, control_opt = adam_step(core.actor_tx, agent.control, agent.control_opt, g_f)

        log_alpha, alpha_opt = core.tune(agent, self.temperature_loss, logp_f, logp_g)
        if self.g.alpha_mode == "shared":
            log_alpha = log_alpha.at[1].set(log_alpha[0])

        actors = {"control": control, "control_opt": control_opt}
        actors |= {"guide": guide, "guide_opt": guide_opt}
        if self.advisor:
            aux, aux_opt = adam_step(core.actor_tx, agent.aux, agent.aux_opt, grads[2])
            actors |= {"aux": aux, "aux_opt": aux_opt}
        if self.tgrl:
            ref, ref_opt = adam_step(core.actor_tx, agent.ref, agent.ref_opt, grads[-1])
            actors |= {"ref": ref, "ref_opt": ref_opt}
        if self.tuned_beta:
            g_beta = jax.grad(imitation_weight_loss)(
                agent.log_beta, imitation, self.g.imitation_target
            )
            log_beta, beta_opt = adam_step(self.beta_tx, agent.log_beta, agent.beta_opt, g_beta)
            log_beta = jnp.minimum(log_beta, self.log_beta_max)  # an infeasible target
            actors |= {"log_beta": log_beta, "beta_opt": beta_opt}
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
        metrics |= self._diagnostics(stats, h)
        return agent, metrics

    def _update(self, agent: GuidedSACAgent, batches: Batch):
        return scan_gradient_steps(self._gradient_step, agent, batches)

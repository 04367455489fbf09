"""A belief head: the privileged state as a prediction target of the actor's trunk
(``../shared/spec/privileged-targets.md``, design 1).

A linear head on the last hidden layer of the actor (the trunk under the mean and
log-std layers) predicts the *normalised* state from the history as a Gaussian per
dimension (mean and log-variance) and is trained by negative log-likelihood; the loss,
scaled by ``--belief-weight``, also flows into the trunk. Nothing else changes: the
actor's objective, its input and its output layers are the published ones, so the state
shapes the features the history is read through and is never copied into an action.
The head is not part of the deployed policy (``policy.safetensors`` holds the actor
alone), and acting costs what it cost.

Adapted from Nguyen et al. 2020 (belief-grounded networks: an auxiliary belief
prediction on the recurrent actor-critic's features) and the representation part of Hu et
al. 2024 (Scaffolder), with one change both leave out: a *distribution* per dimension,
not a point, so that where the history cannot tell (a pedestrian behind a parked car) the
head predicts a wide Gaussian instead of averaging the cases away.

Normalisation: per dimension by the running mean and variance of every state the
gradient steps have drawn so far (Chan et al.'s parallel update, the current batch
included), held in the agent (``belief_stats``), so that a resumed run continues exactly.

Diagnostics (progress.csv, TensorBoard): ``belief_nll`` (mean per dimension, in nats,
with the ``0.5 log 2 pi`` constant), ``belief_r2`` (mean over dimensions) and
``belief_r2_<k>`` per dimension, both on the batch before the step that trains on it;
with a 0/1 observation such as the driving task's ``seen``, ``belief_nll_seen0`` and
``belief_nll_seen1``.
"""

from __future__ import annotations

import math
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from guidedrl.algos.base import adam_step, split_means, split_names

LOGVAR_MIN, LOGVAR_MAX = -10.0, 5.0
"""Clip of the predicted log-variance (of the normalised state: 0 is "as wide as the data")."""
VAR_FLOOR = 1e-6
"""Floor of a normalising variance (a constant state dimension)."""
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


class BeliefHead(nn.Module):
    """Features -> (mean, log-variance) of the normalised state, one Dense layer."""

    state_dim: int

    @nn.compact
    def __call__(self, features: jax.Array) -> tuple[jax.Array, jax.Array]:
        out = nn.Dense(2 * self.state_dim, name="belief")(features)
        mean, logvar = jnp.split(out, 2, axis=-1)
        return mean, jnp.clip(logvar, LOGVAR_MIN, LOGVAR_MAX)


def gaussian_nll(mean: jax.Array, logvar: jax.Array, target: jax.Array) -> jax.Array:
    """Negative log-likelihood of ``target`` under N(mean, exp(logvar)) per element."""
    return 0.5 * (logvar + (target - mean) ** 2 * jnp.exp(-logvar)) + _HALF_LOG_2PI


def r2_per_dim(mean: jax.Array, target: jax.Array, weight: jax.Array | None = None) -> jax.Array:
    """Coefficient of determination of ``mean`` for each column of ``target``; 0 for a
    column with no variance in the batch. ``weight`` (one 0/1 per row): only the rows
    where it is 1 (a recurrent window's valid steps)."""
    if weight is None:
        resid = jnp.sum((target - mean) ** 2, axis=0)
        total = jnp.sum((target - jnp.mean(target, axis=0)) ** 2, axis=0)
    else:
        w = weight[:, None]
        centre = jnp.sum(w * target, axis=0) / jnp.maximum(jnp.sum(weight), 1.0)
        resid = jnp.sum(w * (target - mean) ** 2, axis=0)
        total = jnp.sum(w * (target - centre) ** 2, axis=0)
    return jnp.where(total > 0, 1.0 - resid / jnp.maximum(total, 1e-12), 0.0)


def fresh_stats(state_dim: int) -> dict[str, jax.Array]:
    """No state seen yet: count 0, mean 0, sum of squared deviations 0."""
    zeros = jnp.zeros((state_dim,), jnp.float32)  # two buffers: the update donates both
    return {"count": jnp.zeros((), jnp.float32), "mean": zeros, "m2": jnp.zeros_like(zeros)}


def update_stats(
    stats: dict[str, jax.Array], x: jax.Array, weight: jax.Array | None = None
) -> dict[str, jax.Array]:
    """The running statistics with the rows of ``x`` added (Chan et al. 1979); with
    ``weight`` (one 0/1 per row), only the rows where it is 1."""
    if weight is None:
        n = jnp.asarray(x.shape[0], jnp.float32)
        mean_b = jnp.mean(x, axis=0)
        m2_b = jnp.sum((x - mean_b) ** 2, axis=0)
    else:
        n = jnp.sum(weight)
        w = weight[:, None]
        mean_b = jnp.sum(w * x, axis=0) / jnp.maximum(n, 1.0)
        m2_b = jnp.sum(w * (x - mean_b) ** 2, axis=0)
    total = stats["count"] + n
    delta = mean_b - stats["mean"]
    mean = stats["mean"] + delta * n / total
    m2 = stats["m2"] + m2_b + delta**2 * stats["count"] * n / total
    return {"count": total, "mean": mean, "m2": m2}


def normalise(stats: dict[str, jax.Array], x: jax.Array) -> jax.Array:
    var = stats["m2"] / jnp.maximum(stats["count"], 1.0)
    return (x - stats["mean"]) / jnp.sqrt(jnp.maximum(var, VAR_FLOOR))


class Belief:
    """The head's parameters, loss and metrics, for whichever algorithm carries it (SAC,
    asymmetric SAC, guided SAC's control actor): it owns the agent's fields ``belief``
    (the head), ``belief_opt`` (its Adam state, at the actor's learning rate) and
    ``belief_stats`` (the normalisation)."""

    name = "belief"
    owns = ("belief", "belief_opt", "belief_stats")

    def __init__(self, weight: float):
        self.weight = float(weight)
        self.state_dim = 0
        self.split: tuple[str, int] | None = None

    def split_by(self, name: str, index: int) -> None:
        self.split = (name, index)

    @property
    def metric_names(self) -> tuple[str, ...]:
        names = ("belief_nll", "belief_r2", *(f"belief_r2_{k}" for k in range(self.state_dim)))
        return names + self.split_names

    @property
    def split_names(self) -> tuple[str, ...]:
        """The NLL where the split's entry is 0 and where it is 1: NaN in a step whose batch
        has no sample on a side (the fully observable driving task always sees the
        pedestrian), so sparse metrics, not divergence."""
        return () if self.split is None else split_names(f"belief_nll_{self.split[0]}")

    def init_head(self, key: jax.Array, feature_dim: int, state_dim: int):
        """The head's parameters for a trunk ``feature_dim`` wide (its own key: the others
        are unchanged)."""
        self.state_dim = state_dim
        return BeliefHead(state_dim).init(key, jnp.zeros((1, feature_dim)))

    def init(self, key: jax.Array, feature_dim: int, state_dim: int, tx) -> dict[str, Any]:
        """The head's fields of a fresh agent: parameters, Adam state, statistics."""
        return self._fields(self.init_head(key, feature_dim, state_dim), tx)

    def _fields(self, params, tx) -> dict[str, Any]:
        """The agent's fields for head parameters ``params``: them, their Adam state, fresh
        statistics."""
        return {
            "belief": params,
            "belief_opt": tx.init(params),
            "belief_stats": fresh_stats(self.state_dim),
        }

    def init_twin(self, key: jax.Array, feature_dim: int, state_dim: int, tx) -> dict[str, Any]:
        """The fields of a head on each of the twin critics' trunks (``--belief-trunk
        critic``): two heads' parameters with a leading axis of 2, as the critic's."""
        self.state_dim = state_dim
        zeros = jnp.zeros((1, feature_dim))
        init = jax.vmap(lambda k: BeliefHead(state_dim).init(k, zeros))
        return self._fields(init(jax.random.split(key, 2)), tx)

    def twin_loss(self, params, features: jax.Array, target: jax.Array):
        """Each twin critic's head on its own trunk (``features``: ``(2, batch, width)``):
        the sum of the two weighted NLLs (as the critics' losses are summed), and the
        first head's ``out`` for :meth:`metrics`."""
        terms, out = jax.vmap(self.loss, in_axes=(0, 0, None))(params, features, target)
        return jnp.sum(terms), jax.tree.map(lambda x: x[0], out)

    def loss(
        self, params, features: jax.Array, target: jax.Array, weight: jax.Array | None = None
    ) -> tuple[jax.Array, dict]:
        """The weighted mean NLL of the normalised state ``target`` (the term added to the
        actor's loss), and what :meth:`metrics` reads. Rows are samples; ``weight`` (one
        0/1 per row, a recurrent window's valid steps): the mean over the rows where it
        is 1."""
        mean, logvar = BeliefHead(self.state_dim).apply(params, features)
        nll = gaussian_nll(mean, logvar, target)
        if weight is None:
            term = jnp.mean(nll)
        else:
            term = jnp.sum(weight[:, None] * nll) / jnp.maximum(jnp.sum(weight), 1.0)
            term = term / self.state_dim
        out = {"nll": nll, "mean": mean, "target": target, "weight": weight}
        return self.weight * term, out

    def metrics(self, out: dict, h: jax.Array) -> dict[str, jax.Array]:
        """The head's diagnostics of one gradient step (NaN where a split is empty), over
        the rows :meth:`loss` averaged."""
        nll = jax.lax.stop_gradient(out["nll"])
        w = out["weight"]
        r2 = r2_per_dim(jax.lax.stop_gradient(out["mean"]), out["target"], w)
        per_row = jnp.mean(nll, axis=-1)
        mean_nll = jnp.mean(nll) if w is None else jnp.sum(w * per_row) / jnp.maximum(w.sum(), 1)
        row = {"belief_nll": mean_nll, "belief_r2": jnp.mean(r2)}
        row |= {f"belief_r2_{k}": r2[k] for k in range(self.state_dim)}
        if self.split is not None:
            name, index = self.split
            row |= split_means(per_row, h, index, f"belief_nll_{name}", w)
        return row


class CarriesBelief:
    """What an algorithm whose actor may carry the head (``belief``: a :class:`Belief`,
    or None without ``--belief-weight``) says of it: its metrics after the algorithm's
    ``base_metrics``, and the NLL split by a 0/1 observation. Mixed in before
    :class:`~guidedrl.algos.base.Algorithm` (SAC, recurrent SAC)."""

    belief: Belief | None
    base_metrics: tuple[str, ...]

    @property
    def metric_names(self) -> tuple[str, ...]:
        return self.base_metrics + (self.belief.metric_names if self.belief else ())

    @property
    def sparse_metrics(self) -> tuple[str, ...]:
        return super().sparse_metrics + (self.belief.split_names if self.belief else ())

    def split_metrics_by(self, name: str, index: int) -> None:
        """The belief head's NLL, also where the 0/1 input entry ``index`` is 0 and 1."""
        if self.belief is not None:
            self.belief.split_by(name, index)

    def belief_step(
        self, agent, objective, stats, on: str = "actor", tx=None
    ) -> tuple[jax.Array, jax.Array, dict, dict]:
        """One Adam step of the network ``on`` (the actor; the critic with ``--belief-trunk
        critic``) and the head, both at ``tx`` (default the actor's rate), on
        ``objective(params, head) -> (total, (loss, aux, out))``: the network's own loss
        (SAC's actor loss, the TD loss), what rides with it (log pi, Q) and the head's
        ``out`` for :meth:`Belief.metrics`. Returns the loss, aux, the agent's new fields
        (``stats``, the updated normalisation, among them) and ``out``."""
        tx = self.core.actor_tx if tx is None else tx
        params, opt = getattr(agent, on), getattr(agent, f"{on}_opt")
        grad_fn = jax.value_and_grad(objective, argnums=(0, 1), has_aux=True)
        (_, (loss, aux, out)), (g_params, g_head) = grad_fn(params, agent.belief)
        params, opt = adam_step(tx, params, opt, g_params)
        head, head_opt = adam_step(tx, agent.belief, agent.belief_opt, g_head)
        updates = {on: params, f"{on}_opt": opt, "belief": head}
        updates |= {"belief_opt": head_opt, "belief_stats": stats}
        return loss, aux, updates, out

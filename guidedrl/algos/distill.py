"""A distilled student (``../shared/spec/privileged-targets.md``, design 2): the robotics
recipe of Chen et al. 2019 ("Learning by Cheating"), Lee et al. 2020 and RMA (Kumar et
al. 2021) on our harness.

A *teacher* — a finished run whose policy reads the privileged state (``--policy-input
state``) on the same task, trained first by the same command — is frozen. The student
reads the history only (it is the deployed policy). For ``--dagger-steps`` environment
steps the two act in turn, the teacher with a share that falls linearly from 1 to 0 (a
decaying mixture, DAgger's β schedule), and every gradient step regresses the student's
deterministic action ``tanh(mu_f(h))`` onto the teacher's ``tanh(mu_t(s))``, and its
log-std onto the teacher's, on the batch's states: uniform draws of the whole buffer, so
the states the student visited itself are labelled by the teacher too (DAgger, not
behaviour cloning of the teacher's episodes). Meanwhile the critic learns by the soft
backup on (history, state), as asymmetric SAC's does, so that it is ready when the second
phase starts: SAC fine-tunes the student on its own critic (``bc_loss`` stays logged as
the distance to the teacher's action, ``bc_log_std`` as that to its log-std).

The temperature: with ``--tune-alpha`` it starts at the teacher's last (its
``progress.csv``) and is held through the DAgger phase, then tuned. DAgger trains no
entropy term, so a temperature tuned meanwhile would grow without bound (the first pilot
student's reached 6e15 and its critic's loss inf by 55,000 steps); the student's spread
is the teacher's instead, the one that temperature was tuned for, and the critic's soft
backup uses it.

Adapted: Learning by Cheating and RMA distil by supervised learning alone; the spec asks
for SAC fine-tuning after it, whose critic we train from the start rather than from
scratch at the switch. The teacher's environment steps are the method's cost too: its
run's ``progress.csv`` holds them (``teacher_steps`` in this run's progress rows).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp

from guidedrl.algos.base import (
    Algorithm,
    Batch,
    Settings,
    adam_step,
    sac_actor_loss,
    scan_gradient_steps,
    temperature_loss,
)
from guidedrl.algos.sac import SACAgent
from guidedrl.algos.soft import SoftCore, tune_from
from guidedrl.config import ConfigError, DistillConfig, SACConfig
from guidedrl.inputs import Source
from guidedrl.networks import GaussianActor

if TYPE_CHECKING:
    from guidedrl.config import TrainConfig


class DistilledAgent(SACAgent):
    """SAC's agent (``actor``: the student, on the history; ``critic``: on (history,
    state)) and the frozen teacher, on the state."""

    teacher: Any = None


def load_teacher(run: str | Path, env: str):
    """``(flax parameters, hidden sizes, environment steps, last temperature)`` of a
    teacher run (the temperature None where its progress.csv has none); one line for a
    run that is not a finished state-reading SAC run of ``env``."""
    from guidedrl.policy import Policy

    run = Path(run)
    if not (run / "policy.safetensors").is_file():
        raise ConfigError(f"--teacher {run}: not a finished run (no policy.safetensors)")
    policy = Policy.load(run / "policy.safetensors")
    if policy.input.source is not Source.STATE or policy.kind != "gaussian":
        raise ConfigError(
            f"--teacher {run}: its policy reads {policy.input.source} ({policy.kind}); a "
            "teacher is a SAC run on the state (--policy-input state)"
        )
    if policy.meta.get("env") != env:
        raise ConfigError(f"--teacher {run} was trained on {policy.meta.get('env')!r}, not {env!r}")
    layers = {}
    for name, value in policy.params.items():
        layer, _, leaf = name.rpartition(".")
        layers.setdefault(layer, {})[leaf] = jnp.asarray(value)
    sizes = tuple(w.shape[1] for w, _ in policy._hidden)
    with open(run / "progress.csv", newline="") as f:
        last = list(csv.DictReader(f))[-1]
    alpha = float(last["alpha"]) if last.get("alpha") else None
    return {"params": layers}, sizes, int(last["step"]), alpha


class DistilledSAC(Algorithm):
    """The student and its teacher (module docs); the deployed policy is the student."""

    name = "distilled-sac"
    policy_kind = "gaussian"
    actor_names = ("control", "teacher")
    actor_inputs = (Source.HISTORY, Source.STATE)
    metric_names = (
        "critic_loss", "actor_loss", "bc_loss", "bc_log_std", "alpha", "entropy", "q_mean",
        "teacher_steps",
    )  # fmt: skip

    def __init__(self, settings: Settings, sac: SACConfig, distill: DistillConfig, act_dim: int,
                 env: str, update_after: int, tune_from: int = 0):  # fmt: skip
        self.tune_alpha = sac.tune_alpha
        loaded = load_teacher(distill.teacher, env)
        self.teacher_params, sizes, self.teacher_steps, self.teacher_alpha = loaded
        self.teacher_net = GaussianActor(sizes, act_dim)
        self.dagger_steps = distill.dagger_steps
        # one gradient step per environment step once update_after steps are stored
        self.dagger_updates = max(0, distill.dagger_steps - update_after)
        # a tuned temperature is held through DAgger (module docs)
        held = max(tune_from, self.dagger_updates)
        self.core = SoftCore(settings, sac, act_dim, Source.HISTORY_STATE, held)
        self.update = jax.jit(self._update, donate_argnums=0)

    @classmethod
    def from_config(cls, cfg: TrainConfig, act_dim: int) -> DistilledSAC:
        return cls(Settings.of(cfg), cfg.sac, cfg.distill, act_dim, cfg.env, cfg.update_after,
                   tune_from=tune_from(cfg))  # fmt: skip

    def second_actor_share(self) -> tuple[float, float, int]:
        """The teacher's share of acting: 1 at the start, 0 after ``--dagger-steps``."""
        return 1.0, 0.0, self.dagger_steps

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> DistilledAgent:
        core = self.core
        k_actor, k_critic, key = jax.random.split(key, 3)
        actor = core.init_actor(k_actor, Source.HISTORY.width(history_dim, state_dim))
        critic = core.init_critic(k_critic, core.critic_input.width(history_dim, state_dim))
        teacher = jax.tree.map(jnp.array, self.teacher_params)
        log_alpha = core.initial_log_alpha()
        if self.tune_alpha and self.teacher_alpha is not None:  # start at the teacher's
            log_alpha = jnp.log(jnp.float32(self.teacher_alpha))
        agent = core.fresh_agent(DistilledAgent, critic, log_alpha, key, actor=actor)
        return agent.replace(teacher=teacher)

    def actor_params(self, agent: DistilledAgent) -> list[Any]:
        return [agent.actor, agent.teacher]

    def _gradient_step(self, agent: DistilledAgent, batch: Batch):
        core = self.core
        key, k_target, k_actor = jax.random.split(agent.key, 3)
        alpha = jnp.exp(agent.log_alpha)
        y = core.soft_target(agent.actor, Source.HISTORY, alpha, agent.critic_target, batch,
                             k_target)  # fmt: skip
        critic, critic_opt, critic_loss, q_mean = core.critic_step(
            agent.critic, agent.critic_opt, batch, y
        )
        h, cx = Source.HISTORY.select(batch), core.critic_input.select(batch)
        t_mean, t_log_std = jax.lax.stop_gradient(
            self.teacher_net.apply(agent.teacher, batch.state)
        )
        label = jnp.tanh(t_mean)  # DAgger's labels: the teacher's action and spread
        dagger = agent.step < self.dagger_updates

        def objective(actor):
            a, logp, mean, log_std = core.sample_with_stats(actor, h, k_actor)
            sac = sac_actor_loss(alpha, logp, core.critic_net.apply(critic, cx, a))
            bc = jnp.mean((jnp.tanh(mean) - label) ** 2)
            spread = jnp.mean((log_std - t_log_std) ** 2)
            return jnp.where(dagger, bc + spread, sac), (sac, bc, spread, logp)

        grad_fn = jax.value_and_grad(objective, has_aux=True)
        (_, (sac, bc, spread, logp)), grads = grad_fn(agent.actor)
        actor, actor_opt = adam_step(core.actor_tx, agent.actor, agent.actor_opt, grads)
        log_alpha, alpha_opt = agent.log_alpha, agent.alpha_opt
        if self.tune_alpha:
            log_alpha, alpha_opt = core.tune(
                agent, lambda la, lp: temperature_loss(la, lp, core.target_entropy), logp
            )
        agent = core.advance(agent, critic, critic_opt, log_alpha, alpha_opt, key, actor=actor,
                             actor_opt=actor_opt)  # fmt: skip
        steps = jnp.asarray(self.teacher_steps, jnp.float32)
        values = (critic_loss, sac, bc, spread, alpha, -jnp.mean(logp), q_mean, steps)
        return agent, dict(zip(self.metric_names, values, strict=True))

    def _update(self, agent: DistilledAgent, batches: Batch):
        return scan_gradient_steps(self._gradient_step, agent, batches)


__all__ = ["DistilledSAC", "load_teacher"]

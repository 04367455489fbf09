"""Recurrent TD3: TD3 whose actor and critic each read the episode through their own
recurrent encoder (Ni, Eysenbach & Salakhutdinov 2022), on windows of consecutive steps.

As :mod:`~guidedrl.algos.td3` (target-policy smoothing, clipped double-Q, the actor and
the targets updated every ``policy_delay`` critic steps) with every loss averaged over
the valid steps of the windows, and as :mod:`~guidedrl.algos.recurrent_sac` for the
encoders: the target of step ``t`` reads the target actor's and the target critic's
encoders at ``t + 1``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import jax

from guidedrl.algos.base import Settings, scan_gradient_steps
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
from guidedrl.algos.td3 import TD3Agent, TD3Core
from guidedrl.config import RecurrentConfig, TD3Config
from guidedrl.inputs import Source
from guidedrl.networks import first_q

if TYPE_CHECKING:
    from guidedrl.config import TrainConfig


class RecurrentTD3(RecurrentAlgorithm):
    """Parameters: ``actor = {"encoder", "head"}``, ``critic = {"encoder", "head"}``."""

    name = "recurrent-td3"
    policy_kind = "deterministic"
    actor_names = ("control",)
    actor_inputs = (Source.HISTORY,)
    sparse_metrics = ("actor_loss",)  # NaN in a phase without a delayed actor step
    metric_names = ("critic_loss", "actor_loss", "q_mean")

    def __init__(self, settings: Settings, td3: TD3Config, rc: RecurrentConfig, act_dim: int):
        self.core = TD3Core(settings, td3, act_dim)
        self.act_noise = td3.act_noise
        self.spec = encoder_spec(rc)
        self.window, self.window_batch = rc.seq_len, rc.seq_batch
        self.update = jax.jit(self._update, donate_argnums=0)

    @classmethod
    def from_config(cls, cfg: TrainConfig, act_dim: int) -> RecurrentTD3:
        return cls(Settings.of(cfg), cfg.td3, cfg.recurrent, act_dim)

    def init(self, key: jax.Array, history_dim: int, state_dim: int) -> TD3Agent:
        """``history_dim`` is the observation's width (a recurrent policy has H = 0)."""
        core = self.core
        actor, critic, key = init_networks(
            self.spec, key, history_dim, core.act_dim, core.init_actor, core.init_critic
        )
        return core.fresh_agent(actor, critic, key)

    def actor_params(self, agent: TD3Agent) -> list[Any]:
        return [agent.actor]

    def _gradient_step(self, agent: TD3Agent, seq: SequenceBatch):
        core, spec = self.core, self.spec
        key, k_target = jax.random.split(agent.key)
        steps, next_steps = window_steps(seq)
        m = seq.mask

        _, za_next = encode(spec, agent.actor_target["encoder"], steps, next_steps, m)
        next_a = core.smoothed(core.actor_net.apply(agent.actor_target["head"], za_next), k_target)
        _, zq_next = encode(spec, agent.critic_target["encoder"], steps, next_steps, m)
        next_q = core.critic_net.apply(agent.critic_target["head"], zq_next, next_a)
        y = core.backup(seq.reward, seq.terminated, next_q)

        critic, critic_opt, critic_loss, q_mean = window_critic_step(
            core.critic_net, spec, core.critic_tx, agent.critic, agent.critic_opt, seq, y
        )
        agent = core.after_critic_step(agent, critic, critic_opt, key)

        def actor_loss_fn(params, s: TD3Agent):
            zq, _ = encode(spec, s.critic["encoder"], steps, next_steps, m)
            za, _ = encode(spec, params["encoder"], steps, next_steps, m)
            a = core.actor_net.apply(params["head"], za)
            q1 = first_q(core.critic_net, s.critic["head"], jax.lax.stop_gradient(zq), a)
            return -masked_mean(q1, m)

        agent, actor_loss = core.delayed_actor_step(agent, actor_loss_fn)
        return agent, {"critic_loss": critic_loss, "actor_loss": actor_loss, "q_mean": q_mean}

    def _update(self, agent: TD3Agent, batches: SequenceBatch):
        return scan_gradient_steps(self._gradient_step, agent, batches)

"""Algorithms: each a small module with its networks, losses and one jitted update.

An algorithm is built from its own section of the configuration plus the shared
:class:`~guidedrl.algos.base.Settings` (discount, polyak rate, learning rates, widths);
nothing else of a run (output directory, environment id, logging) reaches it.
"""

from __future__ import annotations

from guidedrl.algos.base import Algorithm, Batch, Settings
from guidedrl.config import TrainConfig
from guidedrl.inputs import Source


def settings(cfg: TrainConfig) -> Settings:
    return Settings(cfg.gamma, cfg.tau, cfg.actor_lr, cfg.critic_lr, cfg.hidden_sizes)


def tune_from(cfg: TrainConfig) -> int:
    """Gradient steps before a tuned temperature moves: 0 (``--tune-alpha-from
    update-after``), or those taken while actions are uniform random (``start-steps``):
    ``update_every`` for each update phase at a step ``update_after <= t <= start_steps``."""
    if cfg.sac.tune_alpha_from == "update-after":
        return 0
    e = cfg.update_every
    first = -(-max(cfg.update_after, 1) // e)  # the first update phase's step / e
    return max(0, cfg.start_steps // e - first + 1) * e


def make_algorithm(cfg: TrainConfig, act_dim: int) -> Algorithm:
    """The algorithm named by ``cfg.algo``, for an action space of ``act_dim`` dimensions."""
    common = settings(cfg)
    source = Source.parse(cfg.policy_input)
    after = tune_from(cfg)
    if cfg.algo == "sac":
        from guidedrl.algos.sac import SAC

        return SAC(common, cfg.sac, act_dim, actor_input=source, tune_from=after)
    if cfg.algo == "td3":
        from guidedrl.algos.td3 import TD3

        return TD3(common, cfg.td3, act_dim, input=source)
    if cfg.algo == "guided-sac":
        from guidedrl.algos.guided_sac import GuidedSAC

        return GuidedSAC(common, cfg.sac, cfg.guided, act_dim, tune_from=after)
    if cfg.algo == "asym-sac":
        from guidedrl.algos.sac import AsymmetricSAC

        return AsymmetricSAC(common, cfg.sac, act_dim, tune_from=after)
    if cfg.algo == "recurrent-sac":
        from guidedrl.algos.recurrent_sac import RecurrentSAC

        return RecurrentSAC(common, cfg.sac, cfg.recurrent, act_dim, tune_from=after)
    if cfg.algo == "recurrent-td3":
        from guidedrl.algos.recurrent_td3 import RecurrentTD3

        return RecurrentTD3(common, cfg.td3, cfg.recurrent, act_dim)
    raise ValueError(f"unknown algorithm {cfg.algo!r}")


__all__ = ["Algorithm", "Batch", "Settings", "make_algorithm"]

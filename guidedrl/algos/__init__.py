"""Algorithms: each a small module with its networks, losses and one jitted update."""

from __future__ import annotations

from guidedrl.algos.base import Algorithm, Batch
from guidedrl.config import TrainConfig


def make_algorithm(cfg: TrainConfig, act_dim: int) -> Algorithm:
    """The algorithm named by ``cfg.algo``, for an action space of ``act_dim`` dimensions."""
    if cfg.algo == "sac":
        from guidedrl.algos.sac import SAC

        return SAC(cfg, act_dim)
    if cfg.algo == "td3":
        from guidedrl.algos.td3 import TD3

        return TD3(cfg, act_dim)
    if cfg.algo == "guided-sac":
        from guidedrl.algos.guided_sac import GuidedSAC

        return GuidedSAC(cfg, act_dim)
    if cfg.algo == "asym-sac":
        from guidedrl.algos.sac import SAC

        # Asymmetric actor-critic: the actor on h_t, the critic on (h_t, s_t), no guide.
        sac = SAC(cfg, act_dim, actor_input="observation", critic_input="observation+state")
        sac.name = "asym-sac"
        return sac
    raise ValueError(f"unknown algorithm {cfg.algo!r}")


__all__ = ["Algorithm", "Batch", "make_algorithm"]

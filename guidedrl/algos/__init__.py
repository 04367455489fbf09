"""Algorithms: each a small module with its networks, losses and one jitted update.

An algorithm is a class deriving from :class:`~guidedrl.algos.base.Algorithm`, named by
its row of the algorithm table (:data:`guidedrl.config.algorithms.ALGORITHMS`), and
built by its ``from_config`` from its own section of the configuration plus the shared
:class:`~guidedrl.algos.base.Settings` (discount, polyak rate, learning rates, widths);
nothing else of a run (output directory, environment id, logging) reaches it. Shared
pieces: :mod:`.base` (batch, protocol, losses), :mod:`.soft` (the SAC family's core),
:mod:`.td3` (``TD3Core``), :mod:`.recurrent` (encoders and windows).
"""

from __future__ import annotations

from guidedrl.algos.base import Algorithm, Batch, Settings
from guidedrl.algos.soft import tune_from
from guidedrl.config import TrainConfig
from guidedrl.config.algorithms import ALGORITHMS


def make_algorithm(cfg: TrainConfig, act_dim: int) -> Algorithm:
    """The algorithm named by ``cfg.algo``, for an action space of ``act_dim`` dimensions."""
    return ALGORITHMS[cfg.algo].load().from_config(cfg, act_dim)


__all__ = ["Algorithm", "Batch", "Settings", "make_algorithm", "tune_from"]

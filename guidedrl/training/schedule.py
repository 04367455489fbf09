"""Which of guided SAC's two actors acts at each environment step.

- ``alternate-step``: the guide on even steps of every episode (0, 2, 4, ...), the control
  actor on odd ones; every episode starts with the guide.
- ``alternate-episode``: the guide for whole even episodes (0, 2, ...), the control actor
  for odd ones.
- ``guide-prob``: the guide with probability ``p`` at each step, from a seeded generator.
"""

from __future__ import annotations

import numpy as np

CONTROL, GUIDE = 0, 1


class Schedule:
    def __init__(self, kind: str, guide_prob: float | None, rng: np.random.Generator):
        if kind not in ("alternate-step", "alternate-episode", "guide-prob"):
            raise ValueError(f"unknown schedule {kind!r}")
        self.kind = kind
        self.guide_prob = guide_prob
        self.rng = rng

    def actor(self, episode: int, episode_step: int) -> int:
        """``GUIDE`` (1) or ``CONTROL`` (0) for step ``episode_step`` of episode ``episode``."""
        if self.kind == "alternate-step":
            return GUIDE if episode_step % 2 == 0 else CONTROL
        if self.kind == "alternate-episode":
            return GUIDE if episode % 2 == 0 else CONTROL
        return GUIDE if self.rng.random() < self.guide_prob else CONTROL

"""Which of guided SAC's two actors acts at each environment step.

- ``alternate-step``: the guide on even steps of every episode (0, 2, 4, ...), the control
  actor on odd ones; every episode starts with the guide.
- ``alternate-episode``: the guide for whole even episodes (0, 2, ...), the control actor
  for odd ones.
- ``guide-prob``: the guide with probability ``p`` at each step, from a seeded generator.
  With ``final`` (``--guide-prob-final``), ``p`` falls linearly from ``--guide-prob`` to
  ``final`` over the first ``decay`` of the training budget and stays there: the guide,
  which brakes late because it can see, drives less of the buffer as the control actor
  learns.

With ``--tgrl`` a third actor, the reward-only reference, drives every odd episode whole
(TGRL's alternation of whole episodes); the even ones follow the schedule above, as the
guided episodes ``0, 1, 2, ...`` of their own count under ``alternate-episode``.
"""

from __future__ import annotations

import numpy as np

CONTROL, GUIDE, REFERENCE = 0, 1, 2


class Schedule:
    def __init__(
        self,
        kind: str,
        guide_prob: float | None,
        rng: np.random.Generator,
        *,
        final: float | None = None,
        decay: float | None = None,
        steps: int | None = None,
        episodes: int | None = None,
    ):
        if kind not in ("alternate-step", "alternate-episode", "guide-prob"):
            raise ValueError(f"unknown schedule {kind!r}")
        if final is not None and (kind != "guide-prob" or not decay or not steps):
            raise ValueError("a decaying guide share needs guide-prob, a decay and a budget")
        self.kind = kind
        self.guide_prob = guide_prob
        self.rng = rng
        self.final, self.decay = final, decay
        self.steps, self.episodes = steps, episodes

    def progress(self, step: int, episode: int) -> float:
        """Fraction of the budget used: of ``steps``, or of ``episodes`` if further along."""
        done = step / self.steps
        if self.episodes:
            done = max(done, episode / self.episodes)
        return done

    def prob(self, step: int, episode: int) -> float:
        """The guide's probability of acting at environment step ``step`` of episode
        ``episode``."""
        if self.final is None:
            return self.guide_prob
        f = min(1.0, self.progress(step, episode) / self.decay)
        return self.guide_prob + (self.final - self.guide_prob) * f

    def actor(self, episode: int, episode_step: int, step: int = 0) -> int:
        """``GUIDE`` (1) or ``CONTROL`` (0) for step ``episode_step`` of episode ``episode``
        (environment step ``step`` of the run)."""
        if self.kind == "alternate-step":
            return GUIDE if episode_step % 2 == 0 else CONTROL
        if self.kind == "alternate-episode":
            return GUIDE if episode % 2 == 0 else CONTROL
        return GUIDE if self.rng.random() < self.prob(step, episode) else CONTROL


class WithReference:
    """``base`` on even episodes, the reference actor (``REFERENCE``, 2) on odd ones."""

    def __init__(self, base: Schedule):
        self.base = base

    def actor(self, episode: int, episode_step: int, step: int = 0) -> int:
        if episode % 2 == 1:
            return REFERENCE
        own = episode // 2 if self.base.kind == "alternate-episode" else episode
        return self.base.actor(own, episode_step, step)


class SingleActor:
    """The schedule of an algorithm with one acting policy: it always acts."""

    def actor(self, episode: int, episode_step: int, step: int = 0) -> int:
        return CONTROL

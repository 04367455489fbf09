"""Task presets: defaults that a task's spec fixes, stated once.

The pedestrian-crossing task (``shared/spec/pedestrian-crossing.md``) is discounted by
its own :data:`~guidedrl.envs.driving.config.DISCOUNT` (0.98) and trained for the
original's 10,000 episodes; every other task uses γ = 0.99 and the step budget alone.
"""

from __future__ import annotations

DEFAULT_GAMMA = 0.99
DRIVING_EPISODES = 10_000  # the original's training budget for the driving task


def _driving() -> tuple[tuple[str, ...], float]:
    from guidedrl.envs.driving.config import DISCOUNT
    from guidedrl.envs.driving.register import DRIVING_IDS

    return DRIVING_IDS, DISCOUNT


def task_gamma(env_id: str) -> float:
    """The discount of ``env_id``: its spec's, or :data:`DEFAULT_GAMMA`."""
    ids, discount = _driving()
    return discount if env_id in ids else DEFAULT_GAMMA


def task_episodes(env_id: str) -> int | None:
    """The training episode budget of ``env_id``, or None (the step budget alone)."""
    ids, _ = _driving()
    return DRIVING_EPISODES if env_id in ids else None

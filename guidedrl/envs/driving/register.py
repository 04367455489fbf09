"""Gymnasium ids of the pedestrian-crossing task.

``register_driving_tasks()`` registers both ids (idempotent). Keyword arguments of
``gymnasium.make`` go to :class:`~guidedrl.envs.driving.env.PedestrianCrossingEnv`:
``config=DrivingConfig(...)``, single config fields, ``render_mode="rgb_array"``.

>>> import gymnasium as gym
>>> register_driving_tasks()
>>> env = gym.make("guidedrl/PedestrianCrossing-PO-v0", r_crash=-50.0)
>>> env.unwrapped.observability, env.unwrapped.config.r_crash
('partial', -50.0)
"""

from __future__ import annotations

import gymnasium as gym

FULL_ID = "guidedrl/PedestrianCrossing-v0"
PARTIAL_ID = "guidedrl/PedestrianCrossing-PO-v0"
DRIVING_IDS = (FULL_ID, PARTIAL_ID)
_OBSERVABILITY = {FULL_ID: "full", PARTIAL_ID: "partial"}


def register_driving_tasks() -> None:
    """Register :data:`DRIVING_IDS` with Gymnasium unless already registered."""
    for env_id in DRIVING_IDS:
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="guidedrl.envs.driving.env:PedestrianCrossingEnv",
            kwargs={"observability": _OBSERVABILITY[env_id]},
            # The task truncates itself at config.time_limit_s, so that the class used
            # directly (benchmarks, evaluation) has the same episodes as gym.make's.
            max_episode_steps=None,
        )

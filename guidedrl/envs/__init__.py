"""Environments: the POMDP MuJoCo tasks, the wrappers they are built from, and the
occluded pedestrian-crossing driving task (:mod:`guidedrl.envs.driving`).

Importing :mod:`guidedrl` registers every id in :data:`POMDP_IDS` and
:data:`~guidedrl.envs.driving.DRIVING_IDS`.
"""

import gymnasium as gym

from guidedrl.envs.driving.register import DRIVING_IDS, register_driving_tasks
from guidedrl.envs.memory import MEMORY_ID, CueMemoryEnv, register_memory_task
from guidedrl.envs.pomdp import LAYOUTS, POMDP_IDS, make_pomdp, mask_dims, register_pomdp_tasks
from guidedrl.envs.wrappers import (
    HistoryObservation,
    MaskObservation,
    ObservationDropout,
    ObservationNoise,
    PrivilegedState,
)

register_pomdp_tasks()
register_driving_tasks()
register_memory_task()


def make(env_id: str, **kwargs) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)``: the one place guidedrl makes an environment."""
    return gym.make(env_id, **kwargs)


__all__ = [
    "MEMORY_ID",
    "CueMemoryEnv",
    "DRIVING_IDS",
    "LAYOUTS",
    "POMDP_IDS",
    "HistoryObservation",
    "MaskObservation",
    "ObservationDropout",
    "ObservationNoise",
    "PrivilegedState",
    "make",
    "make_pomdp",
    "mask_dims",
]

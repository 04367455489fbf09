"""Environments: the POMDP MuJoCo tasks, the wrappers they are built from, and the
occluded pedestrian-crossing driving task (:mod:`guidedrl.envs.driving`).

Importing :mod:`guidedrl` registers every id in :data:`POMDP_IDS` and
:data:`~guidedrl.envs.driving.DRIVING_IDS`. :func:`make` is the one place guidedrl
calls ``gymnasium.make``; :func:`check_id` and :func:`suggest` tell a user whether an
id can be made here and which ids they may have meant (all three in
:mod:`guidedrl.envs.making`).
"""

from __future__ import annotations

from guidedrl.envs.driving.register import DRIVING_IDS, register_driving_tasks
from guidedrl.envs.layouts import LAYOUTS
from guidedrl.envs.making import (
    check_id,
    import_env_module,
    make,
    quiet_versions,
    suggest,
)
from guidedrl.envs.memory import MEMORY_ID, CueMemoryEnv, register_memory_task
from guidedrl.envs.pomdp import (
    POMDP_IDS,
    POMDPEnv,
    make_pomdp,
    mask_dims,
    register_pomdp_tasks,
)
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
    "POMDPEnv",
    "PrivilegedState",
    "check_id",
    "import_env_module",
    "make",
    "make_pomdp",
    "mask_dims",
    "quiet_versions",
    "suggest",
]

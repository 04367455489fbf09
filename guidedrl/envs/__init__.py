"""Environments: the POMDP MuJoCo tasks and the wrappers they are built from.

Importing :mod:`guidedrl` registers every id in :data:`POMDP_IDS`.
"""

from guidedrl.envs.pomdp import LAYOUTS, POMDP_IDS, make_pomdp, mask_dims, register_pomdp_tasks
from guidedrl.envs.wrappers import (
    HistoryObservation,
    MaskObservation,
    ObservationDropout,
    ObservationNoise,
    PrivilegedState,
)

register_pomdp_tasks()

__all__ = [
    "LAYOUTS",
    "POMDP_IDS",
    "HistoryObservation",
    "MaskObservation",
    "ObservationDropout",
    "ObservationNoise",
    "PrivilegedState",
    "make_pomdp",
    "mask_dims",
]

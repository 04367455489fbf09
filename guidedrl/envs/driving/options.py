"""What a reset of the pedestrian-crossing task may set: the keys of a scenario
(:data:`OPTION_KEYS`), the pedestrian's behaviours (:data:`BEHAVIOURS`) and the limits of
an explicit option (:data:`OPTION_LIMITS`). Read by the config, which checks its training
ranges against them, and by :mod:`~guidedrl.envs.driving.scenario`, which draws and
checks scenarios.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from guidedrl.envs.driving.geometry import U_END, U_KERB

BEHAVIOURS = ("cross", "hesitate", "stop", "turn_back")
"""Pedestrian behaviours (the ``pedestrian_behaviour`` reset option).

- ``cross``: walk straight across to the far kerb.
- ``hesitate``: walk to the kerb line (the edge of the carriageway), wait there
  ``hesitation_s`` seconds, then cross.
- ``stop``: walk to the kerb line and stay there.
- ``turn_back``: walk ``turn_back_m`` metres into the carriageway, turn round and walk
  back to the spawn point.
"""

OPTION_KEYS = (
    "ego_speed_kmh",
    "pedestrian_speed_mps",
    "distance_m",
    "spawn_side",
    "spawn_index",
    "pedestrian_behaviour",
    "hesitation_s",
    "turn_back_m",
)
"""Keys of ``reset(options=...)``; each omitted key is drawn as in training."""

# Limits of explicit reset options: physically meaningful values, wider than training's.
OPTION_LIMITS = {
    "ego_speed_kmh": (0.0, math.nan),  # upper limit: the config's v_max
    "pedestrian_speed_mps": (0.0, 8.0),
    "distance_m": (0.0, 150.0),
    "hesitation_s": (0.0, 60.0),
    "turn_back_m": (0.0, U_END - 2.0 * U_KERB),  # 7 m: the width of the carriageway
}


def is_real(value: Any) -> bool:
    """A real number (a NumPy one too), not a bool."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )

"""The scenarios of the pedestrian-crossing task: what a reset may set, and how training
draws what it does not.

A scenario is a value for every key of :data:`OPTION_KEYS`: the ego car's initial speed
and distance to the crossing line, the pedestrian's gap (``spawn_side``,
``spawn_index``), walking speed and behaviour (:data:`BEHAVIOURS`). ``reset(options=...)``
sets some keys (:func:`check_options`) and :func:`draw_scenario` draws the others from
the config's training ranges, the same in every task version. The keys, behaviours and
limits themselves are in :mod:`~guidedrl.envs.driving.options`, below the config that
checks its ranges against them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from guidedrl.envs.driving.geometry import SPAWN_SIDES, STREET
from guidedrl.envs.driving.options import BEHAVIOURS, OPTION_KEYS, OPTION_LIMITS, is_real
from guidedrl.errors import ConfigError

if TYPE_CHECKING:
    from guidedrl.envs.driving.config import DrivingConfig


def draw_scenario(rng: np.random.Generator, config: DrivingConfig) -> dict[str, Any]:
    """One training scenario: a value for every key of :data:`OPTION_KEYS`.

    Every key is drawn on every call, in a fixed order, so a reset that sets some keys
    explicitly draws the others exactly as the same seed would without them.
    """
    c = config
    spawn = int(rng.integers(2 * len(STREET.spawn_x["near"])))
    return {
        "ego_speed_kmh": float(rng.uniform(*c.ego_speed_range_kmh)),
        "pedestrian_speed_mps": float(rng.uniform(*c.pedestrian_speed_range_mps)),
        "distance_m": float(rng.uniform(*c.distance_range_m)),
        "spawn_side": SPAWN_SIDES[spawn // 5],
        "spawn_index": spawn % 5,
        "pedestrian_behaviour": BEHAVIOURS[int(rng.choice(len(BEHAVIOURS), p=c.behaviour_probs))],
        "hesitation_s": float(rng.uniform(*c.hesitation_range_s)),
        "turn_back_m": float(rng.uniform(*c.turn_back_range_m)),
    }


def check_options(options: dict[str, Any], config: DrivingConfig) -> dict[str, Any]:
    """Validate ``reset`` options; raise :class:`ConfigError` (a ValueError) naming the key."""
    if not isinstance(options, dict):
        raise ConfigError(f"reset options must be a dict, got {options!r}")
    unknown = sorted(set(options) - set(OPTION_KEYS))
    if unknown:
        raise ConfigError(f"unknown reset option(s) {unknown}; known: {list(OPTION_KEYS)}")
    out: dict[str, Any] = {}
    for key, value in options.items():
        if key == "spawn_side":
            if value not in SPAWN_SIDES:
                raise ConfigError(
                    f"reset option spawn_side must be one of {SPAWN_SIDES}, got {value!r}"
                )
            out[key] = str(value)
        elif key == "pedestrian_behaviour":
            if value not in BEHAVIOURS:
                raise ConfigError(
                    f"reset option pedestrian_behaviour must be one of {BEHAVIOURS}, got {value!r}"
                )
            out[key] = str(value)
        elif key == "spawn_index":
            n = len(STREET.spawn_x["near"])
            if (
                not isinstance(value, int | np.integer)
                or isinstance(value, bool)
                or not (0 <= value < n)
            ):
                raise ConfigError(
                    f"reset option spawn_index must be an int in 0..{n - 1}, got {value!r}"
                )
            out[key] = int(value)
        else:
            lo, hi = OPTION_LIMITS[key]
            if key == "ego_speed_kmh":
                hi = 3.6 * config.v_max
            if not is_real(value) or not lo <= value <= hi:
                raise ConfigError(
                    f"reset option {key} must be a number in [{lo:g}, {hi:g}], got {value!r}"
                )
            out[key] = float(value)
    return out

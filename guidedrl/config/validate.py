"""The validators every configuration dataclass checks its fields with, so that the CLI,
study files and the Python API reject a bad value with the same one-line message naming
the flag (:func:`flag`) and the value."""

from __future__ import annotations

import math
from typing import Any

from guidedrl.config.algorithms import ALGOS, SECTIONS
from guidedrl.errors import ConfigError


def misplaced_section(algo: str, section: str) -> str | None:
    """Why a flag of config ``section`` may not be given to ``algo`` (``"applies to --algo
    guided-sac, not --algo sac"``), or None if ``algo`` reads that section. The CLI and
    study files both ask this, so that the rule is stated once."""
    if section in SECTIONS.get(algo, ()):
        return None
    users = [a for a in ALGOS if section in SECTIONS[a]]
    return f"applies to --algo {' or '.join(users)}, not --algo {algo}"


def flag(name: str) -> str:
    """The CLI flag of a config field: ``start_steps`` -> ``--start-steps``."""
    return "--" + name.replace("_", "-")


def positive(name: str, value: float) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and value > 0)
    ):
        raise ConfigError(f"{flag(name)} must be a positive number, got {value!r}")


def non_negative(name: str, value: float) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and value >= 0)
    ):
        raise ConfigError(f"{flag(name)} must be >= 0, got {value!r}")


def unit_interval(name: str, value: float, *, open_low: bool = False) -> None:
    ok = isinstance(value, int | float) and math.isfinite(value) and 0.0 <= value <= 1.0
    if not ok or (open_low and value == 0.0):
        side = "(0, 1]" if open_low else "[0, 1]"
        raise ConfigError(f"{flag(name)} must be in {side}, got {value!r}")


def choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(f"{flag(name)} must be one of {', '.join(choices)}, got {value!r}")


def check_env_id(env_id: str) -> None:
    """Raise :class:`ConfigError` for an id that is unknown or cannot be made here (e.g.
    the mujoco-py ``-v3`` tasks), suggesting close ids that can: see
    :func:`guidedrl.envs.check_id`."""
    from guidedrl.envs import check_id

    check_id(env_id)

"""The partially observable MuJoCo tasks (``../shared/spec/pomdp-tasks.md``).

Each task is a Gymnasium MuJoCo task whose observation has chosen dimensions
overwritten with zeros; the full observation is the privileged state in
``info["state"]``. ``gymnasium.make("guidedrl/POMDP-Hopper-v4")`` builds the
reference mask; ``mask="velocities"`` / ``"positions"`` give the position-only /
velocity-only variants of Ni et al. 2022 (the *named* part is hidden), a list of
indices gives any mask, and ``obs_noise_std`` / ``obs_dropout`` add sensor noise
and whole-observation dropout.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym

from guidedrl.envs.ids import VERSIONS, pomdp_id
from guidedrl.envs.wrappers import (
    MaskObservation,
    ObservationDropout,
    ObservationNoise,
    PrivilegedState,
)


@dataclass(frozen=True)
class TaskLayout:
    """Where the positions and velocities sit in a task's observation (0-based)."""

    positions: tuple[int, ...]
    velocities: tuple[int, ...]
    masked: tuple[int, ...]
    """The reference mask of the original work, translated to 0-based indices."""


def _r(a: int, b: int) -> tuple[int, ...]:
    return tuple(range(a, b + 1))


LAYOUTS: dict[str, TaskLayout] = {
    "HalfCheetah": TaskLayout(_r(0, 7), _r(8, 16), (4, 5, 9)),
    "Hopper": TaskLayout(_r(0, 4), _r(5, 10), (3, 4, 5, 6)),
    # cart x, sin(q1), sin(q2), cos(q1), cos(q2) | velocities 5-7 | constraint forces after
    "InvertedDoublePendulum": TaskLayout(_r(0, 4), _r(5, 7), (0, 3)),
    "Walker2d": TaskLayout(_r(0, 7), _r(8, 16), _r(8, 13)),
    "Swimmer": TaskLayout(_r(0, 2), _r(3, 7), _r(1, 5)),
}
POMDP_IDS = tuple(pomdp_id(t, v) for v in VERSIONS for t in LAYOUTS)


def mask_dims(task: str, mask: str | Sequence[int] = "default") -> tuple[int, ...]:
    """The 0-based observation indices zeroed for ``task`` under ``mask``."""
    if task not in LAYOUTS:
        raise ValueError(f"unknown POMDP task {task!r}; known: {sorted(LAYOUTS)}")
    layout = LAYOUTS[task]
    if isinstance(mask, str):
        named = {
            "default": layout.masked,
            "velocities": layout.velocities,  # hide velocities: positions only ("-P")
            "positions": layout.positions,  # hide positions: velocities only ("-V")
            "none": (),
        }
        if mask not in named:
            raise ValueError(f"unknown mask {mask!r}; use one of {sorted(named)} or a list")
        return named[mask]
    return tuple(int(i) for i in mask)


def make_pomdp(
    task: str,
    version: str,
    mask: str | Sequence[int] = "default",
    obs_noise_std: float = 0.0,
    obs_dropout: float = 0.0,
    **kwargs,
) -> gym.Env:
    """Build ``{task}-{version}`` with privileged state, a mask, and optional noise/dropout.

    Extra keyword arguments go to the underlying Gymnasium task.
    """
    if version not in VERSIONS:
        raise ValueError(f"unknown version {version!r}; known: {VERSIONS}")
    env = gym.make(f"{task}-{version}", **kwargs)
    env = PrivilegedState(env)
    env = MaskObservation(env, mask_dims(task, mask))
    if obs_noise_std > 0.0:
        env = ObservationNoise(env, obs_noise_std)
    if obs_dropout > 0.0:
        env = ObservationDropout(env, obs_dropout)
    return env


def register_pomdp_tasks() -> None:
    for version in VERSIONS:
        for task in LAYOUTS:
            env_id = pomdp_id(task, version)
            if env_id in gym.registry:
                continue
            gym.register(
                id=env_id,
                entry_point="guidedrl.envs.pomdp:make_pomdp",
                kwargs={"task": task, "version": version},
                # The inner task already carries its TimeLimit (1000 steps).
                max_episode_steps=None,
                disable_env_checker=True,
            )

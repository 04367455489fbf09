"""The partially observable MuJoCo tasks (``../shared/spec/pomdp-tasks.md``).

Each task is a Gymnasium MuJoCo task whose observation has chosen dimensions
overwritten with zeros; the full observation is the privileged state in
``info["state"]``. ``gymnasium.make("guidedrl/POMDP-Hopper-v4")`` builds the
reference mask; ``mask="velocities"`` / ``"positions"`` give the position-only /
velocity-only variants of Ni et al. 2022 (the *named* part is hidden), a list of
indices gives any mask, and ``obs_noise_std`` / ``obs_dropout`` add sensor noise
and whole-observation dropout.

The masked task is its own class, :class:`POMDPEnv`, built from the wrappers of
:mod:`guidedrl.envs.wrappers` around the Gymnasium task: ``env.unwrapped`` of a
``guidedrl/POMDP-*`` id is therefore the partially observable task (masked observation,
``info["state"]``), and ``check_env(env.unwrapped)`` checks what a policy sees.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from guidedrl.envs.ids import POMDP_PREFIX, VERSIONS, pomdp_id
from guidedrl.envs.layouts import LAYOUTS
from guidedrl.envs.making import make  # the one place guidedrl calls gymnasium.make
from guidedrl.envs.wrappers import (
    MaskObservation,
    ObservationDropout,
    ObservationNoise,
    PrivilegedState,
)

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


class POMDPEnv(gym.Env):
    """``{task}-{version}`` with privileged state, a mask, and optional noise/dropout.

    The fully observable task (with its own time limit) sits inside, wrapped by
    :class:`PrivilegedState`, :class:`MaskObservation` and, when asked,
    :class:`ObservationNoise` / :class:`ObservationDropout`; this class only forwards to
    that chain, so it observes exactly what the chain observes. Extra keyword arguments
    (``render_mode``, a -v5 task's ``reset_noise_scale``, ...) go to the Gymnasium task.

    >>> import gymnasium as gym, guidedrl
    >>> env = gym.make("guidedrl/POMDP-Hopper-v4")
    >>> obs, info = env.reset(seed=0)
    >>> type(env.unwrapped).__name__, float(env.unwrapped.reset(seed=0)[0][3])
    ('POMDPEnv', 0.0)
    """

    # MuJoCo's render modes; an instance carries its task's metadata (render_fps).
    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array", "depth_array"]}

    def __init__(
        self,
        task: str,
        version: str,
        mask: str | Sequence[int] = "default",
        obs_noise_std: float = 0.0,
        obs_dropout: float = 0.0,
        **kwargs: Any,
    ):
        if version not in VERSIONS:
            raise ValueError(f"unknown version {version!r}; known: {VERSIONS}")
        dims = mask_dims(task, mask)
        inner = make(f"{task}-{version}", **kwargs)
        env: gym.Env = MaskObservation(PrivilegedState(inner), dims)
        if obs_noise_std > 0.0:
            env = ObservationNoise(env, obs_noise_std)
        if obs_dropout > 0.0:
            env = ObservationDropout(env, obs_dropout)
        self._env = env
        self.task, self.version, self.masked = task, version, dims
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        self.metadata = dict(inner.metadata)
        self.render_mode = inner.render_mode

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)  # this class's np_random; the task seeds its own
        return self._env.reset(seed=seed, options=options)

    def step(self, action: Any):
        return self._env.step(action)

    def render(self):
        return self._env.render()

    def close(self) -> None:
        self._env.close()
        super().close()


def make_pomdp(task: str, version: str, **kwargs: Any) -> POMDPEnv:
    """:class:`POMDPEnv` ``(task, version, **kwargs)``, as ``gymnasium.make`` builds it."""
    return POMDPEnv(task, version, **kwargs)


def register_pomdp_tasks() -> None:
    # Gymnasium calls every -v4 id "out of date" once a -v5 of the same name exists; ours
    # are -v4 on purpose (the original's layout), so that notice is silenced for our own
    # -v4 ids only: the message names the id, every other warning is left alone.
    warnings.filterwarnings(
        "ignore",
        rf".*The environment {re.escape(POMDP_PREFIX)}\w+-{VERSIONS[0]} is out of date",
        DeprecationWarning,
    )
    for version in VERSIONS:
        for task in LAYOUTS:
            env_id = pomdp_id(task, version)
            if env_id in gym.registry:
                continue
            gym.register(
                id=env_id,
                entry_point="guidedrl.envs.pomdp:POMDPEnv",
                kwargs={"task": task, "version": version},
                # The inner task already carries its TimeLimit (1000 steps).
                max_episode_steps=None,
                disable_env_checker=True,
            )

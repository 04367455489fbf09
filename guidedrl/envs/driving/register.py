"""Gymnasium ids of the pedestrian-crossing task, generated from the presets table
:data:`~guidedrl.envs.driving.config.VERSIONS`.

``register_driving_tasks()`` registers, for each version ``<v>`` (``v0``, ``v1``, ``v2``),
``guidedrl/PedestrianCrossing-<v>`` (fully observable) and
``guidedrl/PedestrianCrossing-PO-<v>`` (partially observable); idempotent. ``v2`` is the
task to train on; ``v0`` (the task as first built) and ``v1`` (the first learnable
design) are kept to reproduce their results. Keyword arguments of ``gymnasium.make`` go
to :class:`~guidedrl.envs.driving.env.PedestrianCrossingEnv`: single config fields
(applied on top of the id's preset), ``config=DrivingConfig(...)`` (replaces it whole),
``render_mode="rgb_array"``.

>>> import gymnasium as gym
>>> register_driving_tasks()
>>> env = gym.make("guidedrl/PedestrianCrossing-PO-v2", r_crash=-80.0)
>>> env.unwrapped.observability, env.unwrapped.config.r_crash
('partial', -80.0)
"""

from __future__ import annotations

import gymnasium as gym

from guidedrl.envs.driving.config import VERSIONS, DrivingConfig


def driving_id(observability: str, version: str) -> str:
    """``guidedrl/PedestrianCrossing[-PO]-<version>``."""
    return f"guidedrl/PedestrianCrossing{'-PO' if observability == 'partial' else ''}-{version}"


# id -> (config, observability, version), every version oldest first, full before partial.
_TASKS = {
    driving_id(obs, version): (config, obs, version)
    for version, config in VERSIONS.items()
    for obs in ("full", "partial")
}
DRIVING_IDS = tuple(_TASKS)
"""Every id of the task, v0, v1 then v2, fully observable first in each."""
FULL_ID, PARTIAL_ID = driving_id("full", "v0"), driving_id("partial", "v0")
FULL_ID_V1, PARTIAL_ID_V1 = driving_id("full", "v1"), driving_id("partial", "v1")
FULL_ID_V2, PARTIAL_ID_V2 = driving_id("full", "v2"), driving_id("partial", "v2")
DRIVING_IDS_V0 = (FULL_ID, PARTIAL_ID)
DRIVING_IDS_V1 = (FULL_ID_V1, PARTIAL_ID_V1)
DRIVING_IDS_V2 = (FULL_ID_V2, PARTIAL_ID_V2)


def observability_and_version(env_id: str) -> tuple[str, str]:
    """``(observability, version)`` of a driving id: ``("partial", "v1")`` for
    ``guidedrl/PedestrianCrossing-PO-v1``; ValueError naming the known ids."""
    _, observability, version = _task(env_id)
    return observability, version


variant = observability_and_version  # the name until issue 42 (one word for one idea)


def driving_task_id(observability: str, version: str) -> str:
    """The id of ``observability`` (``full`` or ``partial``) in task ``version``
    (``v0``, ``v1``, ``v2``); ValueError naming the known pairs."""
    env_id = driving_id(observability, version)
    if env_id not in _TASKS:
        known = sorted(observability_and_version(i) for i in DRIVING_IDS)
        raise ValueError(f"no driving id is {observability!r} in {version!r}; known: {known}")
    return env_id


def task_spec(env_id: str) -> tuple[DrivingConfig, str]:
    """``(config, observability)`` of a driving id; ValueError naming the known ids."""
    config, observability, _ = _task(env_id)
    return config, observability


def _task(env_id: str) -> tuple[DrivingConfig, str, str]:
    if env_id not in _TASKS:
        raise ValueError(f"{env_id!r} is not a driving id; known: {list(DRIVING_IDS)}")
    return _TASKS[env_id]


def register_driving_tasks() -> None:
    """Register :data:`DRIVING_IDS` with Gymnasium unless already registered."""
    for env_id, (config, observability, _) in _TASKS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="guidedrl.envs.driving.env:PedestrianCrossingEnv",
            kwargs={"config": config, "observability": observability},
            # The task truncates itself at config.time_limit_s, so that the class used
            # directly (benchmarks, evaluation) has the same episodes as gym.make's.
            max_episode_steps=None,
        )

"""Gymnasium ids of the pedestrian-crossing task.

``register_driving_tasks()`` registers the six ids (idempotent): ``-v0`` and ``-PO-v0``,
the task as first built (:class:`~guidedrl.envs.driving.env.DrivingConfig`'s defaults,
the raw 10-entry observation); ``-v1`` and ``-PO-v1``, the learnable redesign
(:data:`~guidedrl.envs.driving.env.V1_CONFIG`: 0.2 s decisions, lane keeping, the
ego-relative observation, a reshaped reward); ``-v2`` and ``-PO-v2``, v1 whose near miss
costs more the faster the car passes (:data:`~guidedrl.envs.driving.env.V2_CONFIG`).
Keyword arguments of ``gymnasium.make`` go to
:class:`~guidedrl.envs.driving.env.PedestrianCrossingEnv`: single config fields
(applied on top of the id's config), ``config=DrivingConfig(...)`` (replaces it whole),
``render_mode="rgb_array"``.

>>> import gymnasium as gym
>>> register_driving_tasks()
>>> env = gym.make("guidedrl/PedestrianCrossing-PO-v0", r_crash=-50.0)
>>> env.unwrapped.observability, env.unwrapped.config.r_crash
('partial', -50.0)
"""

from __future__ import annotations

import gymnasium as gym

from guidedrl.envs.driving.env import V1_CONFIG, V2_CONFIG, DrivingConfig

FULL_ID = "guidedrl/PedestrianCrossing-v0"
PARTIAL_ID = "guidedrl/PedestrianCrossing-PO-v0"
FULL_ID_V1 = "guidedrl/PedestrianCrossing-v1"
PARTIAL_ID_V1 = "guidedrl/PedestrianCrossing-PO-v1"
FULL_ID_V2 = "guidedrl/PedestrianCrossing-v2"
PARTIAL_ID_V2 = "guidedrl/PedestrianCrossing-PO-v2"
DRIVING_IDS_V0 = (FULL_ID, PARTIAL_ID)
DRIVING_IDS_V1 = (FULL_ID_V1, PARTIAL_ID_V1)
DRIVING_IDS_V2 = (FULL_ID_V2, PARTIAL_ID_V2)
DRIVING_IDS = DRIVING_IDS_V0 + DRIVING_IDS_V1 + DRIVING_IDS_V2
"""Every id of the task, v0, v1 then v2, fully observable first in each."""
_TASKS = {
    FULL_ID: (DrivingConfig(), "full"),
    PARTIAL_ID: (DrivingConfig(), "partial"),
    FULL_ID_V1: (V1_CONFIG, "full"),
    PARTIAL_ID_V1: (V1_CONFIG, "partial"),
    FULL_ID_V2: (V2_CONFIG, "full"),
    PARTIAL_ID_V2: (V2_CONFIG, "partial"),
}


def variant(env_id: str) -> tuple[str, str]:
    """``(observability, version)`` of a driving id: ``("partial", "v1")`` for
    ``guidedrl/PedestrianCrossing-PO-v1``."""
    from guidedrl.envs.ids import parse_id

    task_spec(env_id)  # a driving id, or ValueError
    _, observability, version = parse_id(env_id)
    return observability, version


def driving_task_id(observability: str, version: str) -> str:
    """The id of ``observability`` (``full`` or ``partial``) in task ``version``
    (``v0``, ``v1``, ``v2``); ValueError naming the known pairs."""
    for env_id in DRIVING_IDS:
        if variant(env_id) == (observability, version):
            return env_id
    known = sorted({variant(i) for i in DRIVING_IDS})
    raise ValueError(f"no driving id is {observability!r} in {version!r}; known: {known}")


def task_spec(env_id: str) -> tuple[DrivingConfig, str]:
    """``(config, observability)`` of a driving id; ValueError naming the known ids."""
    if env_id not in _TASKS:
        raise ValueError(f"{env_id!r} is not a driving id; known: {list(DRIVING_IDS)}")
    return _TASKS[env_id]


def register_driving_tasks() -> None:
    """Register :data:`DRIVING_IDS` with Gymnasium unless already registered."""
    for env_id in DRIVING_IDS:
        if env_id in gym.registry:
            continue
        config, observability = _TASKS[env_id]
        kwargs = {"observability": observability}
        if env_id not in DRIVING_IDS_V0:
            kwargs["config"] = config
        gym.register(
            id=env_id,
            entry_point="guidedrl.envs.driving.env:PedestrianCrossingEnv",
            kwargs=kwargs,
            # The task truncates itself at config.time_limit_s, so that the class used
            # directly (benchmarks, evaluation) has the same episodes as gym.make's.
            max_episode_steps=None,
        )

"""The occluded pedestrian-crossing driving task (``../shared/spec/pedestrian-crossing.md``).

Pure Python + NumPy, no JAX. One room per job:

- :mod:`~guidedrl.envs.driving.env`: the environment, its config and reset options;
- :mod:`~guidedrl.envs.driving.geometry`: the street and line of sight;
- :mod:`~guidedrl.envs.driving.render`: top-down RGB frames and GIFs;
- :mod:`~guidedrl.envs.driving.policies`: non-learning reference controllers;
- :mod:`~guidedrl.envs.driving.evaluation`: the 1,000 fixed test scenarios and tables;
- :mod:`~guidedrl.envs.driving.register`: the Gymnasium ids.

Importing this package does not register the ids; call :func:`register_driving_tasks`.
"""

from guidedrl.envs.driving.env import (
    BEHAVIOURS,
    DISCOUNT,
    MODE_NAMES,
    OBS_NAMES,
    OPTION_KEYS,
    STATE_NAMES,
    DrivingConfig,
    PedestrianCrossingEnv,
)
from guidedrl.envs.driving.evaluation import (
    collision_course_scenarios,
    evaluate_driving,
    fixed_scenarios,
    summarise,
    summary_markdown,
    write_summary_csv,
    write_summary_markdown,
)
from guidedrl.envs.driving.policies import constant_speed, time_to_collision, ttc_brake
from guidedrl.envs.driving.register import DRIVING_IDS, register_driving_tasks
from guidedrl.envs.driving.render import record_gif

__all__ = [
    "collision_course_scenarios",
    "BEHAVIOURS",
    "DISCOUNT",
    "DRIVING_IDS",
    "MODE_NAMES",
    "OBS_NAMES",
    "OPTION_KEYS",
    "STATE_NAMES",
    "DrivingConfig",
    "PedestrianCrossingEnv",
    "constant_speed",
    "evaluate_driving",
    "fixed_scenarios",
    "record_gif",
    "register_driving_tasks",
    "summarise",
    "summary_markdown",
    "time_to_collision",
    "ttc_brake",
    "write_summary_csv",
    "write_summary_markdown",
]

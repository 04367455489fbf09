"""The occluded pedestrian-crossing driving task (``../shared/spec/pedestrian-crossing.md``).

Pure Python + NumPy, no JAX. One room per job:

- :mod:`~guidedrl.envs.driving.config`: what the task is (:class:`DrivingConfig`) and its
  versions as one table of presets (v2 the one to train on; v0, v1 kept to reproduce);
- :mod:`~guidedrl.envs.driving.scenario`: reset options and how training draws them;
- :mod:`~guidedrl.envs.driving.dynamics`: the action map, the car and the pedestrian;
- :mod:`~guidedrl.envs.driving.observation`: the sensor and the observation encodings;
- :mod:`~guidedrl.envs.driving.env`: the Gymnasium environment (events and reward);
- :mod:`~guidedrl.envs.driving.geometry`: the street and line of sight;
- :mod:`~guidedrl.envs.driving.render`: top-down RGB frames and GIFs;
- :mod:`~guidedrl.envs.driving.policies`: non-learning reference controllers;
- :mod:`~guidedrl.envs.driving.evaluation`: the 1,000 fixed test scenarios and tables;
- :mod:`~guidedrl.envs.driving.register`: the Gymnasium ids.

Importing this package does not register the ids; call :func:`register_driving_tasks`.
"""

from guidedrl.envs.driving.config import (
    DISCOUNT,
    V0_CONFIG,
    V1_CONFIG,
    V2_CONFIG,
    VERSIONS,
    DrivingConfig,
)
from guidedrl.envs.driving.dynamics import MODE_NAMES
from guidedrl.envs.driving.env import PedestrianCrossingEnv
from guidedrl.envs.driving.evaluation import (
    collision_course_scenarios,
    evaluate_driving,
    fixed_scenarios,
    summarise,
    summary_markdown,
    write_summary_csv,
    write_summary_markdown,
)
from guidedrl.envs.driving.observation import OBS_NAMES, RELATIVE_OBS_NAMES, STATE_NAMES
from guidedrl.envs.driving.options import BEHAVIOURS, OPTION_KEYS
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
    "RELATIVE_OBS_NAMES",
    "STATE_NAMES",
    "V0_CONFIG",
    "V1_CONFIG",
    "V2_CONFIG",
    "VERSIONS",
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

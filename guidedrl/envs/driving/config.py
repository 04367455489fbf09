"""What the pedestrian-crossing task is, as data: :class:`DrivingConfig` (dynamics,
sensor, scenario ranges, event thresholds, reward weights) and the task versions as one
table of presets, :data:`VERSIONS`, from which the Gymnasium ids are generated
(:mod:`~guidedrl.envs.driving.register`).

======  =========================  ==================================================
version preset                     what it is
======  =========================  ==================================================
``v0``  :data:`V0_CONFIG`          the task as first built; no agent learns it (kept
                                   for reproduction): 0.1 s decisions, raw world-frame
                                   observation (10 entries), per-step near-miss cost
``v1``  :data:`V1_CONFIG`          the first learnable design (kept for reproduction)
``v2``  :data:`V2_CONFIG`          **the task to train on**, ``DrivingConfig()``: v1
                                   whose near miss costs more the faster the car passes
======  =========================  ==================================================

Each field's docstring gives its v0 value where v0 differs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from guidedrl.envs.driving.geometry import EGO_LANE_Y, OFFROAD_Y
from guidedrl.envs.driving.options import BEHAVIOURS, OPTION_LIMITS, is_real
from guidedrl.errors import ConfigError

DISCOUNT = 0.98
"""The discount gamma of this task (spec: "Discount gamma = 0.98 for this task")."""

OBSERVABILITIES = ("full", "partial")
OBSERVATIONS = ("raw", "relative")


def _fail(name: str, why: str, value: Any) -> None:
    raise ConfigError(f"DrivingConfig.{name} {why}, got {value!r}")


@dataclass(frozen=True)
class DrivingConfig:
    """Everything about the task that is not the observability: dynamics, sensor,
    scenario distribution, event thresholds and reward weights.

    Its defaults are v2, the version to train on; v0 and v1 are the presets
    :data:`V0_CONFIG` and :data:`V1_CONFIG` of :data:`VERSIONS`. Pass one, or single
    fields on top of an id's preset, through ``gymnasium.make``::

        gym.make("guidedrl/PedestrianCrossing-PO-v2", config=V2_CONFIG.replace(r_crash=-80.0))
        gym.make("guidedrl/PedestrianCrossing-PO-v2", r_crash=-80.0)  # same thing
    """

    dt: float = 0.1
    """Integration (physics) step (s)."""
    action_repeat: int = 2
    """Physics steps one action is held for: the decision interval is ``action_repeat * dt``
    and :data:`DISCOUNT` applies per decision. A step's reward is the plain sum over its
    physics steps; an episode ends at the physics step its event happens. v0: 1 (0.1 s)."""
    time_limit_s: float = 30.0
    """Episodes end after this much simulated time (s; v0: 40); a car crawling at 20 km/h
    from the farthest start reaches the goal in about 27 s."""

    l_f: float = 1.105
    """Distance centre of gravity to front axle (m), Kong et al. 2015."""
    l_r: float = 1.738
    """Distance centre of gravity to rear axle (m), Kong et al. 2015."""
    v_max: float = 20.0
    """Top speed (m/s, 72 km/h); speed is clipped to ``[0, v_max]`` (no reversing)."""
    max_steer: float = 0.61
    """Front-wheel angle at steering action +-1 (rad, about 35 degrees)."""
    max_accel: float = 3.0
    """Acceleration at action +1 (m/s^2), a brisk passenger car."""
    max_brake: float = 8.0
    """Deceleration at action -1 (m/s^2): full braking on a dry road."""
    discrete_acceleration: bool = False
    """Quantise the acceleration action to the three levels of the original work:
    brake (< -1/3, ``-max_brake``), steady, accelerate (> 1/3, ``max_accel``). The action
    space stays the same Box."""
    brake_knee: float = 0.8
    """Shape of the acceleration map. Actions in ``[-brake_knee, 1]`` give ``max_accel``
    times the action (a range symmetric about 0); below ``-brake_knee`` the deceleration
    ramps linearly to ``max_brake`` at -1. 0 is v0's asymmetric map (``[-1, 0]`` to
    ``[-max_brake, 0]``), under which a uniformly random action averages -1.25 m/s^2, so
    a random car stops by itself; the mean is ``-(max_brake - max_accel)(1 - brake_knee)/4``
    in general."""
    lane_keeping: bool = True
    """Steer with a built-in lane-keeping controller (linear feedback on the lateral offset
    and heading, see :data:`~guidedrl.envs.driving.dynamics.LK_GAIN_Y`) and read the
    steering action as a residual on it: a steering action held at ``u`` settles the car
    ``u * lane_offset_m`` left of its lane centre. False (v0): the action is the wheel
    angle, ``u * max_steer``."""
    lane_offset_m: float = 0.5
    """With ``lane_keeping``: the lateral offset (m) a steering action held at +1 settles
    at; 0.85 m would put the car's side on the kerb line."""

    observation: str = "relative"
    """What ``obs`` holds. ``"raw"`` (v0): the 10 entries of
    :data:`~guidedrl.envs.driving.observation.OBS_NAMES`, world metres and radians, a
    hidden pedestrian as zeros (the road position (0, 0)). ``"relative"`` (v1, v2): the 15
    entries of :data:`~guidedrl.envs.driving.observation.RELATIVE_OBS_NAMES`: ego-relative
    and scaled to about unit size, the remaining time, and the pedestrian's entries
    multiplied by the ``seen`` flag, so "not seen" is the flag alone and no position."""
    timeout_terminates: bool = True
    """At ``time_limit_s`` end the episode as ``terminated`` (a deadline that is part of
    the task, Pardo et al. 2018, "Time limits in reinforcement learning") rather than
    ``truncated``, which bootstraps (v0), so that a time-out costs a learner nothing. Meant
    for ``observation="relative"``, which observes the remaining time (the task stays
    Markov)."""

    sensor_range_m: float = 50.0
    """Partially observable task: the pedestrian is seen only within this range (m)."""
    sensor_offset_m: float = 1.0
    """The sensor sits this far ahead of the centre of gravity (m), at the windscreen."""
    ego_noise_std: tuple[float, float, float, float] = (0.1, 0.1, 0.1, 0.01)
    """Partially observable task: std of the noise on ego (x, y, v, psi) (m, m, m/s, rad)."""
    pedestrian_noise_std: tuple[float, float, float, float] = (0.2, 0.2, 0.2, 0.05)
    """Partially observable task: std of the noise on a seen pedestrian's (x, y, v, theta)."""

    ego_speed_range_kmh: tuple[float, float] = (20.0, 50.0)
    """Training: initial ego speed uniform in this range (km/h)."""
    pedestrian_speed_range_mps: tuple[float, float] = (0.5, 4.0)
    """Training: pedestrian walking speed uniform in this range (m/s)."""
    distance_range_m: tuple[float, float] = (10.0, 70.0)
    """Training: initial distance ego centre to the pedestrian's crossing line (m)."""
    behaviour_probs: tuple[float, float, float, float] = (0.7, 0.1, 0.1, 0.1)
    """Training: probabilities of the behaviours ``cross, hesitate, stop, turn_back``;
    ``(1, 0, 0, 0)`` switches the random behaviour off."""
    hesitation_range_s: tuple[float, float] = (0.5, 3.0)
    """Training: how long a hesitating pedestrian waits at the kerb line (s)."""
    turn_back_range_m: tuple[float, float] = (0.5, 3.0)
    """Training: how far into the carriageway a turning-back pedestrian walks (m)."""

    collision_distance_m: float = 1.5
    """Centre distance below which the car hits the pedestrian (m)."""
    near_miss_distance_m: float = 3.0
    """Centre distance below which (and above the collision distance) is a near miss (m)."""

    r_target: float = 20.0
    """Reward for reaching the goal line without a collision (v0: 10)."""
    r_near: float = -5.0
    """Reward for passing within the near-miss band (<= 0; v0: -1 at every such step)."""
    r_crash: float = -50.0
    """Reward for a collision, which ends the episode (<= 0; v0: -20)."""
    r_offroad: float = -10.0
    """Reward for leaving the road, which ends the episode (<= 0)."""
    r_progress: float = 0.3
    """Progress reward per step when driving along the road at ``progress_speed_kmh``;
    proportional to the distance gained, so standing still earns nothing (v0: 0.1)."""
    progress_speed_kmh: float = 30.0
    """Speed that earns the full ``r_progress`` per step (km/h; v0: 50)."""
    progress_capped: bool = True
    """No progress reward for speed beyond ``progress_speed_kmh`` (a speed limit): the
    distance counted per physics step is at most ``progress_speed * dt``. False (v0): the
    reward keeps growing with speed up to ``v_max``."""
    creep_speed_kmh: float = 10.0
    """Progress counts only the distance gained beyond creeping at this speed (km/h):
    the reward per physics step is ``r_progress * max(0, dx - creep dt) / ((progress_speed
    - creep) dt)``, zero for a car at or below it. 0 (v0): all distance counts, also
    negative."""
    r_crash_per_kmh: float = -2.0
    """Added to ``r_crash`` per km/h of impact speed (<= 0): a harder hit costs more (v0:
    0)."""
    r_near_per_kmh: float = -1.0
    """Added to ``r_near`` per km/h of the car's speed at the end of the step that pays it
    (<= 0): passing close at speed costs more than edging past a pedestrian who stands at
    the kerb. With ``r_near_per_kmh >= r_crash_per_kmh`` and ``r_near >= r_crash`` a near
    miss always costs less than a crash at the same speed (v0, v1: 0)."""
    near_miss_once: bool = True
    """Pay ``r_near`` once per episode, at the first step within the near-miss band, rather
    than at every step there (v0), which sums to more than a crash for a car standing
    beside a pedestrian waiting at the kerb."""

    def __post_init__(self) -> None:
        self._check_types()
        self._check_values()

    def _check_types(self) -> None:
        """Each field of its declared type (tuples of floats, ints as int)."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == "bool":
                if not isinstance(value, bool):
                    _fail(f.name, "must be True or False", value)
            elif f.type == "int":
                if isinstance(value, bool) or not isinstance(value, int | np.integer):
                    _fail(f.name, "must be an integer", value)
                object.__setattr__(self, f.name, int(value))
            elif f.type == "str":
                if not isinstance(value, str):
                    _fail(f.name, "must be a string", value)
            elif f.type == "float":
                if not is_real(value) or not math.isfinite(value):
                    _fail(f.name, "must be a finite number", value)
            else:
                if not isinstance(value, tuple | list) or not all(
                    is_real(v) and math.isfinite(v) for v in value
                ):
                    _fail(f.name, "must be a tuple of finite numbers", value)
                object.__setattr__(self, f.name, tuple(float(v) for v in value))

    def _check_values(self) -> None:
        """Each field in its range, and the fields consistent with each other."""
        for name in (
            "dt",
            "time_limit_s",
            "l_f",
            "l_r",
            "v_max",
            "max_steer",
            "max_accel",
            "max_brake",
            "sensor_range_m",
            "collision_distance_m",
            "near_miss_distance_m",
            "progress_speed_kmh",
        ):
            if not getattr(self, name) > 0:
                _fail(name, "must be > 0", getattr(self, name))
        if self.action_repeat < 1:
            _fail("action_repeat", "must be >= 1", self.action_repeat)
        if self.observation not in OBSERVATIONS:
            _fail("observation", f"must be one of {OBSERVATIONS}", self.observation)
        if not 0.0 <= self.brake_knee < 1.0:
            _fail("brake_knee", "must be in [0, 1)", self.brake_knee)
        if self.max_accel * self.brake_knee > self.max_brake:
            _fail("brake_knee", "must keep max_accel * brake_knee <= max_brake", self.brake_knee)
        if not 0.0 <= self.lane_offset_m < OFFROAD_Y - abs(EGO_LANE_Y):
            _fail(
                "lane_offset_m",
                f"must be in [0, {OFFROAD_Y - abs(EGO_LANE_Y):g})",
                self.lane_offset_m,
            )
        if not 0.0 <= self.creep_speed_kmh < self.progress_speed_kmh:
            _fail("creep_speed_kmh", "must be in [0, progress_speed_kmh)", self.creep_speed_kmh)
        if self.max_steer >= 0.5 * math.pi:
            _fail("max_steer", "must be below pi/2", self.max_steer)
        if self.near_miss_distance_m <= self.collision_distance_m:
            _fail(
                "near_miss_distance_m",
                "must exceed collision_distance_m",
                self.near_miss_distance_m,
            )
        for name in ("r_near", "r_crash", "r_offroad", "r_crash_per_kmh", "r_near_per_kmh"):
            if getattr(self, name) > 0:
                _fail(name, "must be <= 0", getattr(self, name))
        for name in ("ego_noise_std", "pedestrian_noise_std"):
            value = getattr(self, name)
            if len(value) != 4 or min(value) < 0:
                _fail(name, "must be 4 standard deviations >= 0", value)
        for name, lo, hi in (
            ("ego_speed_range_kmh", 0.0, 3.6 * self.v_max),
            ("pedestrian_speed_range_mps", 0.0, OPTION_LIMITS["pedestrian_speed_mps"][1]),
            ("distance_range_m", 0.0, OPTION_LIMITS["distance_m"][1]),
            ("hesitation_range_s", 0.0, OPTION_LIMITS["hesitation_s"][1]),
            ("turn_back_range_m", 0.0, OPTION_LIMITS["turn_back_m"][1]),
        ):
            value = getattr(self, name)
            if len(value) != 2 or not lo <= value[0] <= value[1] <= hi:
                _fail(name, f"must be (low, high) with {lo} <= low <= high <= {hi:g}", value)
        p = self.behaviour_probs
        if len(p) != len(BEHAVIOURS) or min(p) < 0 or abs(sum(p) - 1.0) > 1e-6:
            _fail("behaviour_probs", f"must be {len(BEHAVIOURS)} probabilities summing to 1", p)
        # Exactly normalised: NumPy's sampler tolerates far less rounding than 1e-6.
        object.__setattr__(self, "behaviour_probs", tuple(v / sum(p) for v in p))

    def replace(self, **changes: Any) -> DrivingConfig:
        """A copy with ``changes``; an unknown field is a :class:`ConfigError` naming it."""
        known = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ConfigError(f"unknown DrivingConfig field(s) {unknown}; known: {sorted(known)}")
        return dataclasses.replace(self, **changes)


V0_CONFIG = DrivingConfig(
    action_repeat=1,
    time_limit_s=40.0,
    brake_knee=0.0,
    lane_keeping=False,
    observation="raw",
    timeout_terminates=False,
    r_target=10.0,
    r_near=-1.0,
    near_miss_once=False,
    r_crash=-20.0,
    r_crash_per_kmh=0.0,
    r_progress=0.1,
    progress_speed_kmh=50.0,
    progress_capped=False,
    creep_speed_kmh=0.0,
    r_near_per_kmh=0.0,
)
"""v0, the task as first built (kept to reproduce its results; no agent learns it): 0.1 s
decisions, the wheel angle as the steering action, the raw world-frame observation, a
time limit that truncates, a near-miss cost at every step and progress paid at any speed.
Every value that differs from :class:`DrivingConfig`'s (v2's) defaults."""

V1_CONFIG = DrivingConfig(r_near_per_kmh=0.0)
"""v1, the first learnable design (kept to reproduce its results): v2 without the near
miss's cost per km/h. Against v0 it has 0.2 s decisions, lane keeping, the ego-relative
observation, a deadline that terminates and a reshaped reward, each chosen by
``benchmarks/driving_objective.py`` (see the README's Pedestrian crossing section)."""

V2_CONFIG = DrivingConfig()
"""v2, the task to train on (:class:`DrivingConfig`'s defaults): v1 with a near miss that
costs more the faster the car passes (``r_near_per_kmh``), so that waiting until a
crossing pedestrian is clear beats passing close, and slowing where one may be hidden
beats braking once it is seen (``benchmarks/driving_objective.py``; the README's
Pedestrian crossing section)."""

VERSIONS: dict[str, DrivingConfig] = {"v0": V0_CONFIG, "v1": V1_CONFIG, "v2": V2_CONFIG}
"""Every version of the task, oldest first; the ids are ``guidedrl/PedestrianCrossing-<v>``
(fully observable) and ``guidedrl/PedestrianCrossing-PO-<v>`` (partially observable)."""
LATEST = "v2"
"""The version to train on."""

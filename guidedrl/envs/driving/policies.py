"""Non-learning reference controllers for the pedestrian-crossing task.

A policy here is what the evaluation calls: observation to action ``[steering,
acceleration]`` in ``[-1, 1]``. The observation is either layout, the raw 10 entries of
:data:`~guidedrl.envs.driving.observation.OBS_NAMES` (v0) or the 15 ego-relative ones of
:data:`~guidedrl.envs.driving.observation.RELATIVE_OBS_NAMES` (v1), decoded by
:func:`~guidedrl.envs.driving.observation.raw_observation`. They read the observation only, never
``info["state"]``, so the same controller runs unchanged in the fully and the partially
observable task. Steering 0 drives straight (v0) or holds the lane (v1's lane keeping).

>>> import numpy as np
>>> obs = np.array([0, -1.75, 10, 0, 30, -1.75, 0, 0, 1, 1], np.float32)
>>> ttc_brake(threshold_s=4.0)(obs).tolist()  # a standing pedestrian 30 m ahead, 2.85 s
[0.0, -1.0]
>>> constant_speed(obs).tolist()
[0.0, 0.0]
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from guidedrl.envs.driving.config import DrivingConfig
from guidedrl.envs.driving.dynamics import action_for_acceleration
from guidedrl.envs.driving.geometry import SPAWN_X
from guidedrl.envs.driving.observation import raw_observation

Controller = Callable[[np.ndarray], np.ndarray]
"""A scripted controller: an observation in, an action in [-1, 1] out (a learned one is a
:class:`guidedrl.policy.Policy`)."""


def constant_speed(obs: np.ndarray) -> np.ndarray:
    """Steer straight, never brake or accelerate: the car keeps its initial speed."""
    return np.zeros(2, dtype=np.float32)


def time_to_collision(rx: float, ry: float, vx: float, vy: float, radius: float) -> float:
    """Seconds until ``|r + v t|`` first drops to ``radius``, with constant velocities.

    ``(rx, ry)`` is the pedestrian's position relative to the car, ``(vx, vy)`` its
    velocity relative to the car. ``0`` when already within ``radius``; ``inf`` when the
    two never come that close (moving apart, passing wide, or no relative motion).
    """
    c = rx * rx + ry * ry - radius * radius
    if c <= 0.0:
        return 0.0
    a = vx * vx + vy * vy
    b = 2.0 * (rx * vx + ry * vy)
    disc = b * b - 4.0 * a * c
    if a == 0.0 or disc < 0.0 or b >= 0.0:
        return math.inf
    return (-b - math.sqrt(disc)) / (2.0 * a)


def ttc_brake(
    threshold_s: float = 2.0,
    radius_m: float = 1.5,
    cruise_kmh: float = 30.0,
    resume_accel: float = 0.5,
) -> Controller:
    """Brake at the limit while the seen pedestrian's time to collision is below
    ``threshold_s``; otherwise drive on straight.

    Time to collision extrapolates the car and the pedestrian at their observed constant
    velocities until their centres are ``radius_m`` apart (the task's collision distance,
    1.5 m). While the pedestrian is not seen (``visible = 0``) it does not brake. Driving
    on keeps the current speed, except that below ``cruise_kmh`` (after a stop) it
    accelerates with action ``resume_accel`` so that it does not stand still for ever.
    """
    for name, value in (("threshold_s", threshold_s), ("radius_m", radius_m)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"ttc_brake: {name} must be a positive number, got {value!r}")
    if not (math.isfinite(cruise_kmh) and cruise_kmh >= 0):
        raise ValueError(f"ttc_brake: cruise_kmh must be >= 0, got {cruise_kmh!r}")
    if not 0.0 <= resume_accel <= 1.0:
        raise ValueError(f"ttc_brake: resume_accel must be in [0, 1], got {resume_accel!r}")
    cruise = cruise_kmh / 3.6
    brake = np.array([0.0, -1.0], dtype=np.float32)
    hold = np.array([0.0, 0.0], dtype=np.float32)
    resume = np.array([0.0, resume_accel], dtype=np.float32)

    def policy(obs: np.ndarray) -> np.ndarray:
        if len(obs) != 10:
            obs = raw_observation(obs)
        ex, ey, ev, epsi, px, py, pv, pth, _b, seen = obs.tolist()
        if seen > 0.5:
            ttc = time_to_collision(
                px - ex,
                py - ey,
                pv * math.cos(pth) - ev * math.cos(epsi),
                pv * math.sin(pth) - ev * math.sin(epsi),
                radius_m,
            )
            if ttc < threshold_s:
                return brake.copy()
        return (resume if ev < cruise else hold).copy()

    policy.__name__ = f"ttc_brake({threshold_s:g}s)"
    return policy


def _speed_action(v: float, target: float, config: DrivingConfig, gain: float = 2.0) -> float:
    """Acceleration action of a proportional speed controller (``gain`` 1/s)."""
    a = max(-config.max_brake, min(config.max_accel, gain * (target - v)))
    return action_for_acceleration(a, config)


def hold_speed(speed_kmh: float, config: DrivingConfig | None = None) -> Controller:
    """Drive straight and hold ``speed_kmh`` (a proportional speed controller): 0 is
    standing still, 5 or 10 km/h is creeping. Ignores the pedestrian."""
    if not (math.isfinite(speed_kmh) and speed_kmh >= 0):
        raise ValueError(f"hold_speed: speed_kmh must be >= 0, got {speed_kmh!r}")
    config = config or DrivingConfig()
    target = speed_kmh / 3.6

    def policy(obs: np.ndarray) -> np.ndarray:
        v = float(raw_observation(obs)[2])
        if target == 0.0:
            return np.array([0.0, -1.0], dtype=np.float32)
        return np.array([0.0, _speed_action(v, target, config)], dtype=np.float32)

    policy.__name__ = f"hold_speed({speed_kmh:g} km/h)"
    return policy


def full_throttle(obs: np.ndarray) -> np.ndarray:
    """Drive straight at full acceleration, never brake."""
    return np.array([0.0, 1.0], dtype=np.float32)


def brake_when_seen(cruise_kmh: float = 30.0) -> Controller:
    """Brake at the limit whenever a pedestrian on the carriageway (``|y| < 3.5``) is seen
    ahead of the car; otherwise drive on as :func:`ttc_brake` does."""
    cruise = cruise_kmh / 3.6

    def policy(obs: np.ndarray) -> np.ndarray:
        ex, _ey, ev, _psi, px, py, _pv, _pth, _b, seen = raw_observation(obs).tolist()
        if seen > 0.5 and px > ex and abs(py) < 3.5:
            return np.array([0.0, -1.0], dtype=np.float32)
        return np.array([0.0, 0.5 if ev < cruise else 0.0], dtype=np.float32)

    policy.__name__ = "brake_when_seen"
    return policy


GAPS_X = np.array(sorted(SPAWN_X["near"] + SPAWN_X["far"]))
"""The x of the ten spawn gaps between the parked cars, where a hidden pedestrian may
step out."""


def near_gap(x: float, lookahead_m: float = 25.0) -> bool:
    """Whether a car at ``x`` has a spawn gap less than ``lookahead_m`` ahead (or is still
    beside one, up to 2 m past it)."""
    ahead = GAPS_X - x
    return bool(np.any((ahead > -2.0) & (ahead < lookahead_m)))


def cautious_ttc(
    zone_kmh: float = 25.0,
    threshold_s: float = 2.0,
    cruise_kmh: float = 40.0,
    lookahead_m: float = 25.0,
    config: DrivingConfig | None = None,
    radius_m: float = 1.5,
) -> Controller:
    """:func:`ttc_brake` that also slows to ``zone_kmh`` while a spawn gap (a place where a
    hidden pedestrian may step out) lies within ``lookahead_m`` ahead, and cruises at
    ``cruise_kmh`` elsewhere: it acts on where it cannot see, not only on what it sees.
    The gaps are the fixed map's, which a learner can learn from its own position."""
    config = config or DrivingConfig()
    ttc = ttc_brake(threshold_s=threshold_s, radius_m=radius_m)
    zone, cruise = zone_kmh / 3.6, cruise_kmh / 3.6

    def policy(obs: np.ndarray) -> np.ndarray:
        raw = raw_observation(obs)
        braking = ttc(raw)
        if braking[1] < 0.0:
            return braking
        target = zone if near_gap(float(raw[0]), lookahead_m) else cruise
        return np.array([0.0, _speed_action(float(raw[2]), target, config)], dtype=np.float32)

    policy.__name__ = f"cautious_ttc({zone_kmh:g} km/h)"
    return policy


def keep_clear(
    clear_m: float = 3.2,
    threshold_s: float = 2.0,
    patience_s: float = 3.0,
    pass_kmh: float = 10.0,
    cruise_kmh: float = 30.0,
    zone_kmh: float | None = None,
    config: DrivingConfig | None = None,
) -> Controller:
    """:func:`ttc_brake` that keeps ``clear_m`` between centres (beyond the 3 m near-miss
    band) instead of the 1.5 m collision distance, so that it waits until a crossing
    pedestrian is clear rather than passing close; after ``patience_s`` at a standstill
    (a pedestrian who stays at the kerb, which no car can pass 3 m wide) it edges past at
    ``pass_kmh`` while keeping the collision distance. ``zone_kmh``: also slow to it near
    the spawn gaps, as :func:`cautious_ttc` does (None: no zones). A scripted reference for
    the near-pass rate.

    Stateful (it counts decisions at a standstill); it starts afresh whenever the car's
    position jumps back (a new episode), so one closure serves consecutive episodes."""
    config = config or DrivingConfig()
    if zone_kmh is None:
        wide = ttc_brake(threshold_s=threshold_s, radius_m=clear_m, cruise_kmh=cruise_kmh)
    else:
        wide = cautious_ttc(zone_kmh, threshold_s, cruise_kmh, config=config, radius_m=clear_m)
    tight = ttc_brake(threshold_s=threshold_s, cruise_kmh=0.0)
    patience = max(1, round(patience_s / (config.dt * config.action_repeat)))
    state = {"x": math.inf, "still": 0, "passing": False}

    def policy(obs: np.ndarray) -> np.ndarray:
        raw = raw_observation(obs)
        x, v = float(raw[0]), float(raw[2])
        if x < state["x"] - 1.0:  # a new episode
            state.update(still=0, passing=False)
        state["x"] = x
        if not state["passing"]:
            state["still"] = state["still"] + 1 if v < 0.3 else 0
            state["passing"] = state["still"] >= patience
            if not state["passing"]:
                return wide(raw)
        if raw[9] < 0.5 or raw[4] < x - clear_m:  # passed (or lost sight): drive on
            state.update(still=0, passing=False)
            return wide(raw)
        action = tight(raw)
        if action[1] < 0.0:
            return action
        return np.array([0.0, _speed_action(v, pass_kmh / 3.6, config)], dtype=np.float32)

    policy.__name__ = f"keep_clear({clear_m:g} m)"
    return policy


def cautious_keep_clear(config: DrivingConfig | None = None) -> Controller:
    """The partially observable scripted reference of ``results/driving/v2``: :func:`keep_clear`
    that slows to 25 km/h near the spawn gaps and cruises at 40 km/h elsewhere (the v2
    objective's best scripted policy under occlusion, ``results/driving/v2/objective.md``)."""
    return keep_clear(zone_kmh=25.0, cruise_kmh=40.0, config=config)


def reference_policies(config: DrivingConfig | None = None) -> dict[str, Controller]:
    """The scripted references that brake, by the names the result tables use: TTC
    braking, with zones near the gaps, keeping 3.2 m, and both; ``config``'s action map
    (fresh closures: :func:`keep_clear` keeps state across an episode)."""
    return {
        "ttc-brake": ttc_brake(),
        "cautious-ttc": cautious_ttc(config=config),
        "keep-clear": keep_clear(config=config),
        "cautious keep-clear": cautious_keep_clear(config),
    }

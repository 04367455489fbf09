"""What the car senses and how an observation encodes it.

**Sensor** (partially observable task): it sits ``sensor_offset_m`` ahead of the car's
centre of gravity and sees the pedestrian within ``sensor_range_m`` when no parked car
blocks the line of sight (360 degree field of view); it measures with Gaussian noise,
and cannot tell a pedestrian who will go on from one who will not, so it reports
``STOPPED`` as ``WAITING`` (the true code is in ``info["state"]``).

**Encodings** (``DrivingConfig.observation``): ``"raw"`` (v0) is :data:`OBS_NAMES`, world
metres and radians, a hidden pedestrian as zeros; ``"relative"`` (v1, v2) is
:data:`RELATIVE_OBS_NAMES`, ego-relative and scaled to about unit size, with the
remaining time and the pedestrian's entries multiplied by the ``seen`` flag.
:func:`raw_observation` decodes a relative vector back to the raw layout, so that a
controller written for the raw layout runs on either.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from guidedrl.envs.driving.config import DrivingConfig
from guidedrl.envs.driving.dynamics import ARRIVED, RETURNING, WAITING, WALKING
from guidedrl.envs.driving.geometry import (
    EGO_LANE_Y,
    GOAL_X,
    STREET,
    X_MIN,
    segment_hits_rectangles,
)
from guidedrl.envs.driving.options import OPTION_LIMITS

STATE_NAMES = ("ego_x", "ego_y", "ego_v", "ego_psi", "ped_x", "ped_y", "ped_v", "ped_theta", "b")
OBS_NAMES = (*STATE_NAMES, "visible")
RELATIVE_OBS_NAMES = (
    "lane_offset",  # y - (-1.75), m
    "heading",  # psi / 0.1 rad
    "speed",  # v / 10 m/s
    "to_goal",  # (140 - x) / 100 m
    "time_left",  # remaining fraction of time_limit_s, 1 -> 0
    "seen",  # 1 when the sensor sees the pedestrian (always 1 when fully observable)
    "ped_dx",  # seen * (ped_x - x) / 50 m: ahead is positive
    "ped_dy",  # seen * (ped_y - y) / 5 m
    "ped_vx",  # seen * ped_v cos(theta) / 4 m/s
    "ped_vy",  # seen * ped_v sin(theta) / 4 m/s
    "walking",  # seen * one-hot of the (sensed) mode b
    "waiting",
    "stopped",  # always 0 when partially observable (a sensor reports it as waiting)
    "returning",
    "arrived",
)
"""The ``observation="relative"`` layout (v1); each comment gives the entry's scale."""
REL_SCALE = (1.0, 0.1, 10.0, 100.0, 1.0, 1.0, 50.0, 5.0, 4.0, 4.0)

# What the sensor reports for each true mode: STOPPED looks like WAITING.
SENSED_MODE = (WALKING, WAITING, WAITING, RETURNING, ARRIVED)
_RECTS = np.ascontiguousarray(STREET.rects)


def observation_space(c: DrivingConfig) -> gym.spaces.Box:
    """Finite bounds that hold every reachable value with a wide margin for the noise
    (about 50 standard deviations), so that the space can also serve normalisation."""
    if c.observation == "relative":
        low = np.array([-10, -40, -1, -1, 0, 0, -10, -5, -3, -3, 0, 0, 0, 0, 0], np.float32)
        high = np.array([10, 40, 0.1 * c.v_max + 1, 4, 1, 1, 10, 5, 3, 3, 1, 1, 1, 1, 1])
        return gym.spaces.Box(low, high.astype(np.float32), dtype=np.float32)
    x_lo, x_hi = X_MIN - 10.0, STREET.goal_x + 20.0
    v_ped = OPTION_LIMITS["pedestrian_speed_mps"][1]
    low = np.array([x_lo, -10.0, -5.0, -4.0, x_lo, -10.0, -5.0, -4.0, 0.0, 0.0], dtype=np.float32)
    high = np.array(
        [x_hi, 10.0, c.v_max + 5.0, 4.0, x_hi, 10.0, v_ped + 5.0, 4.0, ARRIVED, 1.0],
        dtype=np.float32,
    )
    return gym.spaces.Box(low, high, dtype=np.float32)


def sensor_position(c: DrivingConfig, x: float, y: float, psi: float) -> tuple[float, float]:
    """Where the sensor is for a car at ``(x, y)`` heading ``psi`` (m)."""
    off = c.sensor_offset_m
    return x + off * math.cos(psi), y + off * math.sin(psi)


def sees(c: DrivingConfig, x: float, y: float, psi: float, px: float, py: float) -> bool:
    """The sensor of a car at ``(x, y, psi)`` sees a pedestrian at ``(px, py)``: within
    range, and no parked car on the line of sight."""
    sx, sy = sensor_position(c, x, y, psi)
    if (px - sx) ** 2 + (py - sy) ** 2 > c.sensor_range_m**2:
        return False
    strip = STREET.clear_strip
    if abs(sy) < strip and abs(py) < strip:
        return True  # both ends between the rows of parked cars
    return not segment_hits_rectangles((sx, sy), (px, py), _RECTS).any()


def relative(ego: list, ped: list, mode: int, seen: bool, time_left: float) -> np.ndarray:
    """The ``observation="relative"`` vector (:data:`RELATIVE_OBS_NAMES`)."""
    obs = np.zeros(len(RELATIVE_OBS_NAMES), dtype=np.float32)
    x, y, v, psi = ego
    obs[0] = y - EGO_LANE_Y
    obs[1] = psi / REL_SCALE[1]
    obs[2] = v / REL_SCALE[2]
    obs[3] = (STREET.goal_x - x) / REL_SCALE[3]
    obs[4] = time_left
    if seen:
        px, py, pv, pth = ped
        obs[5] = 1.0
        obs[6] = (px - x) / REL_SCALE[6]
        obs[7] = (py - y) / REL_SCALE[7]
        obs[8] = pv * math.cos(pth) / REL_SCALE[8]
        obs[9] = pv * math.sin(pth) / REL_SCALE[9]
        obs[10 + mode] = 1.0
    return obs


def encode(
    c: DrivingConfig,
    partial: bool,
    ego: list,
    ped: list,
    mode: int,
    seen: bool,
    time_left: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """The observation of true ``ego`` ``[x, y, v, psi]`` and ``ped`` ``[x, y, v, theta]``
    in mode ``mode``: exact when fully observable; else noisy, the pedestrian only if
    ``seen``. The partially observable task draws the same 8 normals every step, seen or
    not, so that an episode's noise stream does not depend on what the sensor saw."""
    relative_ = c.observation == "relative"
    if not partial:
        if relative_:
            return relative(ego, ped, mode, True, time_left)
        obs = np.empty(10, dtype=np.float32)
        obs[:8] = ego + ped
        obs[8] = mode
        obs[9] = 1.0
        return obs
    z = rng.standard_normal(8).tolist()
    e, p = c.ego_noise_std, c.pedestrian_noise_std
    values = [ego[i] + e[i] * z[i] for i in range(4)]
    if relative_:
        noisy_ped = [ped[i] + p[i] * z[4 + i] for i in range(4)]
        return relative(values, noisy_ped, SENSED_MODE[mode], seen, time_left)
    if seen:
        values += [ped[i] + p[i] * z[4 + i] for i in range(4)]
        values += [SENSED_MODE[mode], 1.0]
    else:
        values += [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    return np.array(values, dtype=np.float32)


def raw_observation(obs: np.ndarray) -> np.ndarray:
    """The raw 10-entry observation (:data:`OBS_NAMES`) that an ``observation="relative"``
    vector encodes (the same noise; zeros for a pedestrian not seen), so that a controller
    written for the raw layout runs on either."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.shape == (len(OBS_NAMES),):
        return obs.astype(np.float32)
    if obs.shape != (len(RELATIVE_OBS_NAMES),):
        raise ValueError(f"observation of shape {obs.shape} is neither raw nor relative")
    x = GOAL_X - obs[3] * REL_SCALE[3]
    y = obs[0] + EGO_LANE_Y
    out = [x, y, obs[2] * REL_SCALE[2], obs[1] * REL_SCALE[1]]
    if obs[5] > 0.5:
        vx, vy = obs[8] * REL_SCALE[8], obs[9] * REL_SCALE[9]
        out += [x + obs[6] * REL_SCALE[6], y + obs[7] * REL_SCALE[7], math.hypot(vx, vy)]
        out += [math.atan2(vy, vx) if (vx or vy) else 0.0, float(np.argmax(obs[10:])), 1.0]
    else:
        out += [0.0] * 6
    return np.array(out, dtype=np.float32)

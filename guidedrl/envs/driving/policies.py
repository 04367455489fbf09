"""Non-learning reference controllers for the pedestrian-crossing task.

A policy here is what the evaluation calls: observation (float32, 10 entries, the layout
of :data:`~guidedrl.envs.driving.env.OBS_NAMES`) to action ``[steering, acceleration]``
in ``[-1, 1]``. They read the observation only, never ``info["state"]``, so the same
controller runs unchanged in the fully and the partially observable task.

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

Policy = Callable[[np.ndarray], np.ndarray]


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
) -> Policy:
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

"""How the car and the pedestrian move: the action map, the kinematic bicycle car and
the pedestrian's walking plan. Pure Python floats (no arrays): a step is a few hundred
float operations.

**Ego car**: kinematic bicycle model of Kong et al. 2015, "Kinematic and dynamic vehicle
models for autonomous driving control design" (IEEE IV), eq. (1a-1e), with their
passenger-car geometry (``l_f`` = 1.105 m, ``l_r`` = 1.738 m). Within a step the inputs are
constant, so the path is a circular arc in arc length ``s`` (``dpsi/ds = sin(beta)/l_r``)
and the speed is piecewise linear; both are integrated exactly, including the instant a
braking car comes to rest, so stopping distances are ``v^2 / (2 |a|)`` to rounding.

**Pedestrian**: walks perpendicular to the road at a speed drawn from U[0.5, 4] m/s,
following one of :data:`~guidedrl.envs.driving.options.BEHAVIOURS`. Its current mode is
the state entry ``b``:

====  =============  ===================================================
code  mode           meaning
====  =============  ===================================================
0     ``WALKING``    crossing towards the far kerb
1     ``WAITING``    standing at the kerb line, will go on (``hesitate``)
2     ``STOPPED``    standing at the kerb line for good (``stop``)
3     ``RETURNING``  walking back to its own kerb (``turn_back``)
4     ``ARRIVED``    off the carriageway again (either kerb), standing
====  =============  ===================================================
"""

from __future__ import annotations

import math
from typing import Any

from guidedrl.envs.driving.config import DrivingConfig
from guidedrl.envs.driving.geometry import EGO_LANE_Y, STREET, U_END, U_KERB

KMH = 1.0 / 3.6
"""m/s per km/h."""

# Pedestrian modes: the numeric code b in the state (see the module docstring).
WALKING, WAITING, STOPPED, RETURNING, ARRIVED = 0, 1, 2, 3, 4
MODE_NAMES = ("walking", "waiting", "stopped", "returning", "arrived")

# Lane keeping (DrivingConfig.lane_keeping): wheel angle delta = -K_Y e - K_PSI psi for a
# lateral error e. In arc length s the small-angle bicycle model is de/ds = psi + (l_r/L)
# delta, dpsi/ds = delta / L (L = l_f + l_r), the same at every speed; the loop has
# omega_n^2 = K_Y / L and 2 zeta omega_n = (l_r / L) K_Y + K_PSI / L. K_Y = 0.125 rad/m and
# K_PSI = 0.86 give a 30 m natural wavelength and zeta = 0.9 (hardly any overshoot), and
# stay stable at the largest arc per step (2 m at 20 m/s and dt = 0.1 s).
LK_GAIN_Y = 0.125
LK_GAIN_PSI = 0.86


def acceleration(u: float, config: DrivingConfig) -> float:
    """The acceleration (m/s^2) of action ``u`` in [-1, 1] (see ``brake_knee``)."""
    c = config
    if c.discrete_acceleration:
        return -c.max_brake if u < -1.0 / 3.0 else (c.max_accel if u > 1.0 / 3.0 else 0.0)
    if u >= 0.0:
        return u * c.max_accel
    knee = c.brake_knee
    if u >= -knee:
        return u * c.max_accel
    # The linear ramp from (-knee, -max_accel knee) to (-1, -max_brake); knee 0 is v0's.
    return -c.max_accel * knee - (c.max_brake - c.max_accel * knee) * (-u - knee) / (1.0 - knee)


def action_for_acceleration(a: float, config: DrivingConfig) -> float:
    """The action in [-1, 1] whose :func:`acceleration` is ``a`` (clipped to the range);
    with ``discrete_acceleration`` the nearest of its three levels."""
    c = config
    if c.discrete_acceleration:
        return -1.0 if a < -0.5 * c.max_brake else (1.0 if a > 0.5 * c.max_accel else 0.0)
    if a >= 0.0:
        return min(1.0, a / c.max_accel)
    knee = c.brake_knee
    if a >= -c.max_accel * knee:
        return a / c.max_accel
    u = knee + (-a - c.max_accel * knee) * (1.0 - knee) / (c.max_brake - c.max_accel * knee)
    return -min(1.0, u)


def drive(c: DrivingConfig, x0, y0, v0, psi, steer: float, acc: float, dt: float):
    """The car after ``dt`` s with steering action ``steer`` (in [-1, 1]) and acceleration
    ``acc`` (m/s^2): ``(x1, y1, v1, psi1)``."""
    if c.lane_keeping:
        err = y0 - EGO_LANE_Y - steer * c.lane_offset_m
        delta = -LK_GAIN_Y * err - LK_GAIN_PSI * psi
        delta = -c.max_steer if delta < -c.max_steer else min(delta, c.max_steer)
    else:
        delta = steer * c.max_steer

    # Speed: piecewise linear in time, clipped to [0, v_max] at the exact instant.
    v1 = v0 + acc * dt
    if v1 < 0.0:
        s = 0.5 * v0 * (v0 / -acc)
        v1 = 0.0
    elif v1 > c.v_max:
        t_cap = max(0.0, (c.v_max - v0) / acc) if acc > 0.0 else 0.0
        s = v0 * t_cap + 0.5 * acc * t_cap * t_cap + c.v_max * (dt - t_cap)
        v1 = c.v_max
    else:
        s = 0.5 * (v0 + v1) * dt

    # Path: Kong et al. 2015 eq. (1), an exact arc for constant steering.
    if delta == 0.0:
        return x0 + s * math.cos(psi), y0 + s * math.sin(psi), v1, psi
    l_r = c.l_r
    beta = math.atan(l_r / (c.l_f + l_r) * math.tan(delta))
    k = math.sin(beta) / l_r  # curvature: dpsi/ds
    h = 0.5 * k * s
    sinc = 1.0 - h * h / 6.0 if abs(h) < 1e-4 else math.sin(h) / h
    phi = psi + beta + h
    x1 = x0 + s * sinc * math.cos(phi)
    y1 = y0 + s * sinc * math.sin(phi)
    return x1, y1, v1, (psi + k * s + math.pi) % (2.0 * math.pi) - math.pi


class Pedestrian:
    """A pedestrian walking its plan along the crossing line ``x``: a list of ``(mode,
    value)`` phases, ``value`` the distance ``u`` from the spawn point to walk to, or the
    seconds to wait."""

    def __init__(self, scenario: dict[str, Any]):
        x, y0 = STREET.spawn_point(scenario["spawn_side"], scenario["spawn_index"])
        self.x = x
        self.y0 = y0
        self.dir = 1.0 if y0 < 0 else -1.0  # walking direction in y
        self.u = 0.0  # distance walked from the spawn point along the crossing line
        self.speed = scenario["pedestrian_speed_mps"]
        behaviour = scenario["pedestrian_behaviour"]
        if behaviour == "cross":
            plan = [(WALKING, U_END), (ARRIVED, 0.0)]
        elif behaviour == "hesitate":
            plan = [(WALKING, U_KERB), (WAITING, scenario["hesitation_s"])]
            plan += [(WALKING, U_END), (ARRIVED, 0.0)]
        elif behaviour == "stop":
            plan = [(WALKING, U_KERB), (STOPPED, 0.0)]
        else:  # turn_back
            plan = [(WALKING, U_KERB + scenario["turn_back_m"]), (RETURNING, 0.0)]
            plan += [(ARRIVED, 0.0)]
        self.plan = plan
        self.phase = -1
        self.theta = self.dir * 0.5 * math.pi
        self.next_phase()

    @property
    def y(self) -> float:
        return self.y0 + self.dir * self.u

    @property
    def velocity(self) -> float:
        """The speed now (m/s): its walking speed while it walks, else 0."""
        return self.speed if self.mode == WALKING or self.mode == RETURNING else 0.0

    def next_phase(self) -> None:
        self.phase += 1
        mode, value = self.plan[self.phase]
        self.mode = mode
        if mode == WAITING:
            self.wait = value
        elif mode == WALKING or mode == RETURNING:
            self.target = value
            self.theta = (1.0 if mode == WALKING else -1.0) * self.dir * 0.5 * math.pi

    def advance(self, dt: float) -> None:
        """Advance the walking plan by ``dt``, exactly across phase changes."""
        t = dt
        while t > 0.0:
            mode = self.mode
            if mode == WALKING or mode == RETURNING:
                speed = self.speed
                if speed <= 0.0:
                    return
                gap = self.target - self.u
                need = abs(gap) / speed
                if need > t:
                    self.u += speed * t if gap > 0.0 else -speed * t
                    return
                self.u = self.target
                t -= need
            elif mode == WAITING:
                if self.wait > t:
                    self.wait -= t
                    return
                t -= self.wait
                self.wait = 0.0
            else:  # STOPPED and ARRIVED are final
                return
            self.next_phase()

"""The occluded pedestrian-crossing task (``../shared/spec/pedestrian-crossing.md``): the
Gymnasium environment, which glues the task's parts together.

An ego car drives along a street lined with parked cars; a pedestrian steps out from
behind them and crosses. ``guidedrl/PedestrianCrossing-<v>`` observes the true state;
``guidedrl/PedestrianCrossing-PO-<v>`` sees the pedestrian only within 50 m and when no
parked car blocks the line of sight, and measures everything with noise. Both report the
9-entry true state as ``info["state"]``. The versions ``v0``, ``v1`` and ``v2`` (the one
to train on) are the presets of :data:`~guidedrl.envs.driving.config.VERSIONS`.

The parts, one module each: :mod:`~guidedrl.envs.driving.config` (what the task is, and
its versions), :mod:`~guidedrl.envs.driving.scenario` (reset options and how training
draws them), :mod:`~guidedrl.envs.driving.dynamics` (the action map, car and pedestrian
motion), :mod:`~guidedrl.envs.driving.observation` (the sensor and the encodings),
:mod:`~guidedrl.envs.driving.geometry` (the street), :mod:`~guidedrl.envs.driving.render`
(frames). This module adds the events and the reward (:meth:`PedestrianCrossingEnv._score`).

Pure Python + NumPy (no JAX), lean enough for tens of thousands of steps per second on
one core: the step works on Python floats, the parked cars are one precomputed array.
The task's discount is :data:`~guidedrl.envs.driving.config.DISCOUNT` (gamma = 0.98, from
the original work).

>>> env = PedestrianCrossingEnv(V2_CONFIG, observability="partial")
>>> obs, info = env.reset(seed=0, options={"ego_speed_kmh": 30.0, "spawn_side": "near"})
>>> obs.shape, info["state"].shape, bool(info["visible"])
((15,), (9,), False)

**Events**: collision when the centre distance ego-pedestrian falls below 1.5 m, near
miss between 1.5 and 3 m. Distances are checked continuously within a step (relative
motion interpolated linearly), so a fast car cannot jump over a pedestrian.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from guidedrl.envs.driving.config import (  # noqa: F401  (re-exported: the task's names)
    DISCOUNT,
    OBSERVABILITIES,
    V0_CONFIG,
    V1_CONFIG,
    V2_CONFIG,
    DrivingConfig,
)
from guidedrl.envs.driving.dynamics import KMH, Pedestrian, acceleration, drive
from guidedrl.envs.driving.geometry import (
    EGO_LANE_Y,
    OFFROAD_Y,
    STREET,
    X_MIN,
    closest_approach,
    first_contact,
)
from guidedrl.envs.driving.observation import (
    OBS_NAMES,
    RELATIVE_OBS_NAMES,
    encode,
    observation_space,
    sees,
    sensor_position,
)
from guidedrl.envs.driving.render import TopDownRenderer
from guidedrl.envs.driving.scenario import check_options, draw_scenario
from guidedrl.errors import ConfigError


class PedestrianCrossingEnv(gym.Env[np.ndarray, np.ndarray]):
    """The occluded pedestrian-crossing task; see the module docstring.

    **Observation** in v0 (float32, 10): ``ego_x, ego_y, ego_v, ego_psi, ped_x, ped_y, ped_v,
    ped_theta, b, visible`` (m, m, m/s, rad; ``psi``/``theta`` from the +x axis, ``b`` the
    mode code). ``observability="full"``: the true state and ``visible = 1``.
    ``"partial"``: Gaussian noise on the ego entries and on a seen pedestrian's continuous
    entries; the pedestrian entries are 0 and ``visible = 0`` while it is farther than
    ``sensor_range_m`` from the sensor or a parked car blocks the line of sight (360 degree
    field of view).

    **Observation** in v1 and v2 (float32, 15): the ego-relative
    :data:`~guidedrl.envs.driving.observation.RELATIVE_OBS_NAMES`, the pedestrian's
    entries zero unless ``seen``.

    **Action** Box([-1, -1], [1, 1]): ``[steering, acceleration]``. v0: steering maps
    linearly to ``[-max_steer, max_steer]`` (positive turns left); v1, v2: it is a
    residual on the lane-keeping controller (``lane_keeping``). Acceleration: v0 maps
    ``[-1, 0]`` to ``[-max_brake, 0]`` and ``[0, 1]`` to ``[0, max_accel]``, so 0 keeps the
    speed; v1, v2 map ``[-0.8, 1]`` linearly to ``[-0.8 max_accel, max_accel]`` and ramp to
    ``-max_brake`` below (``brake_knee``). Each action is held ``action_repeat`` physics
    steps (v0: 0.1 s, v1, v2: 0.2 s). Out-of-range actions are clipped; a NaN or infinite
    one raises ValueError.

    **Episode**: the ego car starts in the centre of the right lane (``y = -1.75``,
    heading along the road) ``distance_m`` before the pedestrian's crossing line. It ends
    (``terminated``) on a collision, on reaching the goal line ``x = 140`` (past every
    crossing line), or on leaving the road (centre ``|y| > 2.6``: the car's side crosses
    the kerb line into the parked cars); at ``time_limit_s`` (v0: 40 s, v1, v2: 30 s) it is
    truncated (v0) or terminated (v1, v2: ``timeout_terminates``, the remaining time
    being observed).

    **Reward** per physics step: ``r_progress * dx / (progress_speed * dt)`` for the
    distance ``dx`` gained along the road (v1, v2: beyond creeping at 10 km/h and capped
    at 30 km/h), plus ``r_near`` if the car came within the near-miss band this step (v1,
    v2: once per episode; v2: plus ``r_near_per_kmh`` per km/h), plus ``r_crash`` (v1, v2:
    plus ``r_crash_per_kmh`` per km/h of impact speed) / ``r_target`` / ``r_offroad`` at
    those events (:meth:`_score`).

    **info** (on reset and every step): ``state`` (float32, 9: the true state, the
    observation's first 9 entries without noise or masking), ``visible`` (the sensor sees
    the pedestrian now; computed in both modes), ``distance`` (current centre distance),
    ``min_distance`` (closest centre distance so far, continuous in time),
    ``collision``, ``impact_speed_kmh`` (ego speed at the instant of contact; 0.0 when
    there was no collision, so that infos compare equal), ``near_miss`` (the distance has
    been below ``near_miss_distance_m``, i.e. entered the near-miss band, this episode;
    a near *pass* is a near miss without collision), ``reached_goal``, ``offroad`` and
    ``time`` (s).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        config: DrivingConfig | None = None,
        observability: str = "full",
        render_mode: str | None = None,
        **overrides: Any,
    ):
        if config is None:
            config = DrivingConfig()
        elif not isinstance(config, DrivingConfig):
            raise ConfigError(f"config must be a DrivingConfig, got {config!r}")
        if overrides:
            config = config.replace(**overrides)
        if observability not in OBSERVABILITIES:
            raise ConfigError(
                f"observability must be one of {OBSERVABILITIES}, got {observability!r}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = c = config
        self.observability = observability
        self.render_mode = render_mode
        fps = max(1, round(1.0 / (c.dt * c.action_repeat)))
        self.metadata = {**self.metadata, "render_fps": fps}
        self.street = STREET
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.observation_space = observation_space(c)
        self.observation_names = RELATIVE_OBS_NAMES if c.observation == "relative" else OBS_NAMES
        """What each observation entry is (``guidedrl export`` writes them beside a model)."""
        self.binary_observations = ("seen",) if "seen" in self.observation_names else ()
        """0/1 entries a learner may split its metrics by (guided SAC's ADVISOR weight
        where the pedestrian is seen and where not): the training wiring reads them."""

        # Plain floats for the step: attribute look-ups on a frozen dataclass add up.
        self._partial = observability == "partial"
        self._dt = c.dt
        self._repeat = c.action_repeat
        self._max_steps = max(1, round(c.time_limit_s / c.dt))
        self._creep_step = c.creep_speed_kmh * KMH * c.dt
        cap = (c.progress_speed_kmh - c.creep_speed_kmh) * KMH * c.dt
        self._gain_cap = cap if c.progress_capped else math.inf
        self._progress_scale = c.r_progress / (
            (c.progress_speed_kmh - c.creep_speed_kmh) * KMH * c.dt
        )
        self._renderer = None
        self._trail: list[tuple[float, float]] = []
        self._steps = -1

    # ----------------------------------------------------------------- reset
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        scenario = draw_scenario(self.np_random, self.config)
        if options:
            scenario.update(check_options(options, self.config))
        self.scenario = scenario
        self.pedestrian = ped = Pedestrian(scenario)
        self._x = ped.x - scenario["distance_m"]
        self._y = EGO_LANE_Y
        self._v = min(scenario["ego_speed_kmh"] * KMH, self.config.v_max)
        self._psi = 0.0

        self._steps = 0
        self._near_paid = False
        self._timed_out = False
        self._collision = False
        self._impact_kmh = 0.0
        self._goal = False
        self._offroad = False
        self._distance = math.hypot(ped.x - self._x, ped.y - self._y)
        self._min_d = self._distance
        self._trail = [(self._x, self._y)] if self.render_mode else []
        obs, state = self._observe()
        return obs, self._info(state)

    # ------------------------------------------------------------------ step
    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._steps < 0:
            raise RuntimeError("call reset() before step()")
        try:
            n = len(action)
            steer, acc_cmd = float(action[0]), float(action[1])
        except (TypeError, IndexError, ValueError) as e:
            raise ValueError(f"action must be [steering, acceleration], got {action!r}") from e
        if n != 2:
            raise ValueError(f"action must be [steering, acceleration], got {action!r}")
        if not (math.isfinite(steer) and math.isfinite(acc_cmd)):
            raise ValueError(
                f"action contains NaN or infinity: [steering, acceleration] = [{steer}, {acc_cmd}]"
            )
        c = self.config
        steer = -1.0 if steer < -1.0 else (1.0 if steer > 1.0 else steer)
        acc_cmd = -1.0 if acc_cmd < -1.0 else (1.0 if acc_cmd > 1.0 else acc_cmd)
        acc = acceleration(acc_cmd, c)
        reward = 0.0
        terminated = False
        for _ in range(self._repeat):
            r, terminated = self._advance(steer, acc)
            reward += r
            if terminated or self._steps >= self._max_steps:
                break
        time_up = not terminated and self._steps >= self._max_steps
        self._timed_out = time_up
        truncated = time_up and not c.timeout_terminates
        terminated = terminated or (time_up and c.timeout_terminates)
        obs, state = self._observe()
        return obs, reward, terminated, truncated, self._info(state)

    def _advance(self, steer: float, acc: float) -> tuple[float, bool]:
        """One physics step of ``dt`` with steering action ``steer`` and acceleration
        ``acc`` (m/s^2): (reward, terminated)."""
        dt, ped = self._dt, self.pedestrian
        x0, y0, v0 = self._x, self._y, self._v
        x1, y1, v1, self._psi = drive(self.config, x0, y0, v0, self._psi, steer, acc, dt)
        self._x, self._y, self._v = x1, y1, v1
        py0 = ped.y
        ped.advance(dt)
        py1 = ped.y
        self._steps += 1

        # Events, from the continuous closest approach during the step.
        rx0, ry0 = ped.x - x0, py0 - y0
        rx1, ry1 = ped.x - x1, py1 - y1
        d_step = closest_approach(rx0, ry0, rx1, ry1)
        self._distance = math.hypot(rx1, ry1)
        if d_step < self._min_d:
            self._min_d = d_step
        if self.render_mode:
            self._trail.append((x1, y1))
        return self._score(x0, x1, y1, v0, v1, acc, d_step, (rx0, ry0, rx1, ry1))

    def _score(self, x0, x1, y1, v0, v1, acc, d_step, rel) -> tuple[float, bool]:
        """The reward of a physics step that took the car from ``x0`` to ``(x1, y1)`` at
        speed ``v0`` -> ``v1``, closest approach ``d_step`` (``rel``: the pedestrian
        relative to the car at its start and end), and whether it ended the episode. Every
        reward term is here; its weight is a :class:`DrivingConfig` field."""
        c = self.config
        gain = x1 - x0
        if self._creep_step > 0.0:
            gain = max(0.0, gain - self._creep_step)
        if gain > self._gain_cap:
            gain = self._gain_cap
        reward = self._progress_scale * gain
        terminated = False
        r_c = c.collision_distance_m
        if r_c <= d_step < c.near_miss_distance_m and not (c.near_miss_once and self._near_paid):
            reward += c.r_near + c.r_near_per_kmh * 3.6 * v1
            self._near_paid = True
        if d_step < r_c:
            # Impact speed: the ego speed at the instant of contact within the step.
            tau = first_contact(*rel, r_c)
            if math.isnan(tau):  # only by rounding, when the contact is at the very end
                tau = 1.0
            v_hit = min(c.v_max, max(0.0, v0 + acc * tau * self._dt))
            self._collision = True
            self._impact_kmh = 3.6 * v_hit
            reward += c.r_crash + c.r_crash_per_kmh * self._impact_kmh
            terminated = True
        elif x1 >= self.street.goal_x:
            self._goal = True
            reward += c.r_target
            terminated = True
        elif abs(y1) > OFFROAD_Y or x1 < X_MIN:
            self._offroad = True
            reward += c.r_offroad
            terminated = True
        return reward, terminated

    # ----------------------------------------------------------- observation
    def _observe(self) -> tuple[np.ndarray, np.ndarray]:
        ped = self.pedestrian
        ego = [self._x, self._y, self._v, self._psi]
        pv = [ped.x, ped.y, ped.velocity, ped.theta]
        state = np.array([*ego, *pv, ped.mode], dtype=np.float32)
        self._visible = sees(self.config, self._x, self._y, self._psi, ped.x, pv[1])
        time_left = 1.0 - self._steps / self._max_steps
        obs = encode(
            self.config, self._partial, ego, pv, ped.mode, self._visible, time_left,
            self.np_random,
        )  # fmt: skip
        return obs, state

    def _info(self, state: np.ndarray) -> dict[str, Any]:
        return {
            "state": state,
            "visible": self._visible,
            "distance": self._distance,
            "min_distance": self._min_d,
            "collision": self._collision,
            "impact_speed_kmh": self._impact_kmh,
            "near_miss": self._min_d < self.config.near_miss_distance_m,
            "reached_goal": self._goal,
            "offroad": self._offroad,
            "timed_out": self._timed_out,
            "time": self._steps * self._dt,
        }

    # ---------------------------------------------------------------- render
    def sensor_position(self) -> tuple[float, float]:
        """Where the sensor is now (m)."""
        return sensor_position(self.config, self._x, self._y, self._psi)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'")
            return None
        if self._steps < 0:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            self._renderer = TopDownRenderer(self.street)
        return self._renderer.draw(
            ego=(self._x, self._y, self._psi, self._v),
            pedestrian=(self.pedestrian.x, self.pedestrian.y),
            visible=self._visible,
            sensor=self.sensor_position(),
            sensor_range_m=self.config.sensor_range_m,
            trail=self._trail,
            v_max=self.config.v_max,
        )

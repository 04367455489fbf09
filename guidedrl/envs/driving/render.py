"""Top-down RGB frames of the pedestrian-crossing task, rasterised with NumPy alone.

A frame is an ``(height, width, 3)`` uint8 array following the ego car: road, parked
cars, the region the sensor cannot see (shadows behind the parked cars, and beyond the
sensor range, shaded), the pedestrian (red when seen, pale when hidden), the ego car and
its trail, and a speed bar in the top-left corner. :func:`record_gif` saves frames, or a
whole episode of an environment, as a GIF with Pillow (a dependency of matplotlib).

>>> from guidedrl.envs.driving.env import PedestrianCrossingEnv
>>> env = PedestrianCrossingEnv(render_mode="rgb_array")
>>> _ = env.reset(seed=0)
>>> env.render().shape
(160, 640, 3)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from guidedrl import video
from guidedrl.envs.driving.geometry import (
    CAR_LENGTH,
    CAR_WIDTH,
    PAVEMENT_Y,
    ROAD_HALF_WIDTH,
    STREET,
    Street,
    shadow_polygons,
)
from guidedrl.envs.driving.policies import constant_speed

Color = tuple[int, int, int]
VERGE: Color = (118, 150, 96)
PAVEMENT: Color = (196, 196, 188)
PARKING: Color = (92, 92, 96)
ROAD: Color = (64, 64, 68)
MARKING: Color = (235, 235, 235)
GOAL: Color = (60, 200, 90)
PARKED: Color = (52, 102, 170)
EGO: Color = (240, 200, 40)
EGO_NOSE: Color = (30, 30, 30)
TRAIL: Color = (250, 150, 40)
SEEN: Color = (225, 30, 30)
HIDDEN: Color = (250, 175, 175)
SPAWN: Color = (150, 150, 150)
SPEED: Color = (250, 250, 250)
SHADOW_DARKEN = 0.55  # occluded pixels keep this fraction of their brightness
RANGE_DARKEN = 0.8  # pixels beyond the sensor range


class TopDownRenderer:
    """Draws frames of a fixed pixel size; the view follows the ego car along ``x``.

    ``behind_m`` metres of road behind the ego car are shown, the rest of the width ahead;
    the view is centred on the road across it.
    """

    def __init__(
        self,
        street: Street = STREET,
        width: int = 640,
        height: int = 160,
        pixels_per_m: float = 8.0,
        behind_m: float = 20.0,
    ):
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 16:
                raise ValueError(f"frame {name} must be an int >= 16 pixels, got {value!r}")
        if not (math.isfinite(pixels_per_m) and pixels_per_m > 0):
            raise ValueError(f"pixels_per_m must be positive, got {pixels_per_m!r}")
        self.street = street
        self.width, self.height = width, height
        self.ppm = float(pixels_per_m)
        self.behind_m = float(behind_m)
        self.y_top = 0.5 * height / self.ppm
        self._left = 0.0  # world x of the frame's left edge, set by draw()
        # World coordinates of pixel centres: x relative to the left edge, y absolute.
        self._dx = (np.arange(width) + 0.5) / self.ppm
        self._y = self.y_top - (np.arange(height) + 0.5) / self.ppm
        self._background = self._draw_background_rows()

    # ------------------------------------------------------------ primitives
    def _cols(self, x0: float, x1: float) -> slice:
        c0 = round((x0 - self._left) * self.ppm)
        c1 = round((x1 - self._left) * self.ppm)
        return slice(max(0, min(self.width, c0)), max(0, min(self.width, c1)))

    def _rows(self, y0: float, y1: float) -> slice:
        r0 = round((self.y_top - y1) * self.ppm)
        r1 = round((self.y_top - y0) * self.ppm)
        return slice(max(0, min(self.height, r0)), max(0, min(self.height, r1)))

    def _box(self, img: np.ndarray, x0: float, y0: float, x1: float, y1: float, c: Color):
        img[self._rows(y0, y1), self._cols(x0, x1)] = c

    def _convex_mask(self, poly: np.ndarray) -> tuple[slice, slice, np.ndarray] | None:
        """Pixels inside a convex polygon (either orientation), within its bounding box."""
        cols = self._cols(poly[:, 0].min(), poly[:, 0].max() + 1.0 / self.ppm)
        rows = self._rows(poly[:, 1].min() - 1.0 / self.ppm, poly[:, 1].max())
        if cols.start >= cols.stop or rows.start >= rows.stop:
            return None
        gx = (self._left + self._dx[cols])[None, :]
        gy = self._y[rows][:, None]
        pos = np.ones((rows.stop - rows.start, cols.stop - cols.start), dtype=bool)
        neg = pos.copy()
        for (ax, ay), (bx, by) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            side = (bx - ax) * (gy - ay) - (by - ay) * (gx - ax)
            pos &= side >= 0
            neg &= side <= 0
        return rows, cols, pos | neg

    def _polygon(self, img: np.ndarray, poly: np.ndarray, c: Color) -> None:
        hit = self._convex_mask(poly)
        if hit is not None:
            rows, cols, mask = hit
            sub = img[rows, cols]
            sub[mask] = c

    def _disc(self, img: np.ndarray, x: float, y: float, r: float, c: Color) -> None:
        rows, cols = (
            self._rows(y - r, y + r + 1 / self.ppm),
            self._cols(x - r, x + r + 1 / self.ppm),
        )
        gx = (self._left + self._dx[cols])[None, :]
        gy = self._y[rows][:, None]
        sub = img[rows, cols]
        sub[(gx - x) ** 2 + (gy - y) ** 2 <= r * r] = c

    # ------------------------------------------------------------ the scene
    def _draw_background_rows(self) -> np.ndarray:
        """One column of the static cross-section (verge, pavement, parking, road)."""
        col = np.empty((self.height, 3), dtype=np.uint8)
        ay = np.abs(self._y)
        col[:] = VERGE
        col[ay <= PAVEMENT_Y + 3.0] = PAVEMENT
        col[ay <= PAVEMENT_Y] = PARKING
        col[ay <= ROAD_HALF_WIDTH] = ROAD
        return col

    def draw(
        self,
        *,
        ego: tuple[float, float, float, float],
        pedestrian: tuple[float, float] | None,
        visible: bool,
        sensor: tuple[float, float],
        sensor_range_m: float = 50.0,
        trail: Iterable[tuple[float, float]] = (),
        v_max: float = 20.0,
    ) -> np.ndarray:
        """The frame for ego ``(x, y, psi, v)`` and the pedestrian ``(x, y)``."""
        ex, ey, epsi, ev = ego
        self._left = ex - self.behind_m
        right = self._left + self.width / self.ppm
        img = np.repeat(self._background[:, None, :], self.width, axis=1)

        # Lane markings: kerb lines and a dashed centre line (3 m dashes every 9 m).
        for y in (-ROAD_HALF_WIDTH, ROAD_HALF_WIDTH):
            self._box(img, self._left, y - 0.08, right, y + 0.08, MARKING)
        start = 9.0 * math.floor(self._left / 9.0)
        for x in np.arange(start, right, 9.0):
            self._box(img, x, -0.08, x + 3.0, 0.08, MARKING)
        gx0 = self.street.goal_x
        self._box(img, gx0 - 0.3, -ROAD_HALF_WIDTH, gx0 + 0.3, ROAD_HALF_WIDTH, GOAL)
        for side, xs in self.street.spawn_x.items():
            sign = -1.0 if side == "near" else 1.0
            for x in xs:
                y = sign * self.street.spawn_y
                self._box(img, x - 0.15, y - 0.15, x + 0.15, y + 0.15, SPAWN)

        # What the sensor cannot see: beyond its range, and behind the parked cars.
        sx, sy = sensor
        gx = (self._left + self._dx)[None, :]
        gy = self._y[:, None]
        dark = (gx - sx) ** 2 + (gy - sy) ** 2 > sensor_range_m**2
        img[dark] = (img[dark] * RANGE_DARKEN).astype(np.uint8)
        rects = self.street.rects
        in_view = (rects[:, 2] > self._left - 5.0) & (rects[:, 0] < right + 5.0)
        shadow = np.zeros((self.height, self.width), dtype=bool)
        reach = 2.0 * (self.width + self.height) / self.ppm
        for quad in shadow_polygons((sx, sy), rects[in_view], reach):
            hit = self._convex_mask(quad)
            if hit is not None:
                rows, cols, mask = hit
                shadow[rows, cols] |= mask
        img[shadow] = (img[shadow] * SHADOW_DARKEN).astype(np.uint8)

        for x0, y0, x1, y1 in rects[in_view]:
            self._box(img, x0, y0, x1, y1, PARKED)

        pts = list(trail)
        if pts:
            t = np.asarray(pts, dtype=np.float64)
            c = np.round((t[:, 0] - self._left) * self.ppm).astype(int)
            r = np.round((self.y_top - t[:, 1]) * self.ppm).astype(int)
            ok = (c >= 0) & (c < self.width - 1) & (r >= 0) & (r < self.height - 1)
            for dr in (0, 1):
                for dc in (0, 1):
                    img[r[ok] + dr, c[ok] + dc] = TRAIL

        if pedestrian is not None:
            self._disc(img, pedestrian[0], pedestrian[1], 0.5, SEEN if visible else HIDDEN)

        cos, sin = math.cos(epsi), math.sin(epsi)
        hl, hw = 0.5 * CAR_LENGTH, 0.5 * CAR_WIDTH
        body = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        nose = np.array([[hl, 0.0], [hl - 1.0, 0.6], [hl - 1.0, -0.6]])
        rot = np.array([[cos, sin], [-sin, cos]])
        self._polygon(img, body @ rot + (ex, ey), EGO)
        self._polygon(img, nose @ rot + (ex, ey), EGO_NOSE)

        bar = int(round((self.width // 4) * min(1.0, max(0.0, ev / v_max))))
        img[3:7, 3 : 3 + bar] = SPEED
        return img


def episode_frames(
    env: Any,
    policy: Callable[[np.ndarray], Any] | None = None,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int | None = None,
) -> tuple[list[np.ndarray], dict[str, Any]]:
    """:func:`guidedrl.video.episode_frames`, driven at constant speed by default."""
    return video.episode_frames(env, policy or constant_speed, seed, options, max_steps)


def record_gif(
    env_or_frames: Any,
    path: str | Path,
    *,
    policy: Callable[[np.ndarray], Any] | None = None,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    fps: float | None = None,
    max_steps: int | None = None,
) -> int:
    """Save frames, or one episode of ``env``, as a looping GIF; return the frame count.

    ``env_or_frames`` is either a sequence of ``(H, W, 3)`` uint8 frames or an environment
    made with ``render_mode="rgb_array"``; an environment is reset with ``seed`` and
    ``options`` and driven by ``policy`` (default: constant speed) until the episode ends
    or ``max_steps``. ``fps`` defaults to the environment's ``render_fps`` (1/dt), else 10.
    """
    if hasattr(env_or_frames, "step") and hasattr(env_or_frames, "reset"):
        frames: Sequence[np.ndarray] = episode_frames(
            env_or_frames, policy, seed, options, max_steps
        )[0]
        if fps is None:
            fps = env_or_frames.metadata.get("render_fps", 10)
    else:
        frames = list(env_or_frames)
    return video.write_gif(frames, path, fps)

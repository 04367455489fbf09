"""The street of the pedestrian-crossing task and the geometry of who sees what.

Coordinates follow ``../shared/spec/pedestrian-crossing.md``: metres, ``x`` along the
road in the ego car's direction of travel, ``y`` across it, left positive. The ego car
drives in the right-hand lane (``y < 0``).

Cross-section, from the ego car's kerb outwards (both sides are mirror images)::

    |y| in [0, 3.5]    carriageway: two 3.5 m lanes, ego lane centre at y = -1.75
    |y| in [3.5, 6.0]  parking lane; parked cars 4.5 m x 1.8 m centred at |y| = 4.75
    |y| > 6.0          pavement

Parked cars stand every 6.5 m (2 m gaps) on both kerbs, at the same ``x`` on both, so
that a pedestrian can cross straight through a pair of gaps. The 10 spawn points are
gaps: 5 on the near kerb (the ego's side, ``y < 0``) and 5 on the far kerb. A pedestrian
waits at the pavement end of its gap (``|y| = 5.5``), where the parked car before the gap
hides it from an approaching car until that car is about 2 m (near kerb) or 4 m (far
kerb) from its crossing line; it becomes visible when it steps past the cars' inner edge.

The street is one fixed map: the ego car's initial ``x`` follows from the sampled
distance to the crossing line, so a position along the road means the same place in
every episode (a policy may learn where the gaps are) and the goal line is a constant
(the full state stays Markov without a goal entry).

Everything here is plain NumPy and ``math``; line of sight is a slab test of one segment
against all rectangles at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

LANE_WIDTH = 3.5
ROAD_HALF_WIDTH = 3.5  # two lanes
EGO_LANE_Y = -0.5 * LANE_WIDTH
PARKING_WIDTH = 2.5
PAVEMENT_Y = ROAD_HALF_WIDTH + PARKING_WIDTH  # 6.0: kerb between parking lane and pavement
CAR_LENGTH = 4.5  # both the parked cars and the ego car's body (a mid-size passenger car)
CAR_WIDTH = 1.8
PARKED_Y = 4.75  # |y| of a parked car's centre
PARKED_PITCH = 6.5  # car centre to car centre along a row: 2 m gaps
PARKED_SLOTS = tuple(range(6, 23))  # car k is centred at x = 6.5 k + 3.25: x in [40, 148.5]
SPAWN_Y = 5.5  # |y| where a pedestrian waits, at the pavement end of its gap
# Gap k is centred at x = 6.5 k. Near-kerb spawns use even gaps, far-kerb spawns odd ones,
# so the 10 crossing lines are 6.5 m apart and alternate sides.
SPAWN_X = {
    "near": tuple(PARKED_PITCH * k for k in (10, 12, 14, 16, 18)),  # 65, 78, ..., 117
    "far": tuple(PARKED_PITCH * k for k in (11, 13, 15, 17, 19)),  # 71.5, 84.5, ..., 123.5
}
SPAWN_SIDES = ("near", "far")
# Distance u a pedestrian walks along its crossing line from its spawn point (|y| = 5.5)
# to the kerb line (|y| = 3.5) and to the far spawn point.
U_KERB = 2.0
U_END = 11.0
GOAL_X = 140.0  # the ego car's goal line, 16.5 m past the last crossing line
X_MIN = -200.0  # behind this the ego car has left the map
# The ego car leaves the road when its side crosses the kerb line into the parking lane
# (where the parked cars stand): centre |y| beyond 3.5 - 0.9 = 2.6 m.
OFFROAD_Y = ROAD_HALF_WIDTH - 0.5 * CAR_WIDTH


@dataclass(frozen=True)
class Street:
    """The fixed map: parked-car rectangles, spawn points and the goal line.

    ``rects`` is an ``(N, 4)`` float array of axis-aligned rectangles
    ``(x_min, y_min, x_max, y_max)``, near kerb first, each row sorted by ``x``.
    """

    rects: np.ndarray = field(repr=False)
    spawn_x: dict[str, tuple[float, ...]]
    spawn_y: float = SPAWN_Y
    goal_x: float = GOAL_X
    clear_strip: float = field(init=False)
    """A segment with both ends at ``|y| <`` this cannot touch a parked car."""

    def __post_init__(self) -> None:
        r = self.rects
        if r.ndim != 2 or r.shape[1] != 4 or not np.all(r[:, :2] < r[:, 2:]):
            raise ValueError(f"rects must be (N, 4) rows of (x_min, y_min, x_max, y_max): {r}")
        # Rectangles all lie on one side of y = 0 or the other, so the strip between the
        # innermost edges is free of them, and it is convex.
        inner = np.where(r[:, 1] > 0, r[:, 1], -r[:, 3])
        object.__setattr__(self, "clear_strip", float(inner.min()) if len(r) else math.inf)

    def spawn_point(self, side: str, index: int) -> tuple[float, float]:
        """``(x, y)`` of spawn ``index`` (0 = the first the ego car reaches) on ``side``."""
        sign = -1.0 if side == "near" else 1.0
        return self.spawn_x[side][index], sign * self.spawn_y


def parked_car_rects() -> np.ndarray:
    """The parked cars of both kerbs as ``(x_min, y_min, x_max, y_max)`` rows."""
    rows = []
    for sign in (-1.0, 1.0):
        for k in PARKED_SLOTS:
            cx = PARKED_PITCH * k + 0.5 * PARKED_PITCH
            cy = sign * PARKED_Y
            rows.append(
                (
                    cx - 0.5 * CAR_LENGTH,
                    cy - 0.5 * CAR_WIDTH,
                    cx + 0.5 * CAR_LENGTH,
                    cy + 0.5 * CAR_WIDTH,
                )
            )
    return np.asarray(rows, dtype=np.float64)


STREET = Street(rects=parked_car_rects(), spawn_x=SPAWN_X)


def segment_hits_rectangles(
    p0: tuple[float, float] | np.ndarray,
    p1: tuple[float, float] | np.ndarray,
    rects: np.ndarray,
) -> np.ndarray:
    """Which axis-aligned rectangles the segment ``p0 -> p1`` passes through.

    The slab test (Kay & Kajiya 1986), vectorised over the rows of ``rects``: the segment
    ``p0 + t (p1 - p0)``, ``t in [0, 1]``, crosses a rectangle iff the ``t``-intervals in
    which it lies inside the rectangle's ``x`` slab and its ``y`` slab overlap with positive
    length. Grazing a corner or running along an edge does not count as a hit, so a line of
    sight that just touches a car is not blocked.

    >>> rects = np.array([[0.0, 0.0, 1.0, 1.0], [5.0, 5.0, 6.0, 6.0]])
    >>> segment_hits_rectangles((-1.0, 0.5), (2.0, 0.5), rects).tolist()
    [True, False]
    """
    x0, y0 = float(p0[0]), float(p0[1])
    dx, dy = float(p1[0]) - x0, float(p1[1]) - y0
    lo = np.zeros(len(rects))
    hi = np.ones(len(rects))
    for origin, delta, rmin, rmax in (
        (x0, dx, rects[:, 0], rects[:, 2]),
        (y0, dy, rects[:, 1], rects[:, 3]),
    ):
        if delta == 0.0:
            # Parallel to this slab: inside it for every t or for none.
            outside = (origin <= rmin) | (origin >= rmax)
            hi = np.where(outside, -1.0, hi)
        else:
            t1 = (rmin - origin) / delta
            t2 = (rmax - origin) / delta
            lo = np.maximum(lo, np.minimum(t1, t2))
            hi = np.minimum(hi, np.maximum(t1, t2))
    return lo < hi


def line_of_sight(
    p0: tuple[float, float] | np.ndarray,
    p1: tuple[float, float] | np.ndarray,
    rects: np.ndarray,
) -> bool:
    """True when the segment ``p0 -> p1`` crosses none of ``rects``."""
    return not bool(segment_hits_rectangles(p0, p1, rects).any())


def closest_approach(rx0: float, ry0: float, rx1: float, ry1: float) -> float:
    """Smallest ``|r(t)|`` for ``r`` moving linearly from ``(rx0, ry0)`` to ``(rx1, ry1)``.

    With ``r`` the pedestrian's position relative to the ego car at the start and end of a
    step, this is the closest centre distance during the step, so a fast car cannot jump
    over a pedestrian between two samples (at 50 km/h a step is 1.4 m long).
    """
    dx, dy = rx1 - rx0, ry1 - ry0
    dd = dx * dx + dy * dy
    t = 0.0 if dd == 0.0 else min(1.0, max(0.0, -(rx0 * dx + ry0 * dy) / dd))
    return math.hypot(rx0 + t * dx, ry0 + t * dy)


def first_contact(rx0: float, ry0: float, rx1: float, ry1: float, radius: float) -> float:
    """The first fraction ``t in [0, 1]`` of the step with ``|r(t)| <= radius``.

    ``r`` moves linearly as in :func:`closest_approach`; returns ``nan`` when the distance
    stays above ``radius`` all step.
    """
    dx, dy = rx1 - rx0, ry1 - ry0
    c = rx0 * rx0 + ry0 * ry0 - radius * radius
    if c <= 0.0:
        return 0.0
    a = dx * dx + dy * dy
    b = 2.0 * (rx0 * dx + ry0 * dy)
    disc = b * b - 4.0 * a * c
    if a == 0.0 or disc < 0.0:
        return math.nan
    t = (-b - math.sqrt(disc)) / (2.0 * a)
    return t if 0.0 <= t <= 1.0 else math.nan


def shadow_polygons(
    sensor: tuple[float, float] | np.ndarray, rects: np.ndarray, reach: float
) -> np.ndarray:
    """The region each rectangle hides from ``sensor``, as ``(N, 4, 2)`` convex quads.

    A quad runs from the rectangle's two silhouette corners (the corners seen at the
    smallest and largest angle from the sensor) out to ``reach`` metres beyond them along
    the rays from the sensor. Rectangles that contain the sensor get an empty quad.
    """
    s = np.asarray(sensor, dtype=np.float64)
    x0, y0, x1, y1 = rects[:, 0], rects[:, 1], rects[:, 2], rects[:, 3]
    corners = np.stack(
        [np.stack([x0, y0], -1), np.stack([x1, y0], -1), np.stack([x1, y1], -1)]
        + [np.stack([x0, y1], -1)],
        axis=1,
    )  # (N, 4, 2)
    v = corners - s
    m = 0.5 * (rects[:, :2] + rects[:, 2:]) - s  # towards each centre
    cross = m[:, None, 0] * v[..., 1] - m[:, None, 1] * v[..., 0]
    dot = np.einsum("nk,nck->nc", m, v)
    angle = np.arctan2(cross, dot)
    idx = np.arange(len(rects))
    c_lo = corners[idx, angle.argmin(1)]
    c_hi = corners[idx, angle.argmax(1)]

    def push(c: np.ndarray) -> np.ndarray:
        d = c - s
        return c + d * (reach / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9))

    quads = np.stack([c_lo, c_hi, push(c_hi), push(c_lo)], axis=1)
    inside = (s[0] > x0) & (s[0] < x1) & (s[1] > y0) & (s[1] < y1)
    quads[inside] = s
    return quads

"""Where the positions and velocities sit in the observation of each MuJoCo task that
guidedrl masks: the task names the ids are parsed against (:mod:`guidedrl.envs.ids`) and
the masks of :mod:`guidedrl.envs.pomdp` (``../shared/spec/pomdp-tasks.md``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TaskLayout:
    """Where the positions and velocities sit in a task's observation (0-based)."""

    positions: tuple[int, ...]
    velocities: tuple[int, ...]
    masked: tuple[int, ...]
    """The reference mask of the original work, translated to 0-based indices."""


def _r(a: int, b: int) -> tuple[int, ...]:
    return tuple(range(a, b + 1))


LAYOUTS: dict[str, TaskLayout] = {
    "HalfCheetah": TaskLayout(_r(0, 7), _r(8, 16), (4, 5, 9)),
    "Hopper": TaskLayout(_r(0, 4), _r(5, 10), (3, 4, 5, 6)),
    # cart x, sin(q1), sin(q2), cos(q1), cos(q2) | velocities 5-7 | constraint forces after
    "InvertedDoublePendulum": TaskLayout(_r(0, 4), _r(5, 7), (0, 3)),
    "Walker2d": TaskLayout(_r(0, 7), _r(8, 16), _r(8, 13)),
    "Swimmer": TaskLayout(_r(0, 2), _r(3, 7), _r(1, 5)),
}

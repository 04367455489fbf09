"""The fixed 1,000-scenario test of the pedestrian-crossing task and its tables.

Every policy meets the same scenarios: :func:`fixed_scenarios` draws them once from the
training distribution with its own seed, as complete ``reset`` option dicts (speeds,
distance, spawn point, behaviour and its timing), and :func:`evaluate_driving` replays
them with a reset seed fixed by the scenario's index, so sensor noise is identical too.

Metrics (``../shared/spec/pedestrian-crossing.md``): crash rate, mean impact speed over
the crashes, near-pass rate (closest approach in ``[1.5, 3)`` m and no collision), and,
so that a car that never moves cannot look safe, success rate (goal reached without a
collision) and mean time to goal over the successes.

>>> from guidedrl.envs.driving.policies import ttc_brake
>>> episodes, summary = evaluate_driving(ttc_brake(), fixed_scenarios(n=5), "partial")
>>> len(episodes), summary["episodes"]
(5, 5)

:func:`reference_table` writes the table of the non-learning controllers.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from guidedrl.envs.driving.config import DISCOUNT, OBSERVABILITIES, DrivingConfig
from guidedrl.envs.driving.env import PedestrianCrossingEnv
from guidedrl.envs.driving.geometry import EGO_LANE_Y, SPAWN_Y
from guidedrl.envs.driving.policies import constant_speed, ttc_brake
from guidedrl.envs.driving.register import task_spec
from guidedrl.envs.driving.scenario import check_options, draw_scenario

SUMMARY_COLUMNS = (
    "crash_pct",
    "mean_impact_speed_kmh",
    "near_pass_pct",
    "success_pct",
    "mean_time_to_goal_s",
    "offroad_pct",
    "timeout_pct",
    "mean_return",
)
_HEADERS = {
    "crash_pct": "crash %",
    "mean_impact_speed_kmh": "impact speed km/h",
    "near_pass_pct": "near pass %",
    "success_pct": "success %",
    "mean_time_to_goal_s": "time to goal s",
    "offroad_pct": "off road %",
    "timeout_pct": "time-out %",
    "mean_return": "return",
}


@dataclass(frozen=True)
class EpisodeOutcome:
    """What happened in one test episode."""

    collision: bool
    impact_speed_kmh: float
    """Ego speed at contact; NaN without a collision (so means skip it)."""
    near_pass: bool
    """Closest approach within the near-miss band and no collision."""
    success: bool
    """Reached the goal line without a collision."""
    offroad: bool
    timeout: bool
    time_s: float
    min_distance_m: float
    episode_return: float
    steps: int
    discounted_return: float = math.nan
    """``sum_t gamma^t r_t`` over the episode's decisions (gamma = :data:`DISCOUNT`)."""


def fixed_scenarios(
    n: int = 1000, seed: int = 0, config: DrivingConfig | None = None
) -> list[dict[str, Any]]:
    """``n`` test scenarios drawn from the training distribution of ``config``.

    Each is a complete ``reset(options=...)`` dict; the list depends only on
    ``(n, seed, config)``, and a longer list starts with the shorter one.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"fixed_scenarios: n must be a positive int, got {n!r}")
    config = config or DrivingConfig()
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5CE7]))
    return [draw_scenario(rng, config) for _ in range(n)]


COLLISION_COURSE_SPEEDS_KMH = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0)
"""Car speeds of :func:`collision_course_scenarios`: training draws 20–50 km/h."""
COLLISION_COURSE_PEDESTRIAN_MPS = (1.4, 2.5, 4.0)
"""Walking, jogging and running pedestrians (training draws 0.5–4 m/s)."""


def collision_course_scenarios(
    speeds_kmh: Sequence[float] = COLLISION_COURSE_SPEEDS_KMH,
    pedestrian_mps: Sequence[float] = COLLISION_COURSE_PEDESTRIAN_MPS,
    spawn_indices: Sequence[int] = (0, 2, 4),
) -> list[dict[str, Any]]:
    """Pedestrians stepping out from behind the parked cars on a collision course, as in
    the AEB pedestrian tests: a car that holds its speed arrives at the crossing line
    exactly when the pedestrian reaches the lane centre.

    One scenario per car speed x pedestrian speed x side (near kerb, far kerb) x spawn
    gap, ``7 x 3 x 2 x 3 = 126`` by default, each a ``reset`` option dict (behaviour
    ``cross``: the pedestrian walks from the first step). Speeds reach beyond the
    training range on purpose; a fast pedestrian from the near kerb is visible for half a
    second before the lane centre, so only a car that has already slowed past the
    occluded gap can stop. Deterministic: no draw, so any policy meets the same ones.

    >>> s = collision_course_scenarios()
    >>> len(s), s[0]["ego_speed_kmh"], s[0]["spawn_side"], round(s[0]["distance_m"], 2)
    (126, 10.0, 'near', 7.44)
    """
    walk = {"near": SPAWN_Y - abs(EGO_LANE_Y), "far": SPAWN_Y + abs(EGO_LANE_Y)}
    scenarios = []
    for kmh in speeds_kmh:
        for mps in pedestrian_mps:
            for side, metres in walk.items():
                for index in spawn_indices:
                    scenarios.append(
                        {
                            "ego_speed_kmh": float(kmh),
                            "pedestrian_speed_mps": float(mps),
                            "distance_m": kmh / 3.6 * metres / mps,
                            "spawn_side": side,
                            "spawn_index": int(index),
                            "pedestrian_behaviour": "cross",
                        }
                    )
    return scenarios


def episode_seed(seed: int, index: int) -> int:
    """The reset seed of scenario ``index`` of a set drawn with ``seed`` in
    :func:`evaluate_driving` (it drives the sensor noise): ``guidedrl drive-video`` replays
    the same episode with it."""
    return int(np.random.SeedSequence([seed, 0xE7A1, index]).generate_state(1)[0])


def evaluate_driving(
    policy: Callable[[np.ndarray], Any],
    scenarios: Sequence[Mapping[str, Any]],
    observability: str = "partial",
    *,
    config: DrivingConfig | None = None,
    seed: int = 0,
    env_id: str | None = None,
    gamma: float = DISCOUNT,
) -> tuple[list[EpisodeOutcome], dict[str, Any]]:
    """Run ``policy`` once on every scenario; return the episodes and their summary.

    ``policy`` maps an observation to an action; if it has a ``reset()`` method (a policy
    with a history), it is called before each episode, and ``observe_reward(r)`` (a
    recurrent policy) after each step. The task is ``config`` (default ``DrivingConfig()``,
    v2) in ``observability``, or, given ``env_id`` (e.g.
    ``guidedrl/PedestrianCrossing-PO-v1``, the id a policy was trained on), that id's
    config and observability, with its decision interval and observation encoding. The
    environment is the class itself (no Gymnasium wrappers or checker, for speed);
    scenario ``i`` is reset with a seed fixed by ``(seed, i)``, which drives the sensor
    noise.
    """
    if env_id is not None:
        if config is not None:
            raise ValueError("evaluate_driving: pass config or env_id, not both")
        config, observability = task_spec(env_id)
    if observability not in OBSERVABILITIES:
        raise ValueError(f"observability must be one of {OBSERVABILITIES}, got {observability!r}")
    if len(scenarios) == 0:
        raise ValueError("evaluate_driving needs at least one scenario")
    env = PedestrianCrossingEnv(config, observability=observability)
    for i, scenario in enumerate(scenarios):
        try:
            check_options(dict(scenario), env.config)
        except ValueError as e:
            raise ValueError(f"scenario {i}: {e}") from e
    episodes = []
    reset_policy = getattr(policy, "reset", None)  # policies with memory (histories)
    observe_reward = getattr(policy, "observe_reward", None)  # recurrent: r_{t-1} is an input
    for i, scenario in enumerate(scenarios):
        obs, info = env.reset(seed=episode_seed(seed, i), options=dict(scenario))
        if reset_policy is not None:
            reset_policy()
        total, discounted, weight, steps = 0.0, 0.0, 1.0, 0
        terminated = truncated = False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            if observe_reward is not None:
                observe_reward(reward)
            total += reward
            discounted += weight * reward
            weight *= gamma
            steps += 1
        crash = bool(info["collision"])
        episodes.append(
            EpisodeOutcome(
                collision=crash,
                impact_speed_kmh=float(info["impact_speed_kmh"]) if crash else math.nan,
                near_pass=bool(info["near_miss"]) and not crash,
                success=bool(info["reached_goal"]),
                offroad=bool(info["offroad"]),
                timeout=bool(info["timed_out"]),
                time_s=float(info["time"]),
                min_distance_m=float(info["min_distance"]),
                episode_return=float(total),
                steps=steps,
                discounted_return=float(discounted),
            )
        )
    return episodes, summarise(episodes, observability)


def by_behaviour(
    scenarios: Sequence[Mapping[str, Any]], episodes: Sequence[EpisodeOutcome]
) -> list[dict[str, Any]]:
    """Episodes, crashes, time-outs and successes by the scenario's pedestrian behaviour,
    with the mean discounted return of the time-outs and of the successes (where a
    waiting pedestrian makes waiting or passing the choice the objective prices)."""
    groups: dict[str, list[EpisodeOutcome]] = {}
    for scenario, e in zip(scenarios, episodes, strict=True):
        groups.setdefault(str(scenario["pedestrian_behaviour"]), []).append(e)

    def mean(values: list[float]) -> float:
        return float(np.mean(values)) if values else math.nan

    return [
        {
            "behaviour": name,
            "episodes": len(group),
            "crashes": sum(e.collision for e in group),
            "timeouts": sum(e.timeout for e in group),
            "successes": sum(e.success for e in group),
            "timeout_discounted_return": mean([e.discounted_return for e in group if e.timeout]),
            "success_discounted_return": mean([e.discounted_return for e in group if e.success]),
        }
        for name, group in sorted(groups.items())
    ]


def contrast(
    crashing: Sequence[EpisodeOutcome], safe: Sequence[Sequence[EpisodeOutcome]]
) -> list[int]:
    """Indices of the scenarios where ``crashing`` (one run's outcomes) crashes and none of
    the ``safe`` runs does, in scenario order."""
    return [
        i
        for i, e in enumerate(crashing)
        if e.collision and not any(run[i].collision for run in safe)
    ]


def summarise(episodes: Sequence[EpisodeOutcome], observability: str = "") -> dict[str, Any]:
    """Rates in percent and means; a mean over no episodes is NaN."""
    n = len(episodes)
    if n == 0:
        raise ValueError("summarise needs at least one episode")

    def pct(flag: str) -> float:
        return 100.0 * sum(bool(getattr(e, flag)) for e in episodes) / n

    def mean(values: list[float]) -> float:
        return float(np.mean(values)) if values else math.nan

    return {
        "observability": observability,
        "episodes": n,
        "crash_pct": pct("collision"),
        "mean_impact_speed_kmh": mean([e.impact_speed_kmh for e in episodes if e.collision]),
        "near_pass_pct": pct("near_pass"),
        "success_pct": pct("success"),
        "mean_time_to_goal_s": mean([e.time_s for e in episodes if e.success]),
        "offroad_pct": pct("offroad"),
        "timeout_pct": pct("timeout"),
        "mean_return": mean([e.episode_return for e in episodes]),
        "mean_discounted_return": mean([e.discounted_return for e in episodes]),
        "mean_decisions": mean([float(e.steps) for e in episodes]),
    }


def _rows(summaries: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    if not summaries:
        raise ValueError("no summaries to write")
    rows = []
    for name, s in summaries.items():
        missing = [k for k in SUMMARY_COLUMNS if k not in s]
        if missing:
            raise ValueError(f"summary {name!r} lacks {missing}")
        row = {"policy": name, "observability": s.get("observability", "")}
        row["episodes"] = s.get("episodes", "")
        row.update({k: s[k] for k in SUMMARY_COLUMNS})
        rows.append(row)
    return rows


def write_summary_csv(summaries: Mapping[str, Mapping[str, Any]], path: str | Path) -> Path:
    """One row per policy (``{name: summary}``, in order); NaN written as ``nan``."""
    rows = _rows(summaries)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def summary_markdown(summaries: Mapping[str, Mapping[str, Any]], digits: int = 1) -> str:
    """A Markdown table, one row per policy; a mean over no episodes shows as ``-``."""
    rows = _rows(summaries)
    head = ["policy", "observability", "episodes", *(_HEADERS[k] for k in SUMMARY_COLUMNS)]

    def cell(value: Any) -> str:
        if isinstance(value, float):
            return "-" if math.isnan(value) else f"{value:.{digits}f}"
        return str(value)

    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        lines.append("| " + " | ".join(cell(v) for v in row.values()) + " |")
    return "\n".join(lines) + "\n"


def write_summary_markdown(
    summaries: Mapping[str, Mapping[str, Any]], path: str | Path, digits: int = 1
) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(summary_markdown(summaries, digits))
    return path


def write_episodes_csv(episodes: Sequence[EpisodeOutcome], path: str | Path) -> Path:
    """Per-episode outcomes, one row each, in scenario order."""
    if not episodes:
        raise ValueError("no episodes to write")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(asdict(episodes[0])))
        writer.writeheader()
        writer.writerows(asdict(e) for e in episodes)
    return path


def reference_table(
    out_dir: str | Path,
    n: int = 1000,
    seed: int = 0,
    verbose: bool = True,
    config: DrivingConfig | None = None,
) -> dict[str, dict[str, Any]]:
    """Evaluate the non-learning controllers in both observabilities of ``config`` (default
    v2; ``V0_CONFIG`` for the task as first built) on the same ``fixed_scenarios(n,
    seed)``; write ``driving_reference.csv`` and ``.md`` to ``out_dir``.

    ``python -c "from guidedrl.envs.driving.evaluation import reference_table as t; t('out')"``
    """
    scenarios = fixed_scenarios(n, seed)
    summaries = {}
    for observability in ("full", "partial"):
        for name, policy in (("constant speed", constant_speed), ("TTC brake", ttc_brake())):
            start = time.perf_counter()
            _, summary = evaluate_driving(
                policy, scenarios, observability, seed=seed, config=config
            )
            summaries[f"{name}, {observability}"] = summary
            if verbose:
                print(f"{name}, {observability}: {time.perf_counter() - start:.1f} s")
    out = Path(out_dir)
    write_summary_csv(summaries, out / "driving_reference.csv")
    write_summary_markdown(summaries, out / "driving_reference.md")
    if verbose:
        print(summary_markdown(summaries))
    return summaries

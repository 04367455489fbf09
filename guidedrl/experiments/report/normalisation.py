"""Normalised scores for the aggregate figure (rliable's style): a uniform random
policy's return -> 0, a reference return -> 1, per task.

The reference is the fully observable SAC row's final-return IQM (the row named
:data:`FULL_REFERENCE` of the task's fully observable cell, same version and budget)
where the report has one, else the best non-privileged row's final-return IQM of the
task itself (:class:`Normaliser` says which). The random policy's return is the mean
over :data:`RANDOM_EPISODES` episodes (seeds 0, 1, ...) of actions drawn uniformly from
the action space, rolled out once per environment id and cached in
``random_returns.json`` beside the report (:func:`random_returns`): recomputed only for
an id the file lacks.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from guidedrl.errors import GuidedRLError
from guidedrl.experiments.report.cells import Cell

RANDOM_FILE = "random_returns.json"
RANDOM_EPISODES = 10
RANDOM_EPISODE_LIMIT = 100_000
"""The most steps a random episode may take: an environment without a time limit would
otherwise keep the report (and a study's end-of-run line) waiting for ever."""
FULL_REFERENCE = "sac"  # the row whose fully observable return is 1


@functools.cache
def random_policy_returns(env_id: str, episodes: int = RANDOM_EPISODES) -> tuple[float, ...]:
    """The undiscounted returns of ``episodes`` episodes of a uniform random policy on
    ``env_id`` (episode ``k``: ``reset(seed=k)``, actions from ``default_rng(k)``); once
    per process and id. :class:`GuidedRLError` where an episode runs past
    :data:`RANDOM_EPISODE_LIMIT` steps."""
    from guidedrl.envs.making import make

    env = make(env_id)
    space = env.action_space
    out = []
    try:
        for k in range(episodes):
            env.reset(seed=k)
            rng = np.random.default_rng(k)
            total, done, steps = 0.0, False, 0
            while not done:
                if steps == RANDOM_EPISODE_LIMIT:
                    raise GuidedRLError(
                        f"a random episode on {env_id} did not end within "
                        f"{RANDOM_EPISODE_LIMIT:,} steps (no time limit?): no random return"
                    )
                action = rng.uniform(space.low, space.high).astype(space.dtype)
                _, reward, terminated, truncated, _ = env.step(action)
                total += float(reward)
                done, steps = terminated or truncated, steps + 1
            out.append(total)
    finally:
        env.close()
    return tuple(out)


def _cached_table(path: Path) -> dict:
    """``path``'s ``returns`` (env id → ``{"mean", "returns"}``); empty where no file."""
    return json.loads(path.read_text()).get("returns", {}) if path.is_file() else {}


def random_returns(env_ids: Iterable[str], path: Path) -> dict[str, float | str]:
    """The random policy's mean return of each id, read from ``path`` (a JSON file) or,
    for an id it lacks, rolled out and added to it. An id that cannot be made here maps
    to the reason (a string), and is not cached; so does one whose random rollout fails
    (a user's environment: the report is written without its normalised scores)."""
    path = Path(path)
    table = _cached_table(path)
    out: dict[str, float | str] = {}
    changed = False
    for env_id in sorted(set(env_ids)):
        if env_id not in table:
            try:
                returns = random_policy_returns(env_id)
            except GuidedRLError as e:
                out[env_id] = str(e)
                continue
            except Exception as e:  # a user's environment: the report goes on without it
                out[env_id] = f"a random policy could not run on {env_id} ({type(e).__name__}: {e})"
                continue
            table[env_id] = {"mean": float(np.mean(returns)), "returns": list(returns)}
            changed = True
        out[env_id] = float(table[env_id]["mean"])
    if changed:
        doc = {
            "policy": "uniform random actions over the action space",
            "episodes": RANDOM_EPISODES,
            "seeds": f"episode k: env.reset(seed=k), actions from numpy default_rng(k), "
            f"k = 0..{RANDOM_EPISODES - 1}",
            "returns": dict(sorted(table.items())),
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(doc, indent=1) + "\n")
    return out


def cached_random_returns(path: Path) -> dict[str, float]:
    """The random policy's mean return of each id that ``path`` (:func:`random_returns`'
    cache) holds; nothing is rolled out (an empty dict where there is no cache)."""
    return {env_id: float(v["mean"]) for env_id, v in _cached_table(Path(path)).items()}


@dataclass
class Normaliser:
    """``(x - random) / (reference - random)`` of one task."""

    random: float
    reference: float
    what: str  # the reference, in words: "fully observable sac" or "best non-privileged: sac-h4"

    def __call__(self, x):
        return (np.asarray(x, float) - self.random) / (self.reference - self.random)


def group_key(c: Cell) -> tuple:
    return (c.task, c.observability, c.version, c.budget)


def normalisers(
    cells: list[Cell], randoms: dict[str, float | str]
) -> dict[tuple, Normaliser | str]:
    """A :class:`Normaliser` for each task that is not fully observable (a
    :func:`group_key`), or why it has none."""
    groups: dict[tuple, list[Cell]] = {}
    for c in cells:
        groups.setdefault(group_key(c), []).append(c)
    out: dict[tuple, Normaliser | str] = {}
    for key, group in groups.items():
        task, obs, version, budget = key
        if obs == "full":
            continue
        env_id = group[0].runs[0].config["env"]
        random = randoms.get(env_id, f"no random return for {env_id}")
        if isinstance(random, str):
            out[key] = random
            continue
        full = groups.get((task, "full", version, budget), [])
        ref = next((c for c in full if c.algorithm == FULL_REFERENCE), None)
        what = f"fully observable {FULL_REFERENCE}"
        if ref is None:
            plain = [c for c in group if c.role == "baseline"]
            if not plain:
                out[key] = "no fully observable sac row and no non-privileged row"
                continue
            ref = max(plain, key=lambda c: c.iqm_ci()[0])
            what = f"best non-privileged row: {ref.algorithm}"
        reference = ref.iqm_ci()[0]
        if not reference > random or math.isnan(reference):
            out[key] = f"the reference ({what}, {reference:.2f}) is not above the random policy"
            continue
        out[key] = Normaliser(random, reference, what)
    return out

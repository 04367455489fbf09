"""Signs that a run failed in a way its mean return does not say, read from its
``progress.csv`` alone (so every run ever written can be checked, and nothing about
training changes).

Three findings, each a plain rule over the logged columns:

- ``critic-diverged``: the last logged critic loss is at least
  :data:`DIVERGENCE_FACTOR` times the smallest of the first three logged — the critic's
  targets running away from the returns (TD3's Walker2d seed 0 at 1M: 5.2 at 10k,
  5.9 million at 1M, its deterministic actor saturated at ±1 the whole way). Over the
  committed runs with a critic loss (363 on 2026-12-23), the healthy ones' growth is at
  most 272× (InvertedDoublePendulum, whose returns rise from ~300 to ~9,300), so the
  factor leaves a margin of about 37 (``docs/studies.md`` quotes it;
  ``tests/test_health.py`` checks it against every committed run).
- ``never-improved``: no evaluation after the first scores higher than the first (at
  least three evaluations): whatever the run learned after its first 10,000 steps or
  so, the policy it deploys is not better than what it had then — on Walker2d, a
  walker that learned to stand or fall, not to walk.
- ``below-random``: no evaluation scored above a uniform-random policy's mean return on
  the run's task (the report's ``random_returns.json``; so only where a report gives
  that return): the deployed policy is no better than flailing — TD3's Walker2d seed 0
  at 100k, which falls over backwards every episode (−8.3 against random's 6.7), and
  whose critic had not diverged yet.

None is a verdict on the method: a finding is printed beside the numbers, which
count as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guidedrl.experiments.runs import RunDir

DIVERGENCE_FACTOR = 10_000.0
"""How many times its early critic loss a run's last one must be to count as diverged."""


@dataclass(frozen=True)
class Finding:
    kind: str  # "critic-diverged", "never-improved" or "below-random"
    text: str  # one sentence with the numbers behind it


def _logged(run: RunDir, column: str) -> tuple[np.ndarray, np.ndarray]:
    values = run.progress.get(column)
    if values is None:
        return np.zeros(0, np.int64), np.zeros(0)
    kept = ~np.isnan(values)
    return run.steps[kept], values[kept]


def _critic_loss_ends(run: RunDir) -> tuple[int, float, int, float] | None:
    """(step, loss) of the smallest of the first three logged critic losses and of the
    last one; None with fewer than four logged."""
    steps, loss = _logged(run, "critic_loss")
    if len(loss) < 4:
        return None
    first = int(np.argmin(loss[:3]))
    return int(steps[first]), float(loss[first]), int(steps[-1]), float(loss[-1])


def _growth(early: float, last: float) -> float:
    return last / max(early, 1e-12)


def critic_loss_growth(run: RunDir) -> float | None:
    """The last logged critic loss over the smallest of the first three (the quantity
    ``critic-diverged`` thresholds); None with fewer than four logged."""
    ends = _critic_loss_ends(run)
    return None if ends is None else _growth(ends[1], ends[3])


def critic_diverged(run: RunDir) -> Finding | None:
    ends = _critic_loss_ends(run)  # the column read once
    if ends is None:
        return None
    early_step, early, last_step, last = ends
    growth = _growth(early, last)
    if not growth >= DIVERGENCE_FACTOR:
        return None
    return Finding(
        "critic-diverged",
        f"critic loss {early:.3g} at step {early_step:,} and {last:.3g} "
        f"at step {last_step:,} ({growth:,.0f}×)",
    )


def never_improved(run: RunDir) -> Finding | None:
    steps, returns = _logged(run, "eval_return_mean")
    if len(returns) < 3 or np.any(returns[1:] > returns[0]):
        return None
    return Finding(
        "never-improved",
        f"no evaluation after the first (step {int(steps[0]):,}: {float(returns[0]):.1f}) "
        f"scored higher; the best of the {len(returns) - 1} later ones "
        f"{float(np.max(returns[1:])):.1f}",
    )


def below_random(run: RunDir, random_return: float | None) -> Finding | None:
    steps, returns = _logged(run, "eval_return_mean")
    if random_return is None or len(returns) < 3 or np.max(returns) > random_return:
        return None
    best = int(np.argmax(returns))
    return Finding(
        "below-random",
        f"its best evaluation ({float(returns[best]):.1f}, step {int(steps[best]):,}) is no "
        f"better than a uniform-random policy's mean return on the task ({random_return:.1f})",
    )


def findings(run: RunDir, random_return: float | None = None) -> list[Finding]:
    """Every finding of one run (an empty list for a healthy-looking one);
    ``below-random`` only where ``random_return`` (the task's random policy's mean
    return) is given."""
    found = (critic_diverged(run), never_improved(run), below_random(run, random_return))
    return [f for f in found if f is not None]


DEFINITIONS = {
    "critic-diverged": f"the last critic loss ≥ {DIVERGENCE_FACTOR:,.0f} × the smallest of "
    "the first three",
    "never-improved": "no evaluation after the first scored higher",
    "below-random": "no evaluation scored above a uniform-random policy's mean return on "
    "the task (`random_returns.json`)",
}


def section(flagged: list[tuple[str, list[Finding]]], runs: int) -> list[str]:
    """``## Run health``, a report's section: each run (its name as the report shows it)
    with its findings, a line each, out of ``runs`` finished runs (nothing where no run
    has a finding)."""
    if not flagged:
        return []
    kinds = {f.kind for _, found in flagged for f in found}
    lines = [
        "",
        f"## Run health ({len(flagged)} of {runs} complete runs with a finding)",
        "",
        "Read from each run's progress.csv (`guidedrl.experiments.health`): "
        + "; ".join(f"*{k}* — {DEFINITIONS[k]}" for k in DEFINITIONS if k in kinds)
        + ". The runs count in the tables as they are.",
        "",
    ]
    for name, found in flagged:
        lines += [f"- `{name}`: **{f.kind}**: {f.text}" for f in found]
    return lines

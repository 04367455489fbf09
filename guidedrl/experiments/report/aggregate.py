"""The aggregate over tasks (rliable's style, Agarwal et al. 2021): per task and over
the tasks of one observability, version and budget, the IQM of the normalised final
return with its 95 % stratified bootstrap CI, and the probability of improvement of
each privileged row over each non-privileged one with its CI; ``aggregate.csv``.

A row enters the over-tasks numbers only if it was run on every task of its setting
(a pooled IQM over a subset of tasks is not comparable with one over all of them); the
rows left out are named. Per task, every row.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

from guidedrl.experiments.report.cells import Cell
from guidedrl.experiments.report.normalisation import Normaliser, group_key
from guidedrl.experiments.report.statistics import iqm_ci, probability_of_improvement


@dataclass
class Estimate:
    scope: str  # a task ("Hopper (v4)") or "all N tasks"
    kind: str  # "iqm" (normalised final return) or "poi" (P(algorithm > versus))
    algorithm: str
    versus: str
    point: float
    low: float
    high: float
    tasks: int
    seeds: str  # seeds per task: "5" or "3-5"


@dataclass
class Setting:
    """The tasks of one observability, version and budget, and their aggregate."""

    observability: str
    version: str
    budget: int
    tasks: list[tuple] = field(default_factory=list)  # group keys, normalised
    norms: dict[tuple, Normaliser] = field(default_factory=dict)
    skipped: dict[tuple, str] = field(default_factory=dict)  # task -> why not normalised
    rows: dict[tuple, list[Cell]] = field(default_factory=dict)  # task -> its rows
    per_task: dict[tuple, list[Estimate]] = field(default_factory=dict)
    overall: list[Estimate] = field(default_factory=list)
    poi: list[Estimate] = field(default_factory=list)  # over tasks
    poi_per_task: list[Estimate] = field(default_factory=list)
    left_out: dict[str, int] = field(default_factory=dict)  # row -> tasks it has

    @property
    def common(self) -> list[str]:
        """The rows run on every normalised task, in report order."""
        names = [{c.algorithm for c in self.rows[t]} for t in self.tasks]
        every = set.intersection(*names) if names else set()
        first = self.rows[self.tasks[0]] if self.tasks else []
        return [c.algorithm for c in first if c.algorithm in every]


def task_label(key: tuple) -> str:
    task, _, version, _ = key
    return f"{task} ({version})" if version else task


def _seeds(cells: list[Cell]) -> str:
    n = sorted({len(c.runs) for c in cells})
    return f"{n[0]}" if len(n) == 1 else f"{n[0]}-{n[-1]}"


def _normalised_iqm(c: Cell, norm: Normaliser) -> tuple[float, float, float]:
    """The cell's final-return IQM and CI, normalised: the IQM and a percentile
    interval move with an increasing affine map, so this is the bootstrap of the
    normalised scores (the same resamples as the table's)."""
    point, lo, hi = c.iqm_ci()
    return float(norm(point)), float(norm(lo)), float(norm(hi))


def settings(cells: list[Cell], norms: dict[tuple, Normaliser | str]) -> list[Setting]:
    """One :class:`Setting` per observability (not fully observable), version and
    budget of ``cells``, with its estimates."""
    found: dict[tuple, Setting] = {}
    for c in cells:
        key = group_key(c)
        if key not in norms:
            continue
        s = found.setdefault(
            (c.observability, c.version, c.budget),
            Setting(c.observability, c.version, c.budget),
        )
        norm = norms[key]
        if isinstance(norm, str):
            s.skipped[key] = norm
            continue
        if key not in s.rows:
            s.tasks.append(key)
            s.norms[key] = norm
            s.rows[key] = []
        s.rows[key].append(c)
    for s in found.values():
        _estimate(s)
    return list(found.values())


def _estimate(s: Setting) -> None:
    for key in s.tasks:
        rows, norm, label = s.rows[key], s.norms[key], task_label(key)
        s.per_task[key] = [
            Estimate(label, "iqm", c.algorithm, "", *_normalised_iqm(c, norm), 1, _seeds([c]))
            for c in rows
        ]
        for x in (c for c in rows if c.role != "baseline"):
            for y in (c for c in rows if c.role == "baseline"):
                s.poi_per_task.append(
                    Estimate(
                        label, "poi", x.algorithm, y.algorithm,
                        *probability_of_improvement([x.finals], [y.finals]), 1,
                        _seeds([x, y]),
                    )
                )  # fmt: skip
    if len(s.tasks) < 2:
        return
    common = s.common
    every = [{c.algorithm: c for c in s.rows[t]} for t in s.tasks]
    for name in {c.algorithm for t in s.tasks for c in s.rows[t]} - set(common):
        s.left_out[name] = sum(name in e for e in every)
    scope = f"all {len(s.tasks)} tasks"
    for name in common:
        cells = [e[name] for e in every]
        strata = [s.norms[t](c.finals) for t, c in zip(s.tasks, cells, strict=True)]
        s.overall.append(
            Estimate(scope, "iqm", name, "", *iqm_ci(strata), len(s.tasks), _seeds(cells))
        )
    for x in (n for n in common if every[0][n].role != "baseline"):
        for y in (n for n in common if every[0][n].role == "baseline"):
            xs = [e[x].finals for e in every]
            ys = [e[y].finals for e in every]
            seeds = _seeds([e[n] for e in every for n in (x, y)])
            point = probability_of_improvement(xs, ys)
            s.poi.append(Estimate(scope, "poi", x, y, *point, len(s.tasks), seeds))


AGGREGATE_COLUMNS = (
    "observability", "version", "budget", "scope", "statistic", "algorithm", "versus",
    "point", "ci_low", "ci_high", "tasks", "seeds",
)  # fmt: skip


def write_aggregate_csv(found: list[Setting], path: Path) -> Path:
    """Every estimate of every setting: the normalised final-return IQM per task and over
    tasks, the probability of improvement over tasks and per task."""

    def value(v):
        return "" if isinstance(v, float) and math.isnan(v) else repr(v)

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(AGGREGATE_COLUMNS)
        for s in found:
            every = [e for t in s.tasks for e in s.per_task[t]]
            for e in [*every, *s.overall, *s.poi, *s.poi_per_task]:
                stat = "iqm_normalised_final" if e.kind == "iqm" else "probability_of_improvement"
                w.writerow(
                    [s.observability, s.version, s.budget, e.scope, stat, e.algorithm, e.versus]
                    + [value(e.point), value(e.low), value(e.high), e.tasks, e.seeds]
                )
    return path

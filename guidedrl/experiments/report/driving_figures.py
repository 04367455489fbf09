"""The driving report's figures: each learner's crash % with its intervals, per
observability and scenario set (``crashes.png``, numbers in ``crashes.csv``), and each
row's learning curve (``curves.png``). A row here is
:class:`~guidedrl.experiments.report.driving.Row` (read, never imported: that module
calls this one)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from guidedrl.experiments.plots import (
    Curve,
    Interval,
    IntervalPanel,
    Panel,
    algorithm_colours,
    plot_intervals,
    plot_panels,
    seeds_label,
)
from guidedrl.experiments.report.cells import report_role
from guidedrl.experiments.report.figures import MAX_LINES, ROLE_MARKERS, ROLE_STYLES
from guidedrl.experiments.report.statistics import CONFIDENCE, iqm_band, mean_ci, wilson

OBSERVABILITIES = (("partial", "partially observable"), ("full", "fully observable"))


@dataclass
class Crashes:
    """A row's crash rates on one scenario set: one per finished seed, in %."""

    row: object  # a driving Row
    suite: str
    pcts: list[float]
    scenarios: int

    @property
    def episodes(self) -> int:
        return self.scenarios * len(self.pcts)

    @property
    def crashes(self) -> int:
        return round(sum(self.pcts) * self.scenarios / 100)

    @property
    def pct(self) -> float:
        return 100 * self.crashes / self.episodes

    @property
    def wilson(self) -> tuple[float, float]:
        return wilson(self.crashes, self.episodes)

    @property
    def seed_ci(self) -> tuple[float, float]:
        """The seed-level bootstrap interval of the mean crash % (NaN for one seed)."""
        _, lo, hi = mean_ci(np.array(self.pcts))
        return lo, hi


def colour_keys(rows: list) -> dict[str, str]:
    """Each row's name -> the name its colour is of: its algorithm, or for a run beside
    the studies whose algorithm is also a study row's, the row itself (never one colour
    twice in a panel)."""
    studied = {r.algorithm for r in rows if not r.beside}
    return {r.name: r.name if r.beside and r.algorithm in studied else r.algorithm for r in rows}


def _label(row) -> str:
    if row.beside:
        return f"{row.algorithm} ({row.runs[0].name}, beside)"
    return seeds_label(row.algorithm, len(row.runs))


CRASH_COLUMNS = (
    "scenarios", "policy", "algorithm", "observability", "seeds", "episodes", "crashes",
    "crash_pct", "wilson_low", "wilson_high", "seed_bootstrap_low", "seed_bootstrap_high",
)  # fmt: skip


def write_crash_csv(suites: list[tuple[str, list[Crashes]]], path: Path) -> Path:
    """``crashes.csv``: what ``crashes.png`` draws, one line per scenario set and row."""

    def value(v: float) -> str:
        return "" if math.isnan(v) else f"{v:.4f}"

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CRASH_COLUMNS)
        for heading, found in suites:
            for c in found:
                r = c.row
                w.writerow(
                    [heading, r.name, r.algorithm, r.observability, len(c.pcts), c.episodes]
                    + [c.crashes, value(c.pct), *map(value, (*c.wilson, *c.seed_ci))]
                )
    return path


def plot_crashes(suites: list[tuple[str, list[Crashes]]], path: Path) -> Path:
    """``crashes.png``: per scenario set (a row of panels) and observability (a panel),
    each learner's pooled crash % with its Wilson interval (thick) and its seed-level
    bootstrap interval (thin, under it)."""
    rows = [c.row for _, found in suites for c in found]
    keys = colour_keys(rows)
    colours = algorithm_colours(list(dict.fromkeys(keys.values())))
    grid = []
    for heading, found in suites:
        panels = []
        for obs, words in OBSERVABILITIES:
            here = [c for c in found if c.row.observability == obs]
            if not here:
                continue
            intervals = [
                Interval(
                    _label(c.row), c.pct, *c.wilson, colours[keys[c.row.name]],
                    keys[c.row.name], ROLE_MARKERS[report_role(c.row.algo)], c.seed_ci,
                )
                for c in here
            ]  # fmt: skip
            title = f"{words} ({here[0].row.env_id})"
            panels.append(IntervalPanel(title, intervals, "crash %", xlim=(0.0, None)))
        if panels:
            grid.append((heading, panels))
    title = (
        f"Crash % of each learner, pooled over its seeds: {CONFIDENCE:.0%} Wilson interval "
        f"(thick bar) and a seed-level {CONFIDENCE:.0%} percentile-bootstrap interval (thin "
        "bar below it: the seeds' crash rates resampled, the seed being the unit drawn; none "
        "for one seed). Marker: circle guided SAC, square another privileged row, diamond no "
        "privileged state"
    )
    return plot_intervals(grid or [("no finished runs yet", [])], path, title=title, width=6.4)


def plot_driving_curves(rows: list, path: Path) -> Path:
    """``curves.png``: one panel per observability (partial left; a further panel for
    every :data:`MAX_LINES` rows beyond the first), each row's deterministic evaluation
    return against training episodes: the IQM over its finished runs with a 95 %
    percentile-bootstrap band (each run interpolated onto 50 points up to the shortest's
    last episode). One colour per algorithm, as in every figure."""
    from guidedrl.experiments.runs import read_run

    keys = colour_keys(rows)
    colours = algorithm_colours(list(dict.fromkeys(keys.values())))
    panels = []
    for obs, words in OBSERVABILITIES:
        done = [row for row in rows if row.observability == obs and row.runs]
        for i in range(0, len(done), MAX_LINES):
            part = f" ({i // MAX_LINES + 1})" if len(done) > MAX_LINES else ""
            panel = Panel(f"{done[0].env_id} — {words}{part}", xlabel="training episodes")
            for row in done[i : i + MAX_LINES]:
                runs = [read_run(r).progress for r in row.runs]
                last = min(float(np.nanmax(q["episodes"])) for q in runs)
                grid = np.linspace(0.0, last, 50)
                ret = np.stack(
                    [np.interp(grid, q["episodes"], q["eval_return_mean"]) for q in runs]
                )
                centre, low, high = iqm_band(ret)
                key = keys[row.name]
                style = ROLE_STYLES[report_role(row.algo)]
                label = seeds_label(row.label if row.beside else row.algorithm, len(row.runs))
                panel.curves.append(
                    Curve(label, grid, ret, colours[key], style, centre, low, high, key)
                )
            panels.append(panel)
    title = (
        "Evaluation return during training: IQM over seeds, 95% percentile-bootstrap band "
        "(none for one seed); solid: guided SAC; dash-dot: other privileged rows; dashed: "
        "no privileged state"
    )
    return plot_panels([panels or [Panel("no finished runs yet")]], path, title=title)

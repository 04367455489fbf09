"""The report's figures, each panel at most :data:`MAX_LINES` curves, one colour per
algorithm in every figure (:func:`~guidedrl.experiments.plots.algorithm_colours`) and a
line style per role (:data:`ROLE_STYLES`: guided SAC solid, another privileged row
dash-dot, a baseline dashed):

- ``headline.png``: per task, the default guided SAC (the row named ``guided-sac``), the
  best other privileged row and the three strongest non-privileged rows by final-return
  IQM: the IQM over seeds of the evaluation return against steps with its 95 %
  percentile-bootstrap band;
- ``aggregate.png`` (and ``aggregate.csv``): :mod:`.aggregate`'s normalised final-return
  IQM per task and over tasks, and the probability of improvement of each privileged
  row over each non-privileged one (:mod:`.normalisation` says how returns are
  normalised; the random policy's returns are cached in ``random_returns.json``);
- ``ablations/<row>.png``: every row other than sac, td3 and guided-sac beside its base
  rows (:func:`base_rows`), one panel per task;
- ``curves.png``: every row of every task, only when no panel would hold more than
  :data:`MAX_LINES` rows or one algorithm twice;
- ``figures.md``: what each shows, the rows chosen and the normalisation.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from guidedrl.config.algorithms import BASELINE_ALGOS, GUIDED_ALGO, SAME_TEMPERATURE_ALGOS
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
from guidedrl.experiments.report.aggregate import Setting, settings, task_label
from guidedrl.experiments.report.aggregate import write_aggregate_csv as _write_csv
from guidedrl.experiments.report.cells import Cell, task_key
from guidedrl.experiments.report.normalisation import (
    RANDOM_EPISODES,
    RANDOM_FILE,
    group_key,
    normalisers,
    random_returns,
)
from guidedrl.experiments.report.statistics import CONFIDENCE, N_BAND_RESAMPLES, iqm_band

MAX_LINES = 6
ROLE_STYLES = {"guided": "-", "privileged": "-.", "baseline": "--"}
ROLE_MARKERS = {"guided": "o", "privileged": "s", "baseline": "D"}
MAIN_ROWS = (*BASELINE_ALGOS, GUIDED_ALGO)  # the rows that get no ablation figure
STRONGEST = 3  # non-privileged rows in a headline panel
BAND_ALPHA = 0.12
COLUMNS = 3
OBS_WORDS = {"partial": "partially observable", "full": "fully observable", "custom": "custom"}
BAND = (
    f"IQM over seeds, {CONFIDENCE:.0%} percentile-bootstrap band ({N_BAND_RESAMPLES:,} "
    "resamples of the seeds)"
)
STYLE_NOTE = "solid: guided SAC; dash-dot: other privileged rows; dashed: no privileged state"


def groups(cells: list[Cell]) -> dict[tuple, list[Cell]]:
    """The cells by task, observability, version and budget, in the report's order."""
    out: dict[tuple, list[Cell]] = {}
    for c in cells:
        out.setdefault(group_key(c), []).append(c)
    return out


def panel_title(key: tuple) -> str:
    _, obs, _, budget = key
    return f"{task_label(key)} — {OBS_WORDS.get(obs, obs)}, {budget:,} steps"


def curve(c: Cell, colours: dict, note: str = "", linewidth: float = 1.5) -> Curve:
    """The cell's IQM curve over seeds with its bootstrap band (each run interpolated
    onto the first run's evaluation steps)."""
    steps = c.runs[0].steps
    returns = np.stack([np.interp(steps, r.steps, r.returns) for r in c.runs])
    centre, low, high = iqm_band(returns)
    label = seeds_label(c.algorithm + (f" — {note}" if note else ""), len(c.runs))
    return Curve(
        label, steps, returns, colours[c.algorithm], ROLE_STYLES[c.role],
        centre=centre, low=low, high=high, gid=c.algorithm, linewidth=linewidth,
    )  # fmt: skip


def _final(c: Cell) -> float:
    return c.iqm_ci()[0]


def headline_rows(group: list[Cell]) -> list[tuple[Cell, str]]:
    """(cell, why) of a headline panel: the default guided SAC, the best other
    privileged row and the :data:`STRONGEST` non-privileged rows, by final-return IQM;
    empty for a task without a privileged row."""
    privileged = [c for c in group if c.role != "baseline"]
    if not privileged:
        return []
    out = [(c, "default guided SAC") for c in group if c.algorithm == GUIDED_ALGO]
    others = [c for c in privileged if c.algorithm != GUIDED_ALGO]
    if others:
        out.append((max(others, key=_final), "best other privileged row"))
    plain = sorted((c for c in group if c.role == "baseline"), key=_final, reverse=True)
    return out + [(c, "") for c in plain[:STRONGEST]]


def base_rows(x: Cell, group: list[Cell]) -> list[tuple[Cell, str]]:
    """(cell, why) of the rows an ablation row ``x`` stands beside, in this order and
    each once: its algorithm's default row (the row named after its ``algo``), sac, the
    best other non-privileged row of its history and the best other sac row of its
    temperature (:func:`~guidedrl.experiments.report.cells.temperature`), by final-return
    IQM ("other": not one already there)."""
    by_name = {c.algorithm: c for c in group}
    out: list[tuple[Cell, str]] = []

    def add(c: Cell | None, why: str) -> None:
        if c is not None and c is not x and all(c is not o for o, _ in out):
            out.append((c, why))

    def best(rows: list[Cell]) -> Cell | None:
        rows = [c for c in rows if c is not x and all(c is not o for o, _ in out)]
        return max(rows, key=_final) if rows else None

    add(by_name.get(x.algo), f"default {x.algo}")
    add(by_name.get(BASELINE_ALGOS[0]), "")
    same_history = [c for c in group if c.role == "baseline" and c.history == x.history]
    add(best(same_history), f"best other non-privileged at H = {x.history}")
    same_temperature = [
        c for c in group if c.algo in SAME_TEMPERATURE_ALGOS and c.temperature == x.temperature
    ]
    add(best(same_temperature), "best other sac at its temperature")
    return out[: MAX_LINES - 1]


CUT = 100_000
"""The budget of the committed 100k study (results/pomdp): marked on longer curves, so
that a reader sees where its ranking was read (issue 41)."""


def cut_marks(cells: list[Cell]) -> tuple[tuple[float, str], ...]:
    """The 100k cut on a panel of guidedrl's own -v4 MuJoCo tasks (those of the 100k
    study) whose runs go beyond it; none otherwise (a user's own task had no such study)."""
    from guidedrl.envs.layouts import LAYOUTS

    own = [c for c in cells if c.task in LAYOUTS and c.version == "v4"]
    return ((CUT, "100k"),) if any(c.budget > CUT for c in own) else ()


def _grid(panels: list, columns: int = COLUMNS) -> list[list]:
    return [panels[i : i + columns] for i in range(0, len(panels), columns)]


def plot_headline(cells: list[Cell], colours: dict, path: Path) -> tuple[Path | None, list]:
    """``headline.png`` and, per panel, its title and rows (for the captions)."""
    panels, chosen = [], []
    for key, group in groups(cells).items():
        rows = headline_rows(group)
        if not rows:
            continue
        panel = Panel(panel_title(key), legend="below", band_alpha=BAND_ALPHA)
        panel.curves = [curve(c, colours, why) for c, why in rows]
        panel.marks = cut_marks([c for c, _ in rows])
        panels.append(panel)
        chosen.append((panel_title(key), [c.algorithm for c, _ in rows]))
    if not panels:
        return None, []
    title = (
        "Headline: guided SAC and the best privileged row against the strongest baselines. "
        f"{BAND}.\n{STYLE_NOTE}"
    )
    return plot_panels(_grid(panels), path, size=(5.6, 5.6), title=title), chosen


def ablation_rows(cells: list[Cell]) -> list[str]:
    names = [c.algorithm for c in cells if c.algorithm not in MAIN_ROWS]
    return list(dict.fromkeys(names))


def file_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=-]+", "_", name) + ".png"


def plot_ablations(cells: list[Cell], colours: dict, folder: Path) -> tuple[list[Path], list]:
    """``ablations/<row>.png`` for each :func:`ablation_rows` row, and its base rows."""
    paths, chosen = [], []
    by_group = groups(cells)
    for name in ablation_rows(cells):
        panels, bases = [], set()
        for key, group in by_group.items():
            x = next((c for c in group if c.algorithm == name), None)
            if x is None:
                continue
            rows = [(x, ""), *base_rows(x, group)]
            bases |= {c.algorithm for c, _ in rows[1:]}
            panel = Panel(panel_title(key), legend="below", band_alpha=BAND_ALPHA)
            panel.curves = [curve(c, colours, why, 1.5 + (c is x)) for c, why in rows]
            panel.marks = cut_marks([c for c, _ in rows])
            panels.append(panel)
        title = f"{name} (thick) beside its base rows. {BAND}.\n{STYLE_NOTE}"
        path = folder / file_name(name)
        paths.append(plot_panels(_grid(panels), path, size=(5.6, 5.4), title=title))
        chosen.append((name, path.name, sorted(bases)))
    return paths, chosen


def curves_fit(cells: list[Cell]) -> bool:
    """Whether every task and observability holds at most :data:`MAX_LINES` rows, each
    algorithm once (what ``curves.png`` needs)."""
    panels: dict[tuple, list[str]] = {}
    for c in cells:
        panels.setdefault((c.task, c.observability), []).append(c.algorithm)
    return all(len(v) <= MAX_LINES and len(set(v)) == len(v) for v in panels.values())


def plot_curves(cells: list[Cell], path: Path, colours: dict | None = None) -> Path | None:
    """``curves.png``: one panel per task and observability (partial left, full right),
    every row's IQM curve with its band; None (nothing written) unless
    :func:`curves_fit`."""
    if not curves_fit(cells):
        return None
    colours = colours or algorithm_colours([c.algorithm for c in cells])
    tasks = sorted({c.task for c in cells}, key=task_key)
    observabilities = [o for o in OBS_WORDS if any(c.observability == o for c in cells)]
    grid = []
    for task in tasks:
        row = []
        for obs in observabilities:
            here = [c for c in cells if c.task == task and c.observability == obs]
            if here:  # a task run under one observability has its panel across the row
                budgets = " / ".join(f"{b:,}" for b in sorted({c.budget for c in here}))
                title = f"{task_label(group_key(here[0]))} — {OBS_WORDS[obs]}, {budgets} steps"
                curves = [curve(c, colours) for c in here]
                row.append(Panel(title, curves, band_alpha=BAND_ALPHA, marks=cut_marks(here)))
        grid.append(row)
    return plot_panels(grid, path, title=f"{BAND}. {STYLE_NOTE}")


def _interval(c_name: str, point, lo, hi, colours, role: str) -> Interval:
    return Interval(c_name, point, lo, hi, colours[c_name], c_name, ROLE_MARKERS[role])


def aggregate_panels(s: Setting, colours: dict) -> list[tuple[str, list[IntervalPanel]]]:
    """The aggregate figure's rows: over tasks (IQM, then one probability-of-improvement
    panel per privileged row), then per task."""
    roles = {c.algorithm: c.role for t in s.tasks for c in s.rows[t]}
    xlabel = "normalised final return, IQM [95% CI]"
    out = []
    if s.overall:
        rows = [
            _interval(e.algorithm, e.point, e.low, e.high, colours, roles[e.algorithm])
            for e in s.overall
        ]
        top = [IntervalPanel(f"IQM over {len(s.tasks)} tasks", rows, xlabel, reference=1.0)]
        for x in dict.fromkeys(e.algorithm for e in s.poi):
            rows = [
                _interval(e.versus, e.point, e.low, e.high, colours, "baseline")
                for e in s.poi
                if e.algorithm == x
            ]
            top.append(
                IntervalPanel(
                    f"P({x} > row), over tasks",
                    rows,
                    "probability of improvement [95% CI]",
                    reference=0.5,
                    xlim=(-0.02, 1.02),
                )
            )
        out.append((f"Over the {len(s.tasks)} tasks (rows run on every one)", top))
    per_task = []
    for t in s.tasks:
        rows = [
            _interval(e.algorithm, e.point, e.low, e.high, colours, roles[e.algorithm])
            for e in s.per_task[t]
        ]
        title = f"{task_label(t)}\n1 = {s.norms[t].what}"
        per_task.append(IntervalPanel(title, rows, xlabel, reference=1.0))
    width = max(COLUMNS, len(out[0][1]) if out else 0)
    for i, chunk in enumerate(_grid(per_task, width)):
        out.append(("Per task (every row)" if i == 0 else "", chunk))
    return out


def normalisation_text(s: Setting) -> str:
    full = [task_label(t).split(" (")[0] for t in s.tasks if s.norms[t].what.startswith("fully")]
    best = [
        f"{task_label(t).split(' (')[0]} ({s.norms[t].what.split(': ')[1]})"
        for t in s.tasks
        if not s.norms[t].what.startswith("fully")
    ]
    parts = (
        [f"the fully observable sac row's final-return IQM on {', '.join(full)}"] if full else []
    )
    if best:
        parts.append(f"the best non-privileged row's on {', '.join(best)}")
    return (
        f"Normalised final return: a uniform random policy's return ({RANDOM_EPISODES} "
        f"episodes) = 0; 1 = {'; '.join(parts)}"
    )


def plot_aggregate(found: list[Setting], colours: dict, out: Path) -> list[tuple[Setting, Path]]:
    done = []
    for s in found:
        if not s.tasks:
            continue
        name = (
            "aggregate.png"
            if len(found) == 1
            else f"aggregate-{s.observability}-{s.version}-{s.budget}.png"
        )
        title = (
            f"Aggregate, {OBS_WORDS.get(s.observability, s.observability)}, {s.budget:,} steps "
            f"(rliable's style: IQM with {CONFIDENCE:.0%} stratified-bootstrap CIs, runs "
            f"resampled within each task). Marker: circle guided SAC, square another "
            f"privileged row, diamond no privileged state.\n{normalisation_text(s)}."
        )
        done.append((s, plot_intervals(aggregate_panels(s, colours), out / name, title=title)))
    return done


def _captions(
    headline: list, aggregate: list, ablations: list, curves: Path | None, cut: bool = False
) -> list[str]:
    lines = [
        "# Figures",
        "",
        f"Curves: the interquartile mean (IQM) over seeds of the deterministic evaluation "
        f"return at each evaluation, shaded with its {CONFIDENCE:.0%} percentile-bootstrap "
        f"band ({N_BAND_RESAMPLES:,} resamples of the seeds, a seed's curve kept whole; none "
        f"for one seed). At most {MAX_LINES} curves a panel; one colour per algorithm in "
        f"every figure; {STYLE_NOTE}.",
    ]
    if cut:
        lines[-1] += (
            f" A dotted line marks {CUT:,} steps, the budget of `results/pomdp`, on every "
            "panel whose runs go beyond it: where the 100k ranking was read."
        )
    if headline:
        lines += [
            "",
            "## `headline.png`",
            "",
            "Per task: the default guided SAC (`guided-sac`), the best other privileged row "
            f"(one whose algorithm reads the privileged state), and the {STRONGEST} "
            "non-privileged rows of highest final-return IQM:",
            "",
            *(f"- {title}: {', '.join(names)}" for title, names in headline),
        ]
    for s, path in aggregate:
        lines += ["", f"## `{path.name}` (numbers: `aggregate.csv`)", "", *_aggregate_caption(s)]
    if ablations:
        lines += [
            "",
            "## `ablations/`",
            "",
            "Every row other than sac, td3 and guided-sac, one figure each, one panel per task "
            "it was run on, beside its base rows: its algorithm's default row (named after "
            "it), sac, the best other non-privileged row of the same history and the best "
            "other sac row of the same temperature (by final-return IQM; other: not one "
            "already there), each where it exists.",
            "",
            *(
                f"- `ablations/{file}`: {name} beside {', '.join(b) or '-'}"
                for name, file, b in ablations
            ),
        ]
    lines += ["", "## `curves.png`", ""]
    lines.append(
        "Every row of every task, one panel per task and observability."
        if curves
        else f"Not written: some task holds more than {MAX_LINES} rows (or one algorithm "
        "twice) in one panel; the headline and ablation figures show every row."
    )
    return lines


def _aggregate_caption(s: Setting) -> list[str]:
    lines = [
        f"{normalisation_text(s)}. Per task:",
        "",
        "| task | random policy's return | 1 = | its final-return IQM |",
        "|---|---:|---|---:|",
    ]
    for t in s.tasks:
        n = s.norms[t]
        lines.append(f"| {task_label(t)} | {n.random:.2f} | {n.what} | {n.reference:.2f} |")
    lines += [f"- {task_label(t)}: left out ({why})" for t, why in s.skipped.items()]
    lines += [
        "",
        f"The random policy: uniform actions, {RANDOM_EPISODES} episodes (seeds 0–"
        f"{RANDOM_EPISODES - 1}), cached in `{RANDOM_FILE}`. IQM: the mean of the middle 50 % "
        "of the runs' normalised final returns, pooled over tasks; its CI a stratified "
        "percentile bootstrap (each task's runs resampled on their own). Probability of "
        "improvement P(X > Y): the mean over tasks of the Mann-Whitney U of X's runs over "
        "Y's divided by n·m (a tie counts ½), for each privileged row X and non-privileged "
        "row Y; its CI resamples X's and Y's runs within each task, independently.",
    ]
    if s.left_out:
        gone = ", ".join(
            f"{n} ({k} of {len(s.tasks)} tasks)" for n, k in sorted(s.left_out.items())
        )
        lines += ["", f"Over tasks only rows run on every task; left out: {gone}."]
    return lines


def _clear(out: Path) -> None:
    """Figures an earlier report wrote here: none may outlive the numbers it showed."""
    for old in [*out.glob("headline.png"), *out.glob("aggregate*.png"), out / "curves.png"]:
        old.unlink(missing_ok=True)
    for old in (out / "ablations").glob("*.png"):
        old.unlink()


def write_figures(cells: list[Cell], out: Path) -> list[Path]:
    """Every figure of the module docstring, ``aggregate.csv``, ``figures.md`` and the
    random policy's cache (``random_returns.json``) in ``out``; returns the paths written."""
    out = Path(out)
    _clear(out)
    colours = algorithm_colours([c.algorithm for c in cells])
    ids = {group[0].runs[0].config["env"] for k, group in groups(cells).items() if k[1] != "full"}
    randoms = random_returns(ids, out / RANDOM_FILE) if ids else {}
    found = settings(cells, normalisers(cells, randoms))
    headline, chosen = plot_headline(cells, colours, out / "headline.png")
    aggregate = plot_aggregate(found, colours, out)
    ablations, bases = plot_ablations(cells, colours, out / "ablations")
    curves = plot_curves(cells, out / "curves.png", colours)
    paths = [p for p in (headline, *(p for _, p in aggregate)) if p is not None]
    if aggregate:
        paths.append(_write_csv(found, out / "aggregate.csv"))
    paths += [*ablations, *([curves] if curves else [])]
    if (out / RANDOM_FILE).is_file():
        paths.append(out / RANDOM_FILE)
    text = _captions(chosen, aggregate, bases, curves, cut=bool(cut_marks(cells)))
    (out / "figures.md").write_text("\n".join(text) + "\n")
    return [out / "figures.md", *paths]

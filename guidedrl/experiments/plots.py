"""Figures: learning curves and interval plots.

:func:`plot_panels` is the one plotter of curves: ``guidedrl plot`` (runs grouped by
algorithm and history, mean over seeds with a ± 1 std band, Spinning Up style) and the report's
figures (a curve's own centre and band: the IQM over seeds with its bootstrap CI) both
build :class:`Panel` objects for it. :func:`plot_intervals` draws rows of horizontal
intervals (:class:`IntervalPanel`), rliable's style. :func:`algorithm_colours` gives an
algorithm one colour in every figure of every report; every artist of a curve or an
interval carries its algorithm's name as its ``gid``, so a test can check that no two
algorithms share a colour in a panel."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from guidedrl.errors import GuidedRLError
from guidedrl.experiments.runs import read_run


@dataclass
class Curve:
    label: str
    steps: np.ndarray
    returns: np.ndarray  # (seeds, len(steps))
    color: object = None
    linestyle: str = "-"
    # the curve and its band as drawn (e.g. the IQM and its CI); None: mean ± 1 std
    centre: np.ndarray | None = None
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    gid: str = ""  # the algorithm the curve belongs to (default: its label)
    linewidth: float = 1.5


@dataclass
class Panel:
    title: str
    curves: list[Curve] = field(default_factory=list)
    xlabel: str = "environment steps"
    ylabel: str = "evaluation return (deterministic)"
    legend: str = "auto"  # "below": under the axes, whatever the number of curves
    band_alpha: float | None = None  # None: fainter bands in a crowded panel
    marks: tuple[tuple[float, str], ...] = ()
    """Vertical marks ``(step, label)``: a dotted grey line, not a curve (no gid)."""


# One colour per algorithm (a study's row name) in every figure of every report: these
# names keep theirs; any other name takes, in sorted order, the first colour of
# EXTRA_COLOURS that no name before it took. Names that often share a panel (a row and
# its base rows) have far-apart hues.
ALGORITHM_COLOURS = {
    "sac": "#1f77b4",
    "td3": "#8c564b",
    "guided-sac": "#d62728",
    "asym-sac": "#9467bd",
    "recurrent-sac": "#bcbd22",
    "recurrent-td3": "#c49c94",
    "sac-h4": "#ff7f0e",
    "td3-h4": "#000080",
    "sac-tuned-alpha": "#17becf",
    "sac-tuned-alpha-after-random-target-half": "#7f7f7f",
    "sac-h4-tuned-alpha": "#e377c2",
    "asym-sac-tuned-alpha": "#1b9e77",
    "guided-tgrl": "#2ca02c",
    "guided-critic-state": "#e6ab02",
    "guided-critic-history": "#66a61e",
    "guided-imitation-normalize": "#7570b3",
    "guided-alpha-after-random": "#a6761d",
    "guided-alpha-after-random-target-half": "#000000",
    "guided-no-imitation": "#f781bf",
}
EXTRA_COLOURS = (
    "#a65628", "#00ced1", "#b8860b", "#556b2f", "#8b008b", "#2f4f4f", "#ff1493",
    "#4682b4", "#d2691e", "#808000", "#dc143c", "#008080", "#9932cc", "#ff8c00",
)  # fmt: skip


def algorithm_colours(names) -> dict[str, str]:
    """A colour for each name: :data:`ALGORITHM_COLOURS`' own, then the unused
    :data:`EXTRA_COLOURS` in sorted order of the other names, then evenly spaced hues;
    never one colour for two names."""
    import colorsys

    out = {n: ALGORITHM_COLOURS[n] for n in names if n in ALGORITHM_COLOURS}
    free = [c for c in EXTRA_COLOURS if c not in ALGORITHM_COLOURS.values()]
    rest = sorted(set(names) - set(out))
    for i, name in enumerate(rest):
        if i < len(free):
            out[name] = free[i]
        else:
            k = i - len(free)
            r, g, b = colorsys.hsv_to_rgb((0.13 + 0.618 * k) % 1.0, 0.75, 0.55)
            out[name] = f"#{int(255 * r):02x}{int(255 * g):02x}{int(255 * b):02x}"
    return out


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


LEGEND_INSIDE_MAX = 4  # a panel with more curves puts its legend beside the axes
LINESTYLES = ("-", "--", ":", "-.")


def line_styles(keys: list) -> dict:
    """A distinct (colour, line style) per key, in order: the ten ``tab10`` colours solid,
    then dashed, dotted and dash-dotted (40 before a pair repeats)."""
    cmap = pyplot().get_cmap("tab10")
    return {k: (cmap(i % 10), LINESTYLES[(i // 10) % len(LINESTYLES)]) for i, k in enumerate(keys)}


def plot_panels(
    grid: list[list[Panel | None]], path: str | Path, *, size=(6.0, 4.0), title: str = ""
) -> Path:
    """Rows × columns of panels (None leaves a cell empty; a row of a single panel spans
    the figure's width); one PNG at ``path``, ``title`` above them all. A panel with more
    than :data:`LEGEND_INSIDE_MAX` curves has its legend beside the axes, not over the
    curves, unless it asks for it below."""
    plt = pyplot()

    rows, cols = len(grid), max(len(r) for r in grid)
    outside = any(
        p is not None and len(p.curves) > LEGEND_INSIDE_MAX and p.legend != "below"
        for r in grid
        for p in r
    )
    width = size[0] * cols + (3.0 if outside else 0.0)
    fig = plt.figure(figsize=(width, size[1] * rows))
    if title:
        fig.suptitle(_wrap(title, int(9.5 * width)), fontsize=11)
    spec = fig.add_gridspec(rows, cols)
    axes = []
    for i, row in enumerate(grid):
        for j, panel in enumerate(row):
            ax = fig.add_subplot(spec[i, :] if len(row) == 1 else spec[i, j])
            axes.append(ax)
            if panel is None or not panel.curves:
                if panel is not None:
                    ax.set_title(panel.title)
                ax.axis("off")
                continue
            _draw_panel(ax, panel)
    fig.tight_layout()
    if _fit_titles(fig, axes):
        fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _draw_panel(ax, panel: Panel) -> None:
    crowded = len(panel.curves) > LEGEND_INSIDE_MAX
    band = panel.band_alpha if panel.band_alpha is not None else 0.08 if crowded else 0.2
    for c in panel.curves:
        if c.centre is None:
            centre, std = c.returns.mean(0), c.returns.std(0)
            low, high = centre - std, centre + std
        else:
            centre, low, high = c.centre, c.low, c.high
        gid = c.gid or c.label
        (line,) = ax.plot(
            c.steps, centre, color=c.color, linestyle=c.linestyle, lw=c.linewidth, label=c.label
        )
        line.set_gid(gid)
        if low is not None and np.isfinite(low).any():
            ax.fill_between(c.steps, low, high, color=c.color, alpha=band, lw=0).set_gid(gid)
    ax.set_title(panel.title, fontsize=10)
    ax.set_xlabel(panel.xlabel)
    ax.set_ylabel(panel.ylabel)
    ax.grid(alpha=0.3)
    for x, label in panel.marks:
        on_x = ax.get_xaxis_transform()  # x in data, y in axes units
        ax.vlines(x, 0, 1, transform=on_x, colors="0.35", linestyles=":", lw=1.2)
        ax.text(x, 0.97, f" {label}", transform=on_x, ha="left", va="top", fontsize=7,
                color="0.35")  # fmt: skip
    if panel.legend == "below":
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1)
    elif crowded:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    else:
        ax.legend(fontsize=8)


def _wrap(text: str, chars: int) -> str:
    import textwrap

    return "\n".join(textwrap.fill(line, chars) for line in text.splitlines())


def _fit_titles(fig, axes) -> bool:
    """Wrap every title wider than its panel (a long env id would be cut off at the
    figure's edge); returns whether any was wrapped."""
    import textwrap

    renderer = fig.canvas.get_renderer()
    wrapped = False
    for ax in axes:
        title = ax.title
        text, width = title.get_text(), ax.get_window_extent(renderer).width
        extent = title.get_window_extent(renderer).width
        if not text or extent <= width:
            continue
        longest = max(len(line) for line in text.splitlines())
        chars = max(10, int(longest * width / extent) - 1)
        lines = [textwrap.fill(line, chars) for line in text.splitlines()]
        title.set_text("\n".join(lines))
        wrapped = True
    return wrapped


@dataclass
class Interval:
    """One row of an interval plot: a point estimate and its interval (a thick bar),
    optionally a second interval drawn as a thin bar just under it."""

    label: str
    point: float
    low: float
    high: float
    color: object = None
    gid: str = ""  # the algorithm (default: the label)
    marker: str = "o"
    inner: tuple[float, float] | None = None


@dataclass
class IntervalPanel:
    title: str
    rows: list[Interval] = field(default_factory=list)
    xlabel: str = ""
    reference: float | None = None  # a dotted vertical line (e.g. 0.5, or 1 = the reference)
    xlim: tuple[float, float] | None = None


def _draw_intervals(ax, panel: IntervalPanel) -> None:
    n = len(panel.rows)
    for i, row in enumerate(panel.rows):
        y, gid = n - 1 - i, row.gid or row.label
        if np.isfinite(row.low) and np.isfinite(row.high):
            ax.hlines(y, row.low, row.high, color=row.color, lw=7, alpha=0.45).set_gid(gid)
        if row.inner is not None and all(np.isfinite(row.inner)):
            ax.hlines(y - 0.3, *row.inner, color=row.color, lw=1.8).set_gid(gid)
        ax.scatter([row.point], [y], color=row.color, marker=row.marker, s=28, zorder=3).set_gid(
            gid
        )
    if panel.reference is not None:
        ax.axvline(panel.reference, color="0.45", linestyle=":", lw=1.2)
    ax.set_yticks(range(n), [r.label for r in reversed(panel.rows)], fontsize=8)
    ax.set_ylim(-0.8, n - 0.4)
    if panel.xlim is not None:
        ax.set_xlim(*panel.xlim)
    ax.set_title(panel.title, fontsize=10)
    ax.set_xlabel(panel.xlabel, fontsize=9)
    ax.grid(axis="x", alpha=0.3)


def plot_intervals(
    rows: list[tuple[str, list[IntervalPanel]]],
    path: str | Path,
    *,
    title: str = "",
    width: float = 4.8,
) -> Path:
    """Rows of interval panels, each row under its own heading (``(heading, panels)``),
    its height following its longest panel; one PNG at ``path``."""
    plt = pyplot()

    cols = max(len(panels) for _, panels in rows)
    heights = [2.2 + 0.3 * max(len(p.rows) for p in panels) for _, panels in rows]
    title = _wrap(title, int(9.5 * width * cols))
    top = 0.3 + 0.25 * len(title.splitlines()) if title else 0.3
    fig = plt.figure(figsize=(width * cols, sum(heights) + top), layout="constrained")
    if title:
        fig.suptitle(title, fontsize=11)
    ratios = [h + (top if i == 0 else 0.0) for i, h in enumerate(heights)]
    subfigs = fig.subfigures(len(rows), 1, height_ratios=ratios, squeeze=False)[:, 0]
    for sub, (heading, panels) in zip(subfigs, rows, strict=True):
        if heading:
            sub.suptitle(heading, fontsize=10, fontweight="bold")
        axes = sub.subplots(1, cols, squeeze=False)[0]
        for ax, panel in zip(axes, [*panels, *[None] * (cols - len(panels))], strict=True):
            if panel is None or not panel.rows:
                ax.axis("off")
                continue
            _draw_intervals(ax, panel)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def seeds_label(label: str, n: int) -> str:
    return f"{label} ({n} seed{'s' * (n > 1)})"


def plot_runs(run_dirs: list[str], out: str | Path) -> Path:
    """One panel per environment; per algorithm and history the mean over seeds and a
    ±1 std band."""
    groups: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for d in run_dirs:
        run = read_run(d)
        if len(run.steps) == 0:
            raise GuidedRLError(f"{run.path / 'progress.csv'} has no evaluation rows yet")
        groups[run.config["env"]][run.label].append(run)
    panels = []
    for env, by_label in sorted(groups.items()):
        budget = int(max(r.steps[-1] for runs in by_label.values() for r in runs))
        panel = Panel(f"{env}\n{budget:,} steps")
        for label, runs in sorted(by_label.items()):
            n = min(len(r.steps) for r in runs)
            returns = np.stack([r.returns[:n] for r in runs])
            panel.curves.append(Curve(seeds_label(label, len(runs)), runs[0].steps[:n], returns))
        panels.append(panel)
    return plot_panels([panels], out, size=(5.5, 4.0))

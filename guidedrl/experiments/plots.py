"""Learning curves (Spinning Up style: runs grouped by condition, mean over seeds with a
± 1 std band). :func:`plot_panels` is the one plotter: ``guidedrl plot`` and the
report's ``curves.png`` both build :class:`Panel` objects for it."""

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


@dataclass
class Panel:
    title: str
    curves: list[Curve] = field(default_factory=list)
    xlabel: str = "environment steps"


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


def plot_panels(grid: list[list[Panel | None]], path: str | Path, *, size=(6.0, 4.0)) -> Path:
    """Rows × columns of panels (None leaves a cell empty; a row of a single panel spans
    the figure's width); one PNG at ``path``. A panel with more than
    :data:`LEGEND_INSIDE_MAX` curves has its legend beside the axes, not over the curves."""
    plt = pyplot()

    rows, cols = len(grid), max(len(r) for r in grid)
    outside = any(p is not None and len(p.curves) > LEGEND_INSIDE_MAX for r in grid for p in r)
    width = size[0] * cols + (3.0 if outside else 0.0)
    fig = plt.figure(figsize=(width, size[1] * rows))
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
            crowded = len(panel.curves) > LEGEND_INSIDE_MAX
            band = 0.08 if crowded else 0.2
            for c in panel.curves:
                mean, std = c.returns.mean(0), c.returns.std(0)
                ax.plot(c.steps, mean, color=c.color, linestyle=c.linestyle, label=c.label)
                ax.fill_between(c.steps, mean - std, mean + std, color=c.color, alpha=band)
            ax.set_title(panel.title, fontsize=10)
            ax.set_xlabel(panel.xlabel)
            ax.set_ylabel("evaluation return (deterministic)")
            ax.grid(alpha=0.3)
            if crowded:
                ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
            else:
                ax.legend(fontsize=8)
    fig.tight_layout()
    if _fit_titles(fig, axes):
        fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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


def seeds_label(label: str, n: int) -> str:
    return f"{label} ({n} seed{'s' * (n > 1)})"


def plot_runs(run_dirs: list[str], out: str | Path) -> Path:
    """One panel per environment; per condition the mean over seeds and a ±1 std band."""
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

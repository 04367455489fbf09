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


@dataclass
class Panel:
    title: str
    curves: list[Curve] = field(default_factory=list)


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_panels(grid: list[list[Panel | None]], path: str | Path, *, size=(6.0, 4.0)) -> Path:
    """Rows × columns of panels (None leaves a cell empty); one PNG at ``path``."""
    plt = pyplot()

    rows, cols = len(grid), max(len(r) for r in grid)
    fig, axes = plt.subplots(rows, cols, figsize=(size[0] * cols, size[1] * rows), squeeze=False)
    for i, row in enumerate(grid):
        for j in range(cols):
            ax, panel = axes[i][j], row[j] if j < len(row) else None
            if panel is None or not panel.curves:
                if panel is not None:
                    ax.set_title(panel.title)
                ax.axis("off")
                continue
            for c in panel.curves:
                mean, std = c.returns.mean(0), c.returns.std(0)
                ax.plot(c.steps, mean, color=c.color, label=c.label)
                ax.fill_between(c.steps, mean - std, mean + std, color=c.color, alpha=0.2)
            ax.set_title(panel.title, fontsize=10)
            ax.set_xlabel("environment steps")
            ax.set_ylabel("evaluation return (deterministic)")
            ax.grid(alpha=0.3)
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
    for ax in axes.flat:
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

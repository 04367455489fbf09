"""The one plotter: every title fits its figure, whatever the length of the env id; a
panel of many curves keeps them readable."""

import numpy as np
import pytest

from guidedrl.experiments import plots
from guidedrl.experiments.plots import LEGEND_INSIDE_MAX, Curve, Panel, line_styles, plot_panels


def test_long_titles_are_wrapped_not_cut_off(tmp_path, monkeypatch):
    figures = []
    plt = plots.pyplot()
    monkeypatch.setattr(plt, "close", figures.append)  # keep the figure to measure it
    steps = np.arange(5) * 1000
    curve = Curve("sac H=4 (1 seed)", steps, np.ones((1, 5)))
    titles = [  # wider than a 5.5-inch panel at 10 pt
        "guidedrl/POMDP-InvertedDoublePendulum-v4 (v4/v5) — partially observable — 1,000,000 steps",
        "InvertedDoublePendulum (v4/v5) — partially observable\n"
        "100,000 / 1,000,000 steps, 3–10 seeds, mean ± std over seeds",
    ]
    for size in ((5.5, 4.0), (6.0, 4.0)):
        plot_panels([[Panel(t, [curve]) for t in titles]], tmp_path / "c.png", size=size)
    for fig in figures:
        renderer = fig.canvas.get_renderer()
        box = fig.bbox
        for ax in fig.axes:
            ext = ax.title.get_window_extent(renderer)
            assert box.x0 <= ext.x0 and ext.x1 <= box.x1, ax.title.get_text()
            assert ext.width <= ax.get_window_extent(renderer).width
    assert "InvertedDoublePendulum" in figures[0].axes[0].title.get_text().replace("\n", "")


def test_every_algorithm_gets_its_own_colour_and_line_style():
    styles = line_styles([f"algo{i}" for i in range(25)])
    assert len(set(styles.values())) == 25  # tab10 repeats after 10; the line style does not
    assert styles["algo0"][1] == "-" and styles["algo10"][1] == "--"
    assert styles["algo0"][0] == styles["algo10"][0]


def test_a_crowded_legend_goes_beside_the_curves_and_a_lone_panel_spans_the_row(
    tmp_path, monkeypatch
):
    figures = []
    plt = plots.pyplot()
    monkeypatch.setattr(plt, "close", figures.append)
    steps = np.arange(5) * 1000
    many = [Curve(f"algorithm-{i} (5 seeds)", steps, np.full((2, 5), i)) for i in range(10)]
    few = many[:LEGEND_INSIDE_MAX]
    grid = [
        [Panel("HalfCheetah — partially observable", many)],  # no fully observable runs
        [Panel("Hopper — partially observable", few), Panel("Hopper — fully", few)],
    ]
    plot_panels(grid, tmp_path / "c.png")
    (fig,) = figures
    renderer = fig.canvas.get_renderer()
    crowded, left, right = fig.axes
    box = crowded.get_window_extent(renderer)
    legend = crowded.get_legend().get_window_extent(renderer)
    assert legend.x0 >= box.x1 and legend.x1 <= fig.bbox.x1  # beside the axes, in the figure
    for ax in (left, right):
        inner = ax.get_legend().get_window_extent(renderer)
        outer = ax.get_window_extent(renderer)
        assert outer.x0 <= inner.x0 and inner.x1 <= outer.x1
    # the lone panel spans both columns: wider than the two of the next row side by side
    assert (
        box.width > right.get_window_extent(renderer).x1 - left.get_window_extent(renderer).x0 - 1
    )
    assert box.x0 == pytest.approx(left.get_window_extent(renderer).x0, abs=40)

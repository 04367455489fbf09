"""The one plotter: every title fits its figure, whatever the length of the env id."""

import numpy as np

from guidedrl.experiments import plots
from guidedrl.experiments.plots import Curve, Panel, plot_panels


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

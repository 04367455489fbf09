"""The report's figures and their statistics: hand-computed IQM, bootstrap intervals and
probabilities of improvement; figures built from hand-written run folders, every panel
at most 6 lines and no colour for two algorithms in one panel; the driving crash figure."""

import csv
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from matplotlib.colors import to_hex

from guidedrl.experiments import plots
from guidedrl.experiments.report import make_report
from guidedrl.experiments.report.statistics import (
    improvement_share,
    iqm,
    iqm_band,
    iqm_ci,
    mean_ci,
    probability_of_improvement,
    wilson,
)

# --- statistics, by hand --------------------------------------------------------------


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm(np.array([0.0, 1.0, 2.0, 100.0])) == pytest.approx(1.5)  # 1 and 2
    assert iqm(np.array([3.0, 1.0, 2.0])) == pytest.approx(2.0)  # 3 runs: none cut
    # stratified: the IQM of the pooled runs; its interval holds the point
    point, lo, hi = iqm_ci([np.array([0.5, 0.6, 0.7]), np.array([1.5, 2.0, 2.5])])
    assert point == pytest.approx(1.2)  # 0.6, 0.7, 1.5, 2.0 of the six
    assert lo < point < hi and 0.5 <= lo and hi <= 2.5


def test_probability_of_improvement_is_mann_whitney_over_n_m_with_ties_one_half():
    from scipy.stats import mannwhitneyu

    # 1 vs 2, 2: 0, 0; 2 vs 2, 2: 1/2, 1/2; 3 vs 2, 2: 1, 1 -> 3 / 6
    assert improvement_share([1.0, 2.0, 3.0], [2.0, 2.0]) == pytest.approx(0.5)
    # 3 vs 1, 2, 3: 1 + 1 + 1/2; 4 vs 1, 2, 3: 3 -> 5.5 / 6
    assert improvement_share([3.0, 4.0], [1.0, 2.0, 3.0]) == pytest.approx(5.5 / 6)
    u = mannwhitneyu([3.0, 4.0], [1.0, 2.0, 3.0]).statistic
    assert improvement_share([3.0, 4.0], [1.0, 2.0, 3.0]) == pytest.approx(u / 6)
    # over tasks: the mean of the tasks' shares
    xs = [np.array([1.0, 2.0, 3.0]), np.array([3.0, 4.0])]
    ys = [np.array([2.0, 2.0]), np.array([1.0, 2.0, 3.0])]
    point, lo, hi = probability_of_improvement(xs, ys)
    assert point == pytest.approx((0.5 + 5.5 / 6) / 2)
    assert 0 <= lo <= point <= hi <= 1
    assert probability_of_improvement(xs, ys) == (point, lo, hi)  # fixed resampling seed
    # X always above Y: 1 with a zero-width interval; one run of Y: no interval
    assert probability_of_improvement([np.array([5.0, 6.0])], [np.array([1.0, 2.0])]) == (
        1.0,
        1.0,
        1.0,
    )
    assert np.isnan(probability_of_improvement([np.array([5.0, 6.0])], [np.array([1.0])])[1])


def test_bootstrap_intervals_hold_their_point_estimates():
    point, lo, hi = mean_ci(np.array([1.0, 2.0, 3.0]))
    assert point == 2.0 and 1.0 <= lo < 2.0 < hi <= 3.0
    assert np.isnan(mean_ci(np.array([4.0]))[1])
    returns = np.array([[0.0, 1.0, 5.0], [2.0, 3.0, 5.0], [4.0, 8.0, 5.0], [6.0, 9.0, 5.0]])
    centre, low, high = iqm_band(returns)
    assert centre == pytest.approx([3.0, 5.5, 5.0])  # the middle two seeds at each step
    assert np.all(low <= centre) and np.all(centre <= high)
    assert low[2] == high[2] == 5.0  # equal seeds: a zero-width band
    assert np.isnan(iqm_band(returns[:1])[1]).all()


# --- figures from hand-written runs ---------------------------------------------------

# final returns (the last of three evaluations) of three seeds per row; IQM = the mean
HOPPER = {
    "sac": ("sac", 0, {}, [4, 5, 6]),
    "td3": ("td3", 0, {}, [1, 2, 3]),
    "sac-h4": ("sac", 4, {}, [6, 7, 8]),
    "sac-tuned-alpha": ("sac", 0, {"tune_alpha": True}, [2, 3, 4]),
    "recurrent-sac": ("recurrent-sac", 0, {}, [3, 4, 5]),
    "asym-sac": ("asym-sac", 4, {}, [8, 9, 10]),
    "guided-sac": ("guided-sac", 4, {}, [5, 6, 7]),
    "guided-tgrl": ("guided-sac", 4, {}, [9, 10, 11]),
    "guided-critic-state": ("guided-sac", 4, {}, [7, 8, 9]),
}
SWIMMER = {
    "sac": ("sac", 0, {}, [1, 2, 3]),
    "td3": ("td3", 0, {}, [0, 1, 2]),
    "guided-sac": ("guided-sac", 4, {}, [3, 4, 5]),
}


def write_run(run_dir: Path, env: str, algo: str, seed: int, history: int, sac: dict, final):
    run_dir.mkdir(parents=True)
    cfg = {"algo": algo, "env": env, "steps": 300, "seed": seed, "history": history}
    if sac:
        cfg["sac"] = sac
    (run_dir / "config.json").write_text(json.dumps(cfg))
    with open(run_dir / "progress.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "episodes", "eval_return_mean"])
        for i, r in enumerate((final / 3, final / 2, final)):
            w.writerow([100 * (i + 1), i, repr(float(r))])


def write_study(out: Path, rows: dict, cell: str, env: str) -> None:
    for name, (algo, history, sac, finals) in rows.items():
        for seed, final in enumerate(finals):
            write_run(out / cell / name / f"seed{seed}", env, algo, seed, history, sac, final)


@pytest.fixture
def study(tmp_path):
    out = tmp_path / "study"
    write_study(out, HOPPER, "Hopper-partial", "guidedrl/POMDP-Hopper-v4")
    write_study(out, SWIMMER, "Swimmer-partial", "guidedrl/POMDP-Swimmer-v4")
    write_study(out, {"sac": ("sac", 0, {}, [10, 10, 10])}, "Hopper-full", "Hopper-v4")
    report = tmp_path / "report"
    report.mkdir()
    randoms = {  # hand-set random returns: no rollout
        "guidedrl/POMDP-Hopper-v4": {"mean": 0.0, "returns": [0.0]},
        "guidedrl/POMDP-Swimmer-v4": {"mean": 0.0, "returns": [0.0]},
    }
    (report / "random_returns.json").write_text(json.dumps({"returns": randoms}))
    return out, report


@pytest.fixture
def kept(monkeypatch):
    """Every figure the code closes, kept open to be read."""
    figures = []
    plt = plots.pyplot()
    monkeypatch.setattr(plt, "close", figures.append)
    monkeypatch.setitem(plt.rcParams, "figure.max_open_warning", 0)
    yield figures
    monkeypatch.undo()
    plt.close("all")


def _colour(artist) -> str:
    if hasattr(artist, "get_color") and not hasattr(artist, "get_facecolor"):
        return to_hex(artist.get_color(), keep_alpha=False)
    colours = [*artist.get_facecolor(), *artist.get_edgecolor()]
    return to_hex(colours[0], keep_alpha=False)


def check_panels(figures) -> dict[str, str]:
    """Every panel: at most 6 lines, no colour for two algorithms; and every algorithm
    one colour across all the figures. Returns algorithm -> colour."""
    every: dict[str, set[str]] = {}
    panels = 0
    for fig in figures:
        for ax in fig.axes:
            assert len(ax.lines) <= 6, (fig.get_suptitle(), ax.get_title())
            owners: dict[str, set[str]] = {}
            for artist in [*ax.lines, *ax.collections]:
                if artist.get_gid():
                    owners.setdefault(_colour(artist), set()).add(artist.get_gid())
                    every.setdefault(artist.get_gid(), set()).add(_colour(artist))
            shared = {c: g for c, g in owners.items() if len(g) > 1}
            assert not shared, (ax.get_title(), shared)
            panels += bool(owners)
    assert panels
    assert all(len(c) == 1 for c in every.values()), every
    return {gid: c.pop() for gid, c in every.items()}


def test_figures_from_hand_written_runs(study, kept):
    out, report = study
    paths = make_report([out], report)
    names = [p.relative_to(report).as_posix() for p in paths]
    assert names[:5] == ["table.md", "table.csv", "figures.md", "headline.png", "aggregate.png"]
    assert "curves.png" not in names  # Hopper has 9 rows: more than 6 in a panel
    assert {n for n in names if n.startswith("ablations/")} == {
        f"ablations/{n}.png"
        for n in HOPPER
        if n not in ("sac", "td3", "guided-sac")  # the thesis rows have the headline
    }
    colours = check_panels(kept)
    assert colours["sac"] == to_hex(plots.ALGORITHM_COLOURS["sac"])

    headline = next(f for f in kept if f.get_suptitle().startswith("Headline"))
    hopper = next(ax for ax in headline.axes if ax.get_title().startswith("Hopper"))
    shown = [(line.get_gid(), line.get_linestyle()) for line in hopper.lines]
    assert shown == [  # guided SAC, the best other privileged row, the 3 best baselines
        ("guided-sac", "-"),
        ("guided-tgrl", "-"),
        ("sac-h4", "--"),
        ("sac", "--"),
        ("recurrent-sac", "--"),
    ]
    final_iqm = hopper.lines[0].get_ydata()[-1]
    assert final_iqm == pytest.approx(6.0)  # IQM of 5, 6, 7

    ablation = next(f for f in kept if f.get_suptitle().startswith("guided-critic-state"))
    (panel,) = [ax for ax in ablation.axes if ax.lines]
    assert [line.get_gid() for line in panel.lines] == [
        "guided-critic-state",  # beside its default row, sac, H = 4 and its temperature
        "guided-sac",
        "sac",
        "sac-h4",
        "sac-tuned-alpha",
    ]
    asym = next(f for f in kept if f.get_suptitle().startswith("asym-sac"))
    assert next(ax for ax in asym.axes if ax.lines).lines[0].get_linestyle() == "-."

    figures_md = (report / "figures.md").read_text()
    assert "1 = the fully observable sac row's final-return IQM on Hopper" in figures_md
    assert "the best non-privileged row's on Swimmer (sac)" in figures_md
    assert "`figures.md`" in (report / "table.md").read_text()


def test_aggregate_numbers_are_the_hand_computed_ones(study, kept):
    out, report = study
    make_report([out], report)
    with open(report / "aggregate.csv", newline="") as f:
        rows = list(csv.DictReader(f))

    def find(scope, statistic, algorithm, versus=""):
        (row,) = [
            r
            for r in rows
            if (r["scope"], r["algorithm"], r["versus"]) == (scope, algorithm, versus)
            and r["statistic"].startswith(statistic)
        ]
        return float(row["point"]), float(row["ci_low"]), float(row["ci_high"])

    # Hopper: 1 = the fully observable sac's IQM, 10; random 0
    assert find("Hopper (v4)", "iqm", "guided-tgrl")[0] == pytest.approx(1.0)
    # Swimmer: no fully observable row, 1 = the best non-privileged row's IQM (sac: 2)
    assert find("Swimmer (v4)", "iqm", "guided-sac")[0] == pytest.approx(2.0)
    # over both tasks, guided-sac's normalised finals 0.5 0.6 0.7 1.5 2 2.5: IQM 1.2
    point, lo, hi = find("all 2 tasks", "iqm", "guided-sac")
    assert point == pytest.approx(1.2) and lo <= point <= hi
    # P(guided-sac > sac): Hopper 5 6 7 vs 4 5 6 = 7/9, Swimmer 3 4 5 vs 1 2 3 = 8.5/9
    point, lo, hi = find("all 2 tasks", "probability", "guided-sac", "sac")
    assert point == pytest.approx((7 + 8.5) / 18) and lo <= point <= hi
    assert find("Hopper (v4)", "probability", "asym-sac", "td3")[0] == 1.0
    # rows of one task only are not pooled over tasks
    assert not [r for r in rows if r["scope"] == "all 2 tasks" and r["algorithm"] == "asym-sac"]
    assert "asym-sac (1 of 2 tasks)" in (report / "figures.md").read_text()


def test_a_small_report_keeps_curves_png_and_a_rerun_leaves_no_stale_figure(study, kept):
    out, report = study
    make_report([out], report)
    assert (report / "ablations" / "asym-sac.png").is_file()
    small = out.parent / "small"
    write_study(small, SWIMMER, "Swimmer-partial", "guidedrl/POMDP-Swimmer-v4")
    paths = make_report([small], report)  # the same folder: the Hopper figures go
    assert not (report / "ablations" / "asym-sac.png").exists()
    assert report / "curves.png" in paths  # 3 rows a panel: every row in one figure
    check_panels(kept)
    json.loads((report / "random_returns.json").read_text())  # the cache kept


def test_the_random_policy_is_rolled_out_once_per_id_with_fixed_seeds(tmp_path):
    from guidedrl.experiments.report.normalisation import random_policy_returns, random_returns

    first = random_policy_returns.__wrapped__("guidedrl/POMDP-Hopper-v4", 2)
    assert first == random_policy_returns.__wrapped__("guidedrl/POMDP-Hopper-v4", 2)
    assert len(first) == 2 and first[0] != first[1]
    path = tmp_path / "random_returns.json"
    got = random_returns(["Pendulum-v1", "nowhere/Missing-v0"], path)
    assert isinstance(got["Pendulum-v1"], float) and got["Pendulum-v1"] < 0
    assert "nowhere/Missing-v0" in got["nowhere/Missing-v0"]  # why: one line
    saved = json.loads(path.read_text())["returns"]
    assert list(saved) == ["Pendulum-v1"] and len(saved["Pendulum-v1"]["returns"]) == 10


def test_the_panel_check_sees_a_shared_colour_and_a_seventh_line(tmp_path, kept):
    steps = np.arange(3.0)
    same = [plots.Curve(n, steps, np.ones((2, 3)), "#1f77b4", gid=n) for n in ("a", "b")]
    plots.plot_panels([[plots.Panel("two algorithms, one colour", same)]], tmp_path / "a.png")
    with pytest.raises(AssertionError, match="two algorithms, one colour"):
        check_panels(kept)
    kept.clear()
    many = [plots.Curve(f"c{i}", steps, np.ones((2, 3)), f"C{i}", gid=f"c{i}") for i in range(7)]
    plots.plot_panels([[plots.Panel("seven", many)]], tmp_path / "b.png")
    with pytest.raises(AssertionError, match="seven"):
        check_panels(kept)


def test_colours_are_fixed_by_name_and_never_shared():
    names = ["sac", "zeta", "alpha", *plots.ALGORITHM_COLOURS, *(f"x{i}" for i in range(40))]
    colours = plots.algorithm_colours(names)
    assert len(set(colours.values())) == len(set(names))
    assert colours["sac"] == plots.ALGORITHM_COLOURS["sac"]
    assert plots.algorithm_colours(["zeta", "alpha"]) == {
        "alpha": plots.EXTRA_COLOURS[0],
        "zeta": plots.EXTRA_COLOURS[1],
    }


# --- the driving crash figure ---------------------------------------------------------


def test_driving_crash_figure_and_its_numbers(tmp_path, kept):
    from guidedrl.experiments.report.driving import Row
    from guidedrl.experiments.report.driving_figures import (
        Crashes,
        plot_crashes,
        write_crash_csv,
    )

    def row(name, algo, obs, seeds, beside=False):
        runs = []
        for s in range(seeds):
            run = tmp_path / ("beside" if beside else "study") / name / obs / f"seed{s}"
            run.mkdir(parents=True)
            (run / "config.json").write_text(json.dumps({"algo": algo}))
            runs.append(run)
        env = f"guidedrl/PedestrianCrossing-{'PO-' if obs == 'partial' else ''}v2"
        return Row(f"{name}-{obs}", obs, env, runs, algorithm=name, beside=beside)

    rows = [
        row("sac", "sac", "partial", 3),
        row("guided-sac", "guided-sac", "partial", 3),
        row("sac", "sac", "full", 3),
        row("sac", "sac", "partial", 1, beside=True),  # the same name beside: its own colour
    ]
    test = [Crashes(r, "summary", [1.0, 2.0, 0.0][: len(r.runs)], 1000) for r in rows]
    course = [Crashes(r, "collision-course", [5.0] * len(r.runs), 100) for r in rows]
    suites = [("test scenarios", test), ("collision course", course)]
    plot_crashes(suites, tmp_path / "crashes.png")
    check_panels(kept)
    (fig,) = kept
    assert len([ax for ax in fig.axes if ax.collections]) == 4  # 2 sets x 2 observabilities

    write_crash_csv(suites, tmp_path / "crashes.csv")
    with open(tmp_path / "crashes.csv", newline="") as f:
        first = next(csv.DictReader(f))
    assert (first["crashes"], first["episodes"], first["crash_pct"]) == ("30", "3000", "1.0000")
    lo, hi = wilson(30, 3000)
    assert (float(first["wilson_low"]), float(first["wilson_high"])) == pytest.approx(
        (lo, hi), abs=1e-4
    )
    assert 0.0 <= float(first["seed_bootstrap_low"]) < 1.0 < float(first["seed_bootstrap_high"])


def test_curves_beyond_100k_mark_the_100k_cut_and_no_curve_more(tmp_path, kept):
    """Issue 41: a panel whose runs go beyond 100,000 steps marks where the 100k study's
    ranking was read — a dotted line that is no curve (no gid: no colour, no line of the
    panel's six) — and a panel of 100k runs marks nothing."""
    from types import SimpleNamespace

    from guidedrl.experiments.report.figures import cut_marks

    def cell(budget, task="HalfCheetah", version="v4"):
        return SimpleNamespace(budget=budget, task=task, version=version)

    assert cut_marks([cell(1_000_000), cell(100_000)]) == ((100_000, "100k"),)
    assert cut_marks([cell(100_000)]) == ()
    assert cut_marks([cell(1_000_000, task="mymod:acme/Arm-v0", version="")]) == ()  # no 100k study
    steps = np.array([0.0, 5e5, 1e6])
    curve = plots.Curve("sac", steps, np.ones((2, 3)), "#1f77b4", gid="sac")
    panel = plots.Panel("to 1M", [curve], marks=((100_000, "100k"),))
    plots.plot_panels([[panel]], tmp_path / "cut.png")
    check_panels(kept)
    ax = next(ax for fig in kept for ax in fig.axes if ax.get_title() == "to 1M")
    assert [line.get_gid() for line in ax.lines] == ["sac"]
    marks = [c for c in ax.collections if c.get_gid() is None and c.get_linestyle()[0][1]]
    assert len(marks) == 1 and marks[0].get_segments()[0][0][0] == 100_000
    assert any(t.get_text().strip() == "100k" for t in ax.texts)


class _Endless(gym.Env):
    """An environment without a time limit whose episodes never end."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        return np.zeros(1, np.float32), 1.0, False, False, {}


def test_a_random_episode_that_never_ends_is_a_reason_not_a_hang(tmp_path, monkeypatch):
    from guidedrl.experiments.report import normalisation
    from guidedrl.experiments.runner import _random_return

    gym.register("guidedrl-test/Endless-v0", entry_point=_Endless)
    monkeypatch.setattr(normalisation, "RANDOM_EPISODE_LIMIT", 50)
    got = normalisation.random_returns(["guidedrl-test/Endless-v0"], tmp_path / "r.json")
    assert got["guidedrl-test/Endless-v0"] == (
        "a random episode on guidedrl-test/Endless-v0 did not end within 50 steps "
        "(no time limit?): no random return"
    )
    assert not (tmp_path / "r.json").exists()
    assert _random_return("guidedrl-test/Endless-v0") is None  # the study's line goes on

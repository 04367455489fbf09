"""Report of any set of run directories: ``table.md``, ``table.csv`` and ``curves.png``.

Runs are found by searching the given directories for ``config.json`` beside a
``progress.csv``, and grouped into cells by task, observability, algorithm and budget.
The algorithm's name is the study's (``<task>-<observability>/<algorithm>/seed<k>``
layout), or ``<algo> H=<history>`` for a run directory laid out otherwise. A run counts
once its last evaluation is at its budget; incomplete runs are listed and left out.

Per cell (spec guided-sac.md, "Evaluation protocol"):

- *maximum average return*: the best evaluation mean of each run, then mean ± std over
  seeds (the original work's statistic; biased upward, a max over evaluations);
- *final return*: the last evaluation's mean, mean ± std over seeds;
- *IQM*: the interquartile mean of the final returns over seeds (the mean of the middle
  50 %, ``scipy.stats.trim_mean(x, 0.25)`` as in rliable) with a 95 % percentile
  bootstrap CI, strata resampled separately (Agarwal et al. 2021); a cell is one stratum;
- *Δ*: guided SAC's gain over the best baseline (sac or td3, any flags) of the same task,
  observability and budget: (guided − best) / |best| of the maximum average return, in %.

Standard deviations are over seeds with ``ddof=0`` (population std).
The original work's reference numbers (:data:`REFERENCE`, ``-v2`` tasks, 1M steps) are
printed beside ours only for cells of our ``-v4`` tasks at a budget of exactly
1,000,000 steps; ``-v5`` returns are not comparable with them.
"""

from __future__ import annotations

import csv
import math
import re
import warnings
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from guidedrl.envs.ids import parse_id
from guidedrl.errors import GuidedRLError
from guidedrl.experiments.plots import Curve, Panel, plot_panels, pyplot, seeds_label
from guidedrl.experiments.runs import find_runs, read_run

REFERENCE_BUDGET = 1_000_000
REFERENCE_VERSION = "v4"  # ours that keeps the original -v2 observation layout
# The original work's maximum average return, mean ± std over 10 seeds at 1M steps
# (pomdp-tasks.md): baselines on the raw masked observation (H = 0), guided SAC with
# H = 4. (observability, task) -> {algo: (mean, std or None)}.
REFERENCE: dict[tuple[str, str], dict[str, tuple[float, float | None]]] = {
    ("partial", "HalfCheetah"): {
        "sac": (2508.82, 148.46),
        "td3": (3431.44, 193.51),
        "guided-sac": (3658.26, 123.59),
    },
    ("partial", "Hopper"): {
        "sac": (1444.73, 21.0),
        "td3": (1586.35, 460.0),
        "guided-sac": (1784.8, 11.45),
    },
    ("partial", "InvertedDoublePendulum"): {
        "sac": (6313.95, 3763.0),
        "td3": (9306.0, 1.16),
        "guided-sac": (9120.46, 688.6),
    },
    ("partial", "Walker2d"): {
        "sac": (2269.17, 431.78),
        "td3": (897.0, 172.52),
        "guided-sac": (2616.89, 434.68),
    },
    ("partial", "Swimmer"): {
        "sac": (32.19, 5.3),
        "td3": (34.42, 2.15),
        "guided-sac": (41.46, 1.83),
    },
    ("full", "HalfCheetah"): {"sac": (12610.32, 120.89), "td3": (10050.08, 127.51)},
    ("full", "Hopper"): {"sac": (3650.64, 3.4), "td3": (3786.79, 4.95)},
    ("full", "InvertedDoublePendulum"): {"sac": (9359.85, None), "td3": (9359.66, None)},
    ("full", "Walker2d"): {"sac": (4470.69, 78.31), "td3": (5857.5, 34.78)},
    ("full", "Swimmer"): {"sac": (45.95, 1.69), "td3": (55.16, 9.36)},
}
# The history each reference row was measured with.
REFERENCE_HISTORY = {"sac": 0, "td3": 0, "guided-sac": 4}
BASELINE_ALGOS = ("sac", "td3")
GUIDED_ALGO = "guided-sac"
CONFIDENCE = 0.95
N_RESAMPLES = 10_000
TASK_ORDER = ("HalfCheetah", "Hopper", "InvertedDoublePendulum", "Walker2d", "Swimmer")
OBS_NAMES = {"partial": "partially observable", "full": "fully observable"}
CSV_COLUMNS = (
    "task",
    "observability",
    "version",
    "algorithm",
    "algo",
    "history",
    "budget",
    "seeds",
    "seed_list",
    "max_avg_mean",
    "max_avg_std",
    "final_mean",
    "final_std",
    "iqm_final",
    "iqm_final_ci_low",
    "iqm_final_ci_high",
    "best_baseline",
    "gain_pct",
    "reference_mean",
    "reference_std",
)


@dataclass
class Run:
    path: Path
    config: dict
    task: str
    observability: str
    version: str
    algorithm: str
    steps: np.ndarray
    returns: np.ndarray

    @property
    def budget(self) -> int:
        return int(self.config["steps"])

    @property
    def complete(self) -> bool:
        return len(self.steps) > 0 and int(self.steps[-1]) == self.budget

    @property
    def max_avg(self) -> float:
        return float(np.nanmax(self.returns))

    @property
    def final(self) -> float:
        return float(self.returns[-1])


@dataclass
class Cell:
    task: str
    observability: str
    version: str
    algorithm: str
    budget: int
    runs: list[Run] = field(default_factory=list)
    best_baseline: str = ""
    gain_pct: float = math.nan
    reference: tuple[float, float | None] | None = None

    @property
    def algo(self) -> str:
        return self.runs[0].config["algo"]

    @property
    def history(self) -> int:
        return int(self.runs[0].config.get("history") or 0)

    @property
    def seeds(self) -> list[int]:
        return sorted(int(r.config["seed"]) for r in self.runs)

    @property
    def max_avgs(self) -> np.ndarray:
        return np.array([r.max_avg for r in self.runs])

    @property
    def finals(self) -> np.ndarray:
        return np.array([r.final for r in self.runs])

    def iqm_ci(self) -> tuple[float, float, float]:
        return iqm_ci([self.finals])


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50 % (rliable's ``aggregate_iqm``)."""
    from scipy.stats import trim_mean

    return trim_mean(x, proportiontocut=0.25, axis=axis)


def iqm_ci(strata: list[np.ndarray]) -> tuple[float, float, float]:
    """IQM of the pooled scores and its 95 % stratified percentile-bootstrap CI.

    Each stratum (a task; here, usually a cell's seeds) is resampled with replacement on
    its own, as rliable does; a stratum of fewer than 2 scores gives no interval (NaN).
    """
    from scipy.stats import bootstrap

    point = float(iqm(np.concatenate(strata)))
    if min(len(s) for s in strata) < 2:
        return point, math.nan, math.nan

    def statistic(*samples, axis=-1):
        return iqm(np.concatenate(samples, axis=axis), axis=axis)

    with warnings.catch_warnings():  # equal scores: a degenerate (zero-width) interval
        warnings.simplefilter("ignore")
        res = bootstrap(
            tuple(np.asarray(s, float) for s in strata),
            statistic,
            n_resamples=N_RESAMPLES,
            confidence_level=CONFIDENCE,
            method="percentile",
            vectorized=True,
            rng=np.random.default_rng(0),
        )
    return point, float(res.confidence_interval.low), float(res.confidence_interval.high)


def _label(path: Path, run, task: str, obs: str) -> str:
    if re.fullmatch(r"seed\d+", path.name) and path.parent.parent.name == f"{task}-{obs}":
        return path.parent.name
    return run.label


def _read_run(path: Path) -> Run:
    run = read_run(path)
    task, obs, version = parse_id(run.config["env"])
    label = _label(path, run, task, obs)
    return Run(path, run.config, task, obs, version, label, run.steps, run.returns)


def _shown(path: Path) -> str:
    """``path`` relative to the working directory when under it (no machine paths in
    committed reports), else absolute."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _task_key(task: str) -> tuple:
    return (TASK_ORDER.index(task), "") if task in TASK_ORDER else (len(TASK_ORDER), task)


def _algo_order(algo: str, algorithm: str) -> tuple:
    order = ("sac", "td3", "asym-sac", "guided-sac")
    return (order.index(algo) if algo in order else len(order), algorithm)


def _algo_key(cell: Cell) -> tuple:
    return _algo_order(cell.algo, cell.algorithm)


def build_cells(runs: list[Run]) -> list[Cell]:
    """Group complete runs into cells; compute Δ and attach reference numbers."""
    groups: dict[tuple, Cell] = {}
    for r in runs:
        key = (r.task, r.observability, r.version, r.algorithm, r.budget)
        groups.setdefault(key, Cell(*key)).runs.append(r)
    cells = sorted(
        groups.values(),
        key=lambda c: (
            _task_key(c.task),
            c.observability != "partial",
            c.version,
            c.budget,
            _algo_key(c),
        ),
    )
    by_env: dict[tuple, list[Cell]] = defaultdict(list)
    for c in cells:
        by_env[(c.task, c.observability, c.version, c.budget)].append(c)
    for group in by_env.values():
        baselines = [c for c in group if c.algo in BASELINE_ALGOS]
        if not baselines:
            continue
        best = max(baselines, key=lambda c: c.max_avgs.mean())
        base = float(best.max_avgs.mean())
        for c in group:
            if c.algo == GUIDED_ALGO:
                c.best_baseline = best.algorithm
                c.gain_pct = (c.max_avgs.mean() - base) / abs(base) * 100 if base else math.nan
    for c in cells:
        ref = REFERENCE.get((c.observability, c.task), {}).get(c.algo)
        if (
            ref is not None
            and c.budget == REFERENCE_BUDGET
            and c.version == REFERENCE_VERSION
            and c.history == REFERENCE_HISTORY[c.algo]
        ):
            c.reference = ref
    return cells


def _pm(x: np.ndarray) -> str:
    return f"{x.mean():.2f} ± {x.std():.2f}"


def _csv_value(v) -> str:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return "" if v is None else str(v)


def write_csv(cells: list[Cell], path: Path) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for c in cells:
            point, lo, hi = c.iqm_ci()
            ref_mean, ref_std = c.reference if c.reference else (None, None)
            row = (
                c.task,
                c.observability,
                c.version,
                c.algorithm,
                c.algo,
                c.history,
                c.budget,
                len(c.runs),
                " ".join(map(str, c.seeds)),
                float(c.max_avgs.mean()),
                float(c.max_avgs.std()),
                float(c.finals.mean()),
                float(c.finals.std()),
                point,
                lo,
                hi,
                c.best_baseline,
                float(c.gain_pct),
                ref_mean,
                ref_std,
            )
            w.writerow([_csv_value(v) for v in row])
    return path


def write_markdown(cells: list[Cell], runs: list[Run], skipped: list[Run], path: Path) -> Path:
    budgets = sorted({c.budget for c in cells})
    lines = [
        "# Results",
        "",
        f"{len(runs)} complete runs; budget{'s' * (len(budgets) > 1)} "
        f"{', '.join(f'{b:,}' for b in budgets)} environment steps per run (printed on "
        "every row). Max. average return: the best deterministic evaluation mean of each "
        "run, then mean ± std over seeds (the original work's statistic, biased upward). "
        "Final: the last evaluation's mean, mean ± std over seeds. IQM: interquartile mean "
        f"of the final returns over seeds with a {CONFIDENCE:.0%} percentile-bootstrap CI "
        f"({N_RESAMPLES:,} resamples; a cell is one stratum). Std with ddof = 0.",
        "",
    ]
    show_ref = any(c.reference for c in cells)
    header = "| task | obs. | algorithm | budget | seeds | max. average return | final return "
    header += "| IQM final [95% CI] | Δ vs best baseline |"
    sep = "|---|---|---|---:|---:|---:|---:|---:|---:|"
    if show_ref:
        header += " original (−v2, 1M steps) |"
        sep += "---:|"
    lines += [header, sep]
    for c in cells:
        point, lo, hi = c.iqm_ci()
        ci = f"[{lo:.2f}, {hi:.2f}]" if not math.isnan(lo) else "[—]"
        gain = f"{c.gain_pct:+.1f}% vs {c.best_baseline}" if c.best_baseline else ""
        task = f"{c.task} ({c.version})" if c.version else c.task
        row = (
            f"| {task} | {c.observability} | {c.algorithm} | {c.budget:,} | {len(c.runs)} | "
            f"{_pm(c.max_avgs)} | {_pm(c.finals)} | {point:.2f} {ci} | {gain} |"
        )
        if show_ref:
            if c.reference:
                mean, std = c.reference
                row += f" {mean:.2f}" + (f" ± {std:.2f}" if std is not None else "") + " |"
            else:
                row += " |"
        lines.append(row)

    gains = [c for c in cells if c.best_baseline]
    lines += ["", "## Relative gain of guided SAC", ""]
    if gains:
        lines += [
            "Δ = (guided max. average return − best baseline's) / |best baseline's|, "
            "baselines = the sac and td3 rows of the same task, observability and budget.",
            "",
            "| task | obs. | budget | guided | max. avg. | best baseline | max. avg. | Δ |",
            "|---|---|---:|---|---:|---|---:|---:|",
        ]
        index = {(c.task, c.observability, c.version, c.budget, c.algorithm): c for c in cells}
        for c in gains:
            b = index[(c.task, c.observability, c.version, c.budget, c.best_baseline)]
            lines.append(
                f"| {c.task} | {c.observability} | {c.budget:,} | {c.algorithm} | "
                f"{c.max_avgs.mean():.2f} | {b.algorithm} | {b.max_avgs.mean():.2f} | "
                f"{c.gain_pct:+.1f}% |"
            )
    else:
        lines.append("No task has both a guided-sac and a sac/td3 cell at the same budget.")

    lines += ["", "## Reference numbers", ""]
    if show_ref:
        lines.append(
            "The column *original* is the original work's maximum average return (mean ± "
            "std over 10 seeds, 1,000,000 steps, the `-v2` tasks on mujoco-py; baselines "
            "with H = 0, guided SAC with H = 4), shown only beside our `-v4` cells of the "
            "same algorithm and history at the same 1,000,000-step budget."
        )
    else:
        lines.append(
            "The original work's numbers (1,000,000 steps, 10 seeds) are not shown: no "
            "cell here is a `-v4` run of that budget, and returns at other budgets are "
            "not comparable with them."
        )
    if any(c.version == "v5" for c in cells):
        lines.append(
            "`-v5` tasks change dynamics and rewards: their returns are not comparable "
            "with the original's (`-v2`) or with `-v4`."
        )
    if skipped:
        lines += ["", f"## Incomplete runs (left out: {len(skipped)})", ""]
        for r in skipped:
            last = int(r.steps[-1]) if len(r.steps) else 0
            lines.append(f"- `{_shown(r.path)}`: {last:,} of {r.budget:,} steps")
    path.write_text("\n".join(lines) + "\n")
    return path


def plot_curves(cells: list[Cell], path: Path) -> Path:
    """One panel per task and observability (partial left, full right): the mean over
    seeds of the evaluation return vs. environment steps, shaded ± 1 std."""
    plt = pyplot()

    tasks = sorted({c.task for c in cells}, key=_task_key)
    observabilities = [o for o in ("partial", "full") if any(c.observability == o for c in cells)]
    labels = sorted({(c.algo, c.algorithm) for c in cells}, key=lambda a: _algo_order(*a))
    colors = {lab: plt.get_cmap("tab10")(i % 10) for i, (_, lab) in enumerate(labels)}
    grid: list[list[Panel | None]] = []
    for task in tasks:
        row: list[Panel | None] = []
        for obs in observabilities:
            cell_list = [c for c in cells if c.task == task and c.observability == obs]
            if not cell_list:
                row.append(Panel(f"{task} — {OBS_NAMES[obs]}: no runs"))
                continue
            budgets = sorted({c.budget for c in cell_list})
            seeds = sorted({len(c.runs) for c in cell_list})
            seed_text = f"{seeds[0]}" if len(seeds) == 1 else f"{seeds[0]}–{seeds[-1]}"
            seed_text += " seed" if seeds == [1] else " seeds"
            versions = "/".join(sorted({c.version for c in cell_list if c.version}))
            panel = Panel(
                f"{task}{f' ({versions})' if versions else ''} — {OBS_NAMES[obs]}\n"
                f"{' / '.join(f'{b:,}' for b in budgets)} steps, {seed_text}, mean ± std"
            )
            for c in cell_list:
                steps = c.runs[0].steps
                ret = np.stack([np.interp(steps, r.steps, r.returns) for r in c.runs])
                label = c.algorithm if len(budgets) == 1 else f"{c.algorithm}, {c.budget:,}"
                label = seeds_label(label, len(c.runs))
                panel.curves.append(Curve(label, steps, ret, colors[c.algorithm]))
            row.append(panel)
        grid.append(row)
    return plot_panels(grid, path)


def make_report(dirs: list[str | Path], out_dir: str | Path) -> list[Path]:
    """Write ``table.md``, ``table.csv`` and ``curves.png`` of the runs under ``dirs``
    into ``out_dir``; returns their paths."""
    if isinstance(dirs, str | Path):
        dirs = [dirs]
    paths = find_runs(dirs)
    if not paths:
        shown = ", ".join(map(str, dirs))
        raise GuidedRLError(f"no run directories (config.json + progress.csv) under {shown}")
    runs = [_read_run(p) for p in paths]
    complete = [r for r in runs if r.complete]
    incomplete = [r for r in runs if not r.complete]
    if not complete:
        raise GuidedRLError(
            f"none of the {len(runs)} run directories has reached its budget yet; nothing to report"
        )
    cells = build_cells(complete)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        write_markdown(cells, complete, incomplete, out / "table.md"),
        write_csv(cells, out / "table.csv"),
        plot_curves(cells, out / "curves.png"),
    ]

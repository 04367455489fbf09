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
  observability and budget: (guided − best) / |best| of the maximum average return, in %;
  a baseline with fewer seeds than guided SAC's cell is not a candidate while another has
  enough (a study filling in: the best of noisy few-seed means is biased upward);
- *Δ at the same temperature*: the same gain over the best sac row (any history) whose
  entropy temperature is treated as guided SAC's is (:func:`temperature`: fixed at the
  same α, or tuned from the same α, learning rate, target and start), so that a gain is
  not a temperature effect.

Standard deviations are over seeds with ``ddof=0`` (population std).
The original work's reference numbers (:data:`REFERENCE`, ``-v2`` tasks, 1M steps) are
printed beside a cell only if it follows the original's protocol (:func:`off_protocol`):
a ``-v4`` task, exactly 1,000,000 steps, 10 seeds, the original's history (H = 0 for
the baselines, 4 for guided SAC) and every other setting at the spec's value, which is
the default. ``-v5`` returns are never comparable with them.

Where the runs came from is part of the report: :func:`collect` groups them by study
output (a directory with ``status.json``) or by the directory that holds them, and
refuses to pool into one cell runs whose configurations differ (other than by seed) or
that repeat a seed, which is what runs of different studies, or test fixtures, found
under one tree look like. Runs of several places, or of several versions of a task, are
reported with a warning.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import math
import re
import warnings
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from guidedrl.envs.ids import STUDY_OBSERVABILITIES, env_dir, parse_id
from guidedrl.errors import GuidedRLError
from guidedrl.experiments.plots import Curve, Panel, line_styles, plot_panels, seeds_label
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
# The history each reference row was measured with, and the seeds of every cell.
REFERENCE_HISTORY = {"sac": 0, "td3": 0, "guided-sac": 4}
REFERENCE_SEEDS = 10
BASELINE_ALGOS = ("sac", "td3")
GUIDED_ALGO = "guided-sac"
SAME_TEMPERATURE_ALGOS = ("sac",)
CONFIDENCE = 0.95
N_RESAMPLES = 10_000
TASK_ORDER = ("HalfCheetah", "Hopper", "InvertedDoublePendulum", "Walker2d", "Swimmer")
OBS_NAMES = {
    "partial": "partially observable",
    "full": "fully observable",
    "custom": "custom",  # an id that is not one of guidedrl's tasks (envs.ids.parse_id)
}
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
    "same_temperature_baseline",
    "same_temperature_gain_pct",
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
    same_temperature_baseline: str = ""
    same_temperature_gain_pct: float = math.nan
    reference: tuple[float, float | None] | None = None
    off_protocol: list[str] = field(default_factory=list)  # why no reference is shown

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

    @property
    def temperature(self) -> tuple:
        return temperature(self.runs[0].config)


def temperature(config: dict) -> tuple:
    """How a run's entropy temperature is set: ``("fixed", α)`` or ``("tuned", α0, α
    learning rate, target entropy, its scale, when tuning starts)``, with the defaults of
    :class:`~guidedrl.config.SACConfig` for keys an older ``config.json`` lacks; ``()``
    for an algorithm without one (TD3)."""
    from guidedrl.config import ALWAYS_TUNED, SECTIONS, SACConfig

    if "sac" not in SECTIONS.get(config.get("algo"), ()):
        return ()
    sac = {**dataclasses.asdict(SACConfig()), **config.get("sac", {})}
    if not (config["algo"] in ALWAYS_TUNED or sac["tune_alpha"]):
        return ("fixed", sac["alpha"])
    keys = ("alpha", "alpha_lr", "target_entropy", "target_entropy_scale", "tune_alpha_from")
    return ("tuned", *(sac[k] for k in keys))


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


def _study_observability(path: Path, env: str, task: str, obs: str) -> str | None:
    """The observability of a run laid out as a study's (``<cell>/<algorithm>/seed<k>``):
    the task's, or for an id of a study's ``env`` list what the study said of it (its
    cell is ``<id with / as ->-<observability>``); None for a run laid out otherwise."""
    if not re.fullmatch(r"seed\d+", path.name):
        return None
    cell = path.parent.parent.name
    if cell == f"{task}-{obs}":
        return obs
    return next((o for o in STUDY_OBSERVABILITIES if cell == f"{env_dir(env)}-{o}"), None)


def _read_run(path: Path) -> Run:
    run = read_run(path)
    task, obs, version = parse_id(run.config["env"])
    said = _study_observability(path, run.config["env"], task, obs)
    label = run.label if said is None else path.parent.name
    obs = said or obs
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
    from guidedrl.config.algorithms import report_order

    return (report_order(algo), algorithm)


def _algo_key(cell: Cell) -> tuple:
    return _algo_order(cell.algo, cell.algorithm)


def _gain(c: Cell, base: Cell) -> float:
    """(c − base) / |base| of the mean maximum average return, in %."""
    b = float(base.max_avgs.mean())
    return (float(c.max_avgs.mean()) - b) / abs(b) * 100 if b else math.nan


def _best(c: Cell, rows: list[Cell]) -> Cell:
    """The row of highest mean maximum average return among those with as many seeds as
    ``c`` (or as the most seeds any row has, if fewer): while a study fills in, a row of
    one or two seeds is not a candidate against five, its mean being the noisier."""
    enough = min(len(c.runs), max(len(b.runs) for b in rows))
    return max((b for b in rows if len(b.runs) >= enough), key=lambda b: b.max_avgs.mean())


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
        for c in group:
            if c.algo == GUIDED_ALGO:
                best = _best(c, baselines)
                c.best_baseline = best.algorithm
                c.gain_pct = _gain(c, best)
                same = [
                    b
                    for b in group
                    if b.algo in SAME_TEMPERATURE_ALGOS and b.temperature == c.temperature
                ]
                if same:
                    match = _best(c, same)
                    c.same_temperature_baseline = match.algorithm
                    c.same_temperature_gain_pct = _gain(c, match)
    for c in cells:
        ref = REFERENCE.get((c.observability, c.task), {}).get(c.algo)
        if ref is None:
            continue
        c.off_protocol = off_protocol(c)
        if not c.off_protocol:
            c.reference = ref
    return cells


# Keys of config.json that differ between the runs of one condition, or are not results.
def _not_compared() -> frozenset[str]:
    from guidedrl.config import NOT_RESULTS, PROVENANCE

    return NOT_RESULTS | PROVENANCE | {"seed", "env"}


def _flat(config: dict) -> dict:
    """``config.json`` as ``{"sac.alpha": 0.2, ...}``, without :func:`_not_compared` keys."""
    out = {}
    for k, v in config.items():
        if k in _not_compared():
            continue
        if isinstance(v, dict):
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


@functools.cache
def _protocol(algo: str) -> dict:
    """The config of a run of the original protocol (the spec's settings, which are the
    defaults, at 1M steps with the original's history), as :func:`_flat` gives it."""
    from guidedrl.config import TrainConfig

    cfg = TrainConfig(algo=algo, steps=REFERENCE_BUDGET, history=REFERENCE_HISTORY[algo])
    return _flat(json.loads(json.dumps(cfg.to_dict())))


def _given(value) -> str:
    return f"{value:,}" if isinstance(value, int) and not isinstance(value, bool) else str(value)


def off_protocol(cell: Cell) -> list[str]:
    """How ``cell`` departs from the original's protocol (empty: it follows it)."""
    why = []
    if cell.version != REFERENCE_VERSION:
        why.append(f"task version {cell.version or 'none'} (the original's layout: v4)")
    if len(cell.runs) != REFERENCE_SEEDS:
        why.append(f"{len(cell.runs)} seeds (the original: {REFERENCE_SEEDS})")
    config = _flat(cell.runs[0].config)
    for key, want in _protocol(cell.algo).items():
        if key not in config:
            why.append(f"config.json has no {key}")
        elif config[key] != want:
            why.append(f"{key} {_given(config[key])} (the original: {_given(want)})")
    return why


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
                c.same_temperature_baseline,
                float(c.same_temperature_gain_pct),
                ref_mean,
                ref_std,
            )
            w.writerow([_csv_value(v) for v in row])
    return path


def _temperature_text(t: tuple) -> str:
    if t[0] == "fixed":
        return f"fixed α {t[1]:g}"
    _, alpha, lr, target, scale, start = t
    aim = (
        f"{target:g}" if target is not None else ("−dim(A)" if scale == 1 else f"−{scale:g}·dim(A)")
    )
    return f"tuned from α {alpha:g} (lr {lr:g}) toward {aim}, from {start}"


def _cis(a: Cell, b: Cell) -> str:
    """``apart`` or ``overlap``: the final-return IQM CIs of two cells; ``—`` without one."""
    (_, lo_a, hi_a), (_, lo_b, hi_b) = a.iqm_ci(), b.iqm_ci()
    if any(math.isnan(x) for x in (lo_a, hi_a, lo_b, hi_b)):
        return "—"
    return "apart" if hi_a < lo_b or hi_b < lo_a else "overlap"


def write_markdown(cells: list[Cell], found: Collection, path: Path) -> Path:
    runs, skipped = found.complete, found.incomplete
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
    matched = [c for c in gains if c.same_temperature_baseline]
    if matched:
        lines += [
            "",
            "At the same temperature: Δ against the best sac row (any history) whose "
            "entropy temperature is fixed at the same α or tuned the same way (initial α, "
            "its learning rate, target entropy, when tuning starts), so that the gain is not "
            "a temperature effect. CIs: whether the final-return IQM CIs overlap.",
            "",
            "| task | obs. | budget | guided | temperature | max. avg. | sac at the same "
            "temperature | max. avg. | Δ | CIs |",
            "|---|---|---:|---|---|---:|---|---:|---:|---|",
        ]
        for c in matched:
            b = index[(c.task, c.observability, c.version, c.budget, c.same_temperature_baseline)]
            lines.append(
                f"| {c.task} | {c.observability} | {c.budget:,} | {c.algorithm} | "
                f"{_temperature_text(c.temperature)} | {c.max_avgs.mean():.2f} | "
                f"{b.algorithm} | {b.max_avgs.mean():.2f} | "
                f"{c.same_temperature_gain_pct:+.1f}% | {_cis(c, b)} |"
            )

    lines += ["", "## Reference numbers", ""]
    protocol = (
        "the original's protocol: a `-v4` task, 1,000,000 steps, 10 seeds, baselines with "
        "H = 0 and guided SAC with H = 4, every other setting at the spec's value (the "
        "default: evaluation every 10,000 steps over 10 episodes, γ 0.99, batch 100, "
        "[256, 256], ...)"
    )
    if show_ref:
        lines.append(
            "The column *original* is the original work's maximum average return (mean ± "
            "std over 10 seeds, 1,000,000 steps, the `-v2` tasks on mujoco-py), shown only "
            f"beside cells of the same algorithm that follow {protocol}."
        )
    else:
        lines.append(
            "The original work's numbers are not shown: they are shown only beside cells "
            f"that follow {protocol}, and no cell here does."
        )
    near = [c for c in cells if c.off_protocol and c.budget == REFERENCE_BUDGET]
    if near:
        lines += ["", "Cells at 1,000,000 steps shown without the original's numbers:", ""]
        lines += [f"- {_cell_name(c)}: {'; '.join(c.off_protocol)}" for c in near]
    if any(c.version == "v5" for c in cells):
        lines.append(
            "`-v5` tasks change dynamics and rewards: their returns are not comparable "
            "with the original's (`-v2`) or with `-v4`."
        )
    lines += ["", "## Where the runs came from", ""]
    lines += [f"- {src.describe()}" for src in found.sources]
    lines += [f"\n**Warning:** {w}." for w in found.warnings]
    if skipped:
        lines += ["", f"## Incomplete runs (left out: {len(skipped)})", ""]
        for r in skipped:
            last = int(r.steps[-1]) if len(r.steps) else 0
            lines.append(f"- `{_shown(r.path)}`: {last:,} of {r.budget:,} steps")
    path.write_text("\n".join(lines) + "\n")
    return path


def plot_curves(cells: list[Cell], path: Path) -> Path:
    """One panel per task and observability (partial left, full right, then custom; a task run under
    one observability only has its panel across the row): the mean over seeds of the
    evaluation return vs. environment steps, shaded ± 1 std. Each algorithm keeps one
    colour and line style in every panel."""
    tasks = sorted({c.task for c in cells}, key=_task_key)
    observabilities = [o for o in OBS_NAMES if any(c.observability == o for c in cells)]
    labels = sorted(
        {(c.algo, c.algorithm, c.version) for c in cells},
        key=lambda a: (_algo_order(a[0], a[1]), a[2]),
    )
    styles = line_styles([lab[1:] for lab in labels])
    grid: list[list[Panel | None]] = []
    for task in tasks:
        row: list[Panel | None] = []
        for obs in observabilities:
            cell_list = [c for c in cells if c.task == task and c.observability == obs]
            if not cell_list:  # the task's other panel spans the row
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
                label += f" ({c.version})" if "/" in versions else ""
                label = seeds_label(label, len(c.runs))
                panel.curves.append(Curve(label, steps, ret, *styles[(c.algorithm, c.version)]))
            row.append(panel)
        grid.append(row)
    return plot_panels(grid, path)


STUDY_DEPTH = 3  # a study's runs are OUT/<task>-<observability>/<algorithm>/seed<k>
MAX_SOURCES_SHOWN = 10


def _source(path: Path) -> tuple[Path, bool]:
    """The study output holding run ``path`` (a directory with ``status.json`` at most
    :data:`STUDY_DEPTH` levels up), else the directory holding it; and whether it is a
    study."""
    for parent in path.parents[:STUDY_DEPTH]:
        if (parent / "status.json").is_file():
            return parent, True
    return path.parent, False


@dataclass
class Source:
    """Runs found in one place: a study's output directory or a plain directory."""

    path: Path
    study: bool
    runs: list[Run] = field(default_factory=list)

    def describe(self) -> str:
        complete = sum(r.complete for r in self.runs)
        found = sorted({r.version for r in self.runs if r.version})
        versions = f"version{'s' * (len(found) > 1)} {'/'.join(found) or '-'}"
        budgets = " / ".join(f"{b:,}" for b in sorted({r.budget for r in self.runs}))
        left = f", {len(self.runs) - complete} not finished" if complete < len(self.runs) else ""
        kind = "study" if self.study else "directory"
        return (
            f"{_shown(self.path)} ({kind}): {len(self.runs)} run{'s' * (len(self.runs) > 1)}"
            f"{left}; {versions}; budget{'s' * (' / ' in budgets)} {budgets} steps"
        )


@dataclass
class Collection:
    """The runs under some directories, where they came from, and what to warn about."""

    runs: list[Run]
    sources: list[Source]
    warnings: list[str]
    nested: dict[Path, int] = field(default_factory=dict)  # left-out study -> its runs

    @property
    def complete(self) -> list[Run]:
        return [r for r in self.runs if r.complete]

    @property
    def incomplete(self) -> list[Run]:
        return [r for r in self.runs if not r.complete]

    def summary(self) -> list[str]:
        """``read N runs from M places:`` and one line per place (the first ten)."""
        n, m = len(self.runs), len(self.sources)
        lines = [f"read {n} run{'s' * (n > 1)} from {m} place{'s' * (m > 1)}:"]
        lines += [f"  {src.describe()}" for src in self.sources[:MAX_SOURCES_SHOWN]]
        if m > MAX_SOURCES_SHOWN:
            rest = self.sources[MAX_SOURCES_SHOWN:]
            k = sum(len(s.runs) for s in rest)
            lines.append(
                f"  ... and {len(rest)} more place{'s' * (len(rest) > 1)} ({k} run{'s' * (k > 1)})"
            )
        for where, k in self.nested.items():
            lines.append(
                f"  left out {_shown(where)}: {k} run{'s' * (k > 1)} of a study inside the "
                "study reported (name it to report it too)"
            )
        return lines


def _mixing_error(cells: list[Cell]) -> str | None:
    """Why some cell pools runs that are not seeds of one condition, or None."""
    for c in cells:
        first = c.runs[0]
        for r in c.runs[1:]:
            a, b = _flat(first.config), _flat(r.config)
            diff = sorted(k for k in a.keys() & b.keys() if a[k] != b[k])
            if diff:
                k = diff[0]
                return (
                    f"{_cell_name(c)} would pool runs of different configurations: "
                    f"{_shown(first.path)} has {k} {_given(a[k])}, {_shown(r.path)} has "
                    f"{_given(b[k])}"
                    + (f" (and {len(diff) - 1} more)" if len(diff) > 1 else "")
                    + ". Report each on its own, or name their algorithms apart"
                )
        seen: dict[int, Run] = {}
        for r in c.runs:
            seed = int(r.config["seed"])
            if seed in seen:
                return (
                    f"{_cell_name(c)} has seed {seed} twice ({_shown(seen[seed].path)} and "
                    f"{_shown(r.path)}): runs of different studies? Report each on its own"
                )
            seen[seed] = r
    return None


def _cell_name(c: Cell) -> str:
    version = f" ({c.version})" if c.version else ""
    return f"{c.task}{version} {c.observability} {c.algorithm} at {c.budget:,} steps"


def collect(dirs: list[str | Path]) -> Collection:
    """Every run under ``dirs``, grouped by where it came from; warnings for runs of
    several places or task versions. :class:`GuidedRLError` if there is none."""
    if isinstance(dirs, str | Path):
        dirs = [dirs]
    paths = find_runs(dirs)
    if not paths:
        shown = ", ".join(map(str, dirs))
        raise GuidedRLError(f"no run directories (config.json + progress.csv) under {shown}")
    named = [Path(d).resolve() for d in dirs]
    studies = [d for d in named if (d / "status.json").is_file()]
    runs: list[Run] = []
    sources: dict[Path, Source] = {}
    nested: dict[Path, int] = defaultdict(int)
    for p in paths:
        where, study = _source(p)
        # A study kept inside another (a pilot under results/pomdp/pilots/) is a study of
        # its own: reported when named, not mixed into the rows of the study around it.
        if study and where not in named and any(s in where.parents for s in studies):
            nested[where] += 1
            continue
        r = _read_run(p)
        runs.append(r)
        sources.setdefault(where, Source(where, study)).runs.append(r)
    if not runs:
        raise GuidedRLError(
            f"the runs under {', '.join(map(str, dirs))} all belong to studies inside it "
            f"({', '.join(map(_shown, nested))}); name one of those to report it"
        )
    found = Collection(runs, sorted(sources.values(), key=lambda s: str(s.path)), [], dict(nested))
    if len(found.sources) > 1:
        found.warnings.append(
            f"runs of {len(found.sources)} places are reported together; a cell pools runs "
            "of several places only when their configurations agree"
        )
    versions: dict[str, set[str]] = defaultdict(set)
    for r in runs:
        versions[r.task].add(r.version)
    for task, vs in sorted(versions.items(), key=lambda kv: _task_key(kv[0])):
        if len(vs) > 1:
            found.warnings.append(
                f"{task} has runs of versions {', '.join(sorted(vs))}: different tasks whose "
                "returns are not comparable, kept in separate rows"
            )
    return found


def default_out(dirs: list[str | Path]) -> Path:
    """Where ``guidedrl report DIR...`` writes without ``--out``: ``./report-<DIR's name>``
    for one directory, ``./report`` for several; never inside a scanned directory (then
    :class:`GuidedRLError` asks for ``--out``)."""
    resolved = [Path(d).resolve() for d in dirs]
    out = Path(f"report-{resolved[0].name}" if len(resolved) == 1 else "report")
    target = out.resolve()
    for given, d in zip(dirs, resolved, strict=True):
        if target == d or d in target.parents:
            raise GuidedRLError(
                f"the default report directory {out} would be inside {given}, which is "
                "being searched for runs; pass --out"
            )
    return out


def make_report(
    dirs: list[str | Path],
    out_dir: str | Path,
    *,
    log: Callable[[str], None] | None = None,
    warn: Callable[[str], None] | None = None,
) -> list[Path]:
    """Write ``table.md``, ``table.csv`` and ``curves.png`` of the runs under ``dirs``
    into ``out_dir``; returns their paths. ``log`` receives the lines saying how many runs
    were read from where, ``warn`` each warning (both also go into ``table.md``)."""
    found = collect(dirs)
    for line in found.summary() if log else []:
        log(line)
    for w in found.warnings if warn else []:
        warn(w)
    complete = found.complete
    if not complete:
        raise GuidedRLError(
            f"none of the {len(found.runs)} run directories has reached its budget yet; "
            "nothing to report"
        )
    cells = build_cells(complete)
    problem = _mixing_error(cells)
    if problem:
        raise GuidedRLError(problem)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        write_markdown(cells, found, out / "table.md"),
        write_csv(cells, out / "table.csv"),
        plot_curves(cells, out / "curves.png"),
    ]

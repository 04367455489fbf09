"""The report's tables: ``table.md`` and ``table.csv`` (its column names are a public
contract); the figures are :mod:`.figures`'."""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from guidedrl.config.algorithms import GUIDED_ALGO
from guidedrl.experiments.health import Finding, findings, section
from guidedrl.experiments.report.cells import (
    Cell,
    CellRun,
    best_of,
    compare_cis,
    is_target_arm,
)
from guidedrl.experiments.report.collection import Collection, cell_name, shown
from guidedrl.experiments.report.reference import REFERENCE_BUDGET, REFERENCE_SEEDS
from guidedrl.experiments.report.statistics import (
    CONFIDENCE,
    N_RESAMPLES,
    iqm_difference_ci,
    probability_of_improvement,
)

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
    "iqm_best_baseline",
    "iqm_ratio",
    "iqm_cis",
    "teacher_steps",
    "guidedrl_versions",
    "role",
    "own_base",
    "own_base_delta_iqm",
    "own_base_delta_ci_low",
    "own_base_delta_ci_high",
)


def _budget(c) -> str:
    """A cell's budget; a distilled student's with its teacher's steps beside it (the
    method's total is both: issue 44)."""
    teacher = c.teacher_steps
    return f"{c.budget:,}" + (f" + {teacher:,} teacher" if teacher is not None else "")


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
                c.iqm_baseline,
                float(c.iqm_ratio),
                c.iqm_cis,
                c.teacher_steps,
                _versions(c),
                c.role,
                c.target_base.algorithm if c.target_base else "",
                *(
                    iqm_difference_ci(c.finals, c.target_base.finals)
                    if c.target_base
                    else [None] * 3
                ),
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
    side = compare_cis(a, b)
    return "apart" if side in ("above", "below") else side


def write_markdown(
    cells: list[Cell],
    found: Collection,
    path: Path,
    figures: list[Path] | tuple = (),
    flagged: Flagged | None = None,
) -> Path:
    """``table.md``: the results table, guided SAC's gains, the reference numbers, the
    figures written beside it (``figures``), the run health findings (``flagged``, from
    :func:`flagged_runs`; found here without random returns where not given) and where
    the runs came from."""
    lines = [
        *_results_table(cells, found),
        *_gain_tables(cells),
        *_iqm_table(cells),
        *_target_tables(cells),
        *_early_ranking_table(cells),
        *_reference_notes(cells),
        *_figure_lines(figures, path.parent),
        *health_lines(found, flagged_runs(found) if flagged is None else flagged),
        *_provenance(found, cells),
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def _results_table(cells: list[Cell], found: Collection) -> list[str]:
    runs = found.complete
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
            f"| {task} | {c.observability} | {c.algorithm} | {_budget(c)} | {len(c.runs)} | "
            f"{_pm(c.max_avgs)} | {_pm(c.finals)} | {point:.2f} {ci} | {gain} |"
        )
        if show_ref:
            if c.reference:
                mean, std = c.reference
                row += f" {mean:.2f}" + (f" ± {std:.2f}" if std is not None else "") + " |"
            else:
                row += " |"
        lines.append(row)

    return lines


def _gain_tables(cells: list[Cell]) -> list[str]:
    lines: list[str] = []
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

    return lines


def _iqm_table(cells: list[Cell]) -> list[str]:
    rows = [c for c in cells if c.iqm_rival]
    if not rows:
        return []
    lines = [
        "",
        "## Each guided row against each task's best baseline",
        "",
        "The final-return IQM of every guided row against the best of every non-guided row "
        "(any algorithm, history and temperature) of the same task, observability and "
        "budget, among rows with as many seeds; ratio = guided IQM / baseline IQM; CIs: "
        "whether the guided row's 95 % interval lies above or below the baseline's, or "
        "overlaps it.",
        "",
        "| task | obs. | budget | guided | seeds | IQM final [95% CI] | best baseline | seeds "
        "| IQM final [95% CI] | ratio | CIs |",
        "|---|---|---:|---|---:|---:|---|---:|---:|---:|---|",
    ]

    def iqm(cell: Cell) -> str:
        point, lo, hi = cell.iqm_ci()
        return f"{point:.2f} " + (f"[{lo:.2f}, {hi:.2f}]" if not math.isnan(lo) else "[—]")

    for c in rows:
        b = c.iqm_rival
        lines.append(
            f"| {c.task} | {c.observability} | {c.budget:,} | {c.algorithm} | {len(c.runs)} | "
            f"{iqm(c)} | {b.algorithm} | {len(b.runs)} | {iqm(b)} | {c.iqm_ratio:.2f} | "
            f"{c.iqm_cis} |"
        )
    return lines


def _interval(point: float, lo: float, hi: float) -> str:
    return f"{point:.2f} " + (f"[{lo:.2f}, {hi:.2f}]" if not math.isnan(lo) else "[—]")


def _target_tables(cells: list[Cell]) -> list[str]:
    """``## The state as a learning target, beside its own base`` (issue 44, item 5):
    each belief-head or distilled-student row against its own base (the same flags
    without it, :func:`~guidedrl.experiments.report.cells.own_base`) — the difference
    of final-return IQMs and the probability of improvement, each with its CI, the code
    versions of both — and against the best non-privileged row of its task; over the
    tasks of a setting, the probability of improvement over its base."""
    arms = [c for c in cells if c.target_base is not None]
    missing = [c for c in cells if c.target_base is None and is_target_arm(c.runs[0].config)]
    if not arms and not missing:
        return []
    lines = [
        "",
        "## The state as a learning target, beside its own base",
        "",
        "Each row with a belief head or a distilled student against its own base: the row "
        "of the same task, observability and budget whose flags are the same without the "
        "head or the student (the same seeds and code version, if it is a comparison on "
        "equal footing: versions are shown). Δ IQM = the row's final-return IQM − its "
        "base's, with a 95 % bootstrap CI (each row's seeds resampled on their own); "
        "P(row > base): the probability that a run of the row ends above a run of its "
        "base (Mann-Whitney, ties one half), with its bootstrap CI. Against the best "
        "non-privileged row of the task (final-return IQM, among rows with as many "
        "seeds): ratio = the row's IQM / that row's; CIs: whether its interval lies above "
        "or below that row's, or overlaps it.",
        "",
        "| task | obs. | budget | row | base | seeds | versions | IQM final [95% CI] | "
        "base's | Δ IQM [95% CI] | P(row > base) [95% CI] | best non-privileged | its IQM "
        "| ratio | CIs |",
        "|---|---|---:|---|---|---|---|---:|---:|---:|---:|---|---:|---:|---|",
    ]
    groups: dict[tuple, list[Cell]] = {}
    for c in cells:
        groups.setdefault((c.task, c.observability, c.version, c.budget), []).append(c)
    for c in arms:
        b = c.target_base
        plain = [x for x in groups[(c.task, c.observability, c.version, c.budget)]
                 if x.role == "baseline"]  # fmt: skip
        rival = best_of(c, plain) if plain else None
        same = list(c.code_versions) == list(b.code_versions)  # the same releases
        versions = "/".join(c.code_versions) if same else f"{_versions(c)} / {_versions(b)}"
        poi = probability_of_improvement([c.finals], [b.finals])
        ratio = (
            c.iqm_ci()[0] / rival.iqm_ci()[0]
            if rival is not None and rival.iqm_ci()[0] > 0 else math.nan
        )  # fmt: skip
        lines.append(
            f"| {c.task} | {c.observability} | {c.budget:,} | {c.algorithm} | {b.algorithm} "
            f"| {len(c.runs)} / {len(b.runs)} | {versions} | {_interval(*c.iqm_ci())} | "
            f"{_interval(*b.iqm_ci())} | {_interval(*iqm_difference_ci(c.finals, b.finals))} "
            f"| {_interval(*poi)} | {rival.algorithm if rival else '—'} | "
            f"{f'{rival.iqm_ci()[0]:.2f}' if rival else '—'} | "
            f"{'—' if math.isnan(ratio) else f'{ratio:.2f}'} | "
            f"{compare_cis(c, rival) if rival else '—'} |"
        )
    lines += _target_over_tasks(arms, groups)
    if missing:
        lines += ["", "Rows without their own base here (train it beside them):", ""]
        lines += [f"- {cell_name(c)}" for c in missing]
    return lines


def _target_over_tasks(arms: list[Cell], groups: dict[tuple, list[Cell]]) -> list[str]:
    """P(row > base) over every task of a setting (observability, version, budget) on
    which the row and its base both are, for rows that are on all of them."""
    tasks: dict[tuple, set[str]] = {}
    for task, obs, version, budget in groups:
        tasks.setdefault((obs, version, budget), set()).add(task)
    by_row: dict[tuple, list[Cell]] = {}
    for c in arms:
        by_row.setdefault((c.observability, c.version, c.budget, c.algorithm), []).append(c)
    lines = []
    for (obs, version, budget, name), rows in by_row.items():
        if len(rows) < 2 or {c.task for c in rows} != tasks[(obs, version, budget)]:
            continue
        point, lo, hi = probability_of_improvement(
            [c.finals for c in rows], [c.target_base.finals for c in rows]
        )
        bases = sorted({c.target_base.algorithm for c in rows})
        lines.append(
            f"- Over the {len(rows)} {obs} tasks at {budget:,} steps: P({name} > "
            f"{'/'.join(bases)}) = {_interval(point, lo, hi)} (the mean over tasks of each "
            "task's probability, its CI a bootstrap stratified by task)."
        )
    return ["", *lines] if lines else []


EARLY_STEP = 100_000
"""Where the early ranking is read in a report of longer runs (the budget every other
committed MuJoCo study trains: does its ranking hold at the longer budget?)."""


def _mean_at(c: Cell, step: int) -> float:
    """The mean over ``c``'s runs of each run's last evaluation at or before ``step``
    (NaN where a run has none)."""
    values = []
    for r in c.runs:
        kept = r.steps <= step
        values.append(float(r.returns[kept][-1]) if kept.any() else math.nan)
    return float(np.mean(values))


def _early_ranking_table(cells: list[Cell], step: int = EARLY_STEP) -> list[str]:
    """``## Does the ranking at 100,000 steps hold``: for a budget beyond ``step``, each
    guided row against each other row of its task, observability and budget — which is
    ahead by mean evaluation return at ``step`` (the same runs) and by mean final
    return at the budget."""
    pairs = [
        (c, b)
        for c in cells
        if c.algo == GUIDED_ALGO and c.budget > step
        for b in cells
        if b.algo != GUIDED_ALGO
        and (b.task, b.observability, b.version, b.budget)
        == (c.task, c.observability, c.version, c.budget)
    ]
    if not pairs:
        return []
    lines = [
        "",
        f"## Does the ranking at {step:,} steps hold",
        "",
        f"Each guided row against each other row of its task, observability and budget, "
        f"on the same runs: the mean over seeds of each run's evaluation return at "
        f"{step:,} steps (its last evaluation at or before it) and of its final return; "
        "guided: ahead or behind; holds: whether it is on the same side at both.",
        "",
        f"| task | obs. | budget | guided | row | seeds | guided at {step:,} | row at "
        f"{step:,} | guided at {step:,} is | guided final | row final | guided at the end is "
        "| holds |",
        "|---|---|---:|---|---|---|---:|---:|---|---:|---:|---|---|",
    ]

    def side(a: float, b: float) -> str:
        return "ahead" if a > b else "behind" if a < b else "level"

    for c, b in pairs:
        early_c, early_b = _mean_at(c, step), _mean_at(b, step)
        final_c, final_b = float(c.finals.mean()), float(b.finals.mean())
        early, late = side(early_c, early_b), side(final_c, final_b)
        holds = "—" if math.isnan(early_c + early_b) else "yes" if early == late else "no"
        lines.append(
            f"| {c.task} | {c.observability} | {c.budget:,} | {c.algorithm} | {b.algorithm} | "
            f"{len(c.runs)} / {len(b.runs)} | {early_c:.2f} | {early_b:.2f} | {early} | "
            f"{final_c:.2f} | {final_b:.2f} | {late} | {holds} |"
        )
    return lines


def _reference_notes(cells: list[Cell]) -> list[str]:
    show_ref = any(c.reference for c in cells)
    lines: list[str] = []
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
            f"that follow {protocol}, and no cell here follows it in full."
        )
    near = [c for c in cells if c.off_protocol and c.budget == REFERENCE_BUDGET]
    if near:
        lines += ["", "Cells at 1,000,000 steps shown without the original's numbers:", ""]
        lines += [f"- {cell_name(c)}: {'; '.join(c.off_protocol)}" for c in near]
    lines += _fewer_seeds_table([c for c in near if c.reference_fewer_seeds])
    if any(c.version == "v5" for c in cells):
        lines.append(
            "`-v5` tasks change dynamics and rewards: their returns are not comparable "
            "with the original's (`-v2`) or with `-v4`."
        )
    return lines


def _fewer_seeds_table(cells: list[Cell]) -> list[str]:
    """The original's Table 5.2 numbers beside cells that follow its protocol in all but
    the number of seeds: the one difference is named in the column *seeds*."""
    if not cells:
        return []
    lines = [
        "",
        "The cells above whose only difference is the number of seeds, beside the "
        "original's numbers (maximum average return, mean ± std; ours over fewer seeds, "
        "so its std and the comparison are less certain than the original's):",
        "",
        "| task | obs. | algorithm | seeds (ours / the original's) | max. average return "
        "| the original's |",
        "|---|---|---|---|---:|---:|",
    ]
    for c in cells:
        mean, std = c.reference_fewer_seeds
        theirs = f"{mean:.2f}" + (f" ± {std:.2f}" if std is not None else "")
        lines.append(
            f"| {c.task} | {c.observability} | {c.algorithm} | {len(c.runs)} / {REFERENCE_SEEDS} "
            f"| {_pm(c.max_avgs)} | {theirs} |"
        )
    return lines


def _figure_lines(figures: list[Path] | tuple, out: Path) -> list[str]:
    pngs = [Path(p) for p in figures if Path(p).suffix == ".png"]
    if not pngs:
        return []
    top = [p.relative_to(out).as_posix() for p in pngs if p.parent == out]
    folders = sorted({p.parent.name for p in pngs if p.parent != out})
    shown = [f"`{n}`" for n in top] + [
        f"`{f}/` ({sum(p.parent.name == f for p in pngs)})" for f in folders
    ]
    return [
        "",
        "## Figures",
        "",
        f"{', '.join(shown)}; what each shows, the rows chosen and the normalisation: "
        "`figures.md`.",
    ]


def _versions(c: Cell) -> str:
    """A cell's guidedrl versions with their runs: ``0.2.0 x3, 0.5.0 x2``."""
    return ", ".join(f"{v} x{n}" for v, n in c.code_versions.items())


def _code_lines(cells: list[Cell]) -> list[str]:
    """Which guidedrl versions trained the cells' runs, and each cell that mixes them."""
    total = Counter(r.code_version for c in cells for r in c.runs)
    if not total:
        return []
    each = ", ".join(f"{v}: {n} run{'s' * (n > 1)}" for v, n in sorted(total.items()))
    lines = ["", "## Code versions", "", f"guidedrl (each run's `config.json`): {each}."]
    mixed = [c for c in cells if len(c.code_versions) > 1]
    if mixed:
        lines += ["", "Cells whose runs more than one version trained:", ""]
        lines += [f"- {c.task} {c.observability} {c.algorithm}: {_versions(c)}" for c in mixed]
    return lines


Flagged = list[tuple[CellRun, list[Finding]]]


def flagged_runs(found: Collection, randoms: Mapping[str, float] | None = None) -> Flagged:
    """Each complete run with a finding of :mod:`guidedrl.experiments.health`;
    ``randoms`` (env id → a random policy's mean return) for *below-random*."""
    randoms = randoms or {}
    checked = [(r, findings(r.dir, randoms.get(r.config.get("env")))) for r in found.complete]
    return [(r, f) for r, f in checked if f]


def health_lines(found: Collection, flagged: Flagged) -> list[str]:
    """``## Run health``: :func:`flagged_runs` (:func:`~guidedrl.experiments.health.section`)."""
    shown_runs = [(shown(r.path), f) for r, f in flagged]
    return section(shown_runs, len(found.complete))


def _provenance(found: Collection, cells: list[Cell]) -> list[str]:
    skipped = found.incomplete
    lines: list[str] = []
    lines += ["", "## Where the runs came from", ""]
    lines += [f"- {src.describe()}" for src in found.sources]
    lines += [
        f"- left out of `{shown(where)}`: {k} run{'s' * (k > 1)} that read the state "
        "(named with `--baselines`: its non-privileged rows only)"
        for where, k in found.privileged_left.items()
    ]
    lines += [f"\n**Warning:** {w}." for w in found.warnings]
    lines += _code_lines(cells)
    if skipped:
        lines += ["", f"## Incomplete runs (left out: {len(skipped)})", ""]
        for r in skipped:
            last = int(r.steps[-1]) if len(r.steps) else 0
            lines.append(f"- `{shown(r.path)}`: {last:,} of {r.budget:,} steps")
    return lines

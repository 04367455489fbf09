"""Report of any set of run directories: ``table.md``, ``table.csv`` and the figures
(:mod:`.figures`: ``headline.png``, ``aggregate.png``, ``ablations/``, ``curves.png``
where it fits, ``figures.md``).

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

The report is split by job: :mod:`.reference` (the original's numbers and protocol),
:mod:`.statistics` (IQM, bootstrap, probability of improvement, Wilson), :mod:`.cells`
(cells, gains and each row's role), :mod:`.collection` (finding runs), :mod:`.writers`
(the tables), :mod:`.normalisation` (random-policy returns and each task's reference),
:mod:`.aggregate` (the over-tasks statistics), :mod:`.figures` (the figures); a run's
health findings (a critic that diverged, a curve that never beat its first evaluation,
a policy no better than a random one) are :mod:`guidedrl.experiments.health`'s, listed
under ``## Run health``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from guidedrl.errors import GuidedRLError
from guidedrl.experiments.report.cells import Cell, CellRun, build_cells, temperature
from guidedrl.experiments.report.collection import (
    Collection,
    Source,
    collect,
    default_out,
    mixing_error,
    shown,
)
from guidedrl.experiments.report.figures import plot_curves, write_figures
from guidedrl.experiments.report.normalisation import RANDOM_FILE, cached_random_returns
from guidedrl.experiments.report.reference import REFERENCE, off_protocol
from guidedrl.experiments.report.statistics import (
    iqm,
    iqm_ci,
    mean_ci,
    probability_of_improvement,
    wilson,
)
from guidedrl.experiments.report.writers import (
    CSV_COLUMNS,
    flagged_runs,
    write_csv,
    write_markdown,
)


def make_report(
    dirs: list[str | Path],
    out_dir: str | Path,
    *,
    baselines: list[str | Path] = (),
    log: Callable[[str], None] | None = None,
    warn: Callable[[str], None] | None = None,
) -> list[Path]:
    """Write ``table.md``, ``table.csv`` and the figures of the runs under ``dirs`` (and
    the non-privileged runs under ``baselines``) into ``out_dir``; returns their paths,
    the tables first. ``log`` receives the lines saying how many runs were read from
    where, ``warn`` each warning (both also go into ``table.md``)."""
    found = collect(dirs, baselines)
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
    problem = mixing_error(cells)
    if problem:
        raise GuidedRLError(problem)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = write_figures(cells, out)
    flagged = flagged_runs(found, cached_random_returns(out / RANDOM_FILE))
    for run, found_here in flagged if warn else []:
        for f in found_here:
            warn(f"run health: {shown(run.path)}: {f.kind}: {f.text}")
    return [
        write_markdown(cells, found, out / "table.md", figures, flagged),
        write_csv(cells, out / "table.csv"),
        *figures,
    ]


__all__ = [
    "CSV_COLUMNS",
    "Cell",
    "Collection",
    "REFERENCE",
    "CellRun",
    "Source",
    "build_cells",
    "collect",
    "default_out",
    "iqm",
    "iqm_ci",
    "make_report",
    "mean_ci",
    "mixing_error",
    "off_protocol",
    "plot_curves",
    "probability_of_improvement",
    "temperature",
    "wilson",
    "write_csv",
    "write_figures",
    "write_markdown",
]

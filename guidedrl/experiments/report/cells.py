"""Runs grouped into cells (task, observability, version, algorithm, budget), ordered
as the report shows them, with each cell's gain over the best baseline."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from guidedrl.config.algorithms import BASELINE_ALGOS, GUIDED_ALGO, SAME_TEMPERATURE_ALGOS
from guidedrl.experiments.report.reference import (
    REFERENCE,
    REFERENCE_SEEDS,
    flat,
    off_protocol,
    seeds_reason,
)
from guidedrl.experiments.report.statistics import iqm_ci
from guidedrl.experiments.runs import RunDir

TASK_ORDER = ("HalfCheetah", "Hopper", "InvertedDoublePendulum", "Walker2d", "Swimmer")


def report_role(algo: str) -> str:
    """The row's part in the report, its algorithm-table row's ``role``: ``guided``
    (guided SAC, any flags), ``privileged`` (another algorithm whose training reads the
    privileged state: asymmetric SAC) or ``baseline`` (never reads it; also an algorithm
    the table lacks). The one place the figures learn an algorithm's role."""
    from guidedrl.config.algorithms import ALGORITHMS

    row = ALGORITHMS.get(algo)
    return row.role if row is not None else "baseline"


def run_role(config: dict) -> str:
    """A run's part in the report: its algorithm's :func:`report_role`, except that a
    run of a non-privileged algorithm that reads the state all the same is
    ``privileged`` — one with a belief head (``sac.belief_weight`` > 0: the state as a
    learning target) or whose policy reads the state (``--policy-input state``, a
    teacher). Only the rows that never touch ``info["state"]`` are baselines."""
    role = report_role(config.get("algo", ""))
    if role != "baseline":
        return role
    return "privileged" if is_target_arm(config) or config.get("policy_input") == "state" else role


TARGET_KEYS = frozenset(
    {"sac.belief_weight", "sac.belief_trunk", "distill.teacher", "distill.dagger_steps"}
)
"""The flags that make a row one of issue 44's state-as-target designs (:func:`flat`'s
names): an arm's own base is the row of its task whose configuration is the arm's with
these left out (and, for a distilled student, ``sac`` as the algorithm)."""
TARGET_BASE_ALGO = {"distilled-sac": "sac"}
"""The algorithm of a design's base where it is not the design's own: the student's base
is SAC on the same history (the pilot's ``[pilot.bases]``)."""


def is_target_arm(config: dict) -> bool:
    """Whether a run is a state-as-target design: a belief head or a distilled student."""
    belief = float((config.get("sac") or {}).get("belief_weight") or 0.0)
    return belief > 0 or config.get("algo") in TARGET_BASE_ALGO


def is_own_base(arm: dict, base: dict) -> bool:
    """Whether the run configuration ``base`` is the base of the state-as-target design
    ``arm`` (both ``config.json``'s): not a design itself, of the design's base
    algorithm, and agreeing with ``arm`` on every key both have except
    :data:`TARGET_KEYS` — the same flags without the head or the student."""
    if is_target_arm(base) or base.get("algo") != TARGET_BASE_ALGO.get(arm["algo"], arm["algo"]):
        return False
    a, b = flat(arm), flat(base)
    return all(a[k] == b[k] for k in (a.keys() & b.keys()) - TARGET_KEYS - {"algo"})


def own_base(arm: Cell, group: list[Cell]) -> Cell | None:
    """The cell of ``group`` (one task, observability, version and budget) that is
    ``arm``'s own base (:func:`is_own_base` of their first runs); None if none is."""
    a = arm.runs[0].config
    return next((b for b in group if b is not arm and is_own_base(a, b.runs[0].config)), None)


@dataclass
class CellRun:
    """A run directory (:class:`~guidedrl.experiments.runs.RunDir`) as a report places
    it: its task, observability, task version and the algorithm's row name."""

    dir: RunDir
    task: str
    observability: str
    version: str
    algorithm: str

    @property
    def path(self) -> Path:
        return self.dir.path

    @property
    def config(self) -> dict:
        return self.dir.config

    @property
    def steps(self) -> np.ndarray:
        return self.dir.steps

    @property
    def returns(self) -> np.ndarray:
        return self.dir.returns

    @property
    def budget(self) -> int:
        return int(self.config["steps"])

    @property
    def teacher_steps(self) -> int | None:
        return self.dir.teacher_steps

    @property
    def code_version(self) -> str:
        """The guidedrl version that trained it (``"?"`` where its config.json says none)."""
        return str(self.config.get("guidedrl_version") or "?")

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
    runs: list[CellRun] = field(default_factory=list)
    best_baseline: str = ""
    gain_pct: float = math.nan
    same_temperature_baseline: str = ""
    same_temperature_gain_pct: float = math.nan
    reference: tuple[float, float | None] | None = None
    off_protocol: list[str] = field(default_factory=list)  # why no reference is shown
    reference_fewer_seeds: tuple[float, float | None] | None = None
    """The original's numbers of a cell that departs from its protocol only in the number
    of seeds (shown apart, with that difference named)."""
    # Issue 26's comparison: a guided row's best non-guided row by final-return IQM.
    iqm_rival: Cell | None = field(default=None, repr=False)
    # Issue 44's comparison: a state-as-target row's own base (:func:`own_base`).
    target_base: Cell | None = field(default=None, repr=False)
    _iqm_ci: tuple[float, float, float] | None = field(default=None, repr=False)

    @property
    def algo(self) -> str:
        return self.runs[0].config["algo"]

    @property
    def role(self) -> str:
        return run_role(self.runs[0].config)

    @property
    def history(self) -> int:
        return int(self.runs[0].config.get("history") or 0)

    @property
    def seeds(self) -> list[int]:
        return sorted(int(r.config["seed"]) for r in self.runs)

    @property
    def code_versions(self) -> dict[str, int]:
        """How many of its runs each guidedrl version trained (``config.json``'s
        ``guidedrl_version``; ``"?"`` where a run names none): a comparison on equal
        footing is one between cells of one version (issue 44, item 5)."""
        return dict(sorted(Counter(r.code_version for r in self.runs).items()))

    @property
    def teacher_steps(self) -> int | None:
        """The most environment steps a teacher of its runs took (a distilled student's
        cost beside its own budget: issue 44); None when no run had a teacher."""
        steps = [t for r in self.runs if (t := r.teacher_steps) is not None]
        return max(steps) if steps else None

    @property
    def max_avgs(self) -> np.ndarray:
        return np.array([r.max_avg for r in self.runs])

    @property
    def finals(self) -> np.ndarray:
        return np.array([r.final for r in self.runs])

    def iqm_ci(self) -> tuple[float, float, float]:
        if self._iqm_ci is None:  # a bootstrap of 10,000 resamples: once per cell
            self._iqm_ci = iqm_ci([self.finals])
        return self._iqm_ci

    @property
    def temperature(self) -> tuple:
        return temperature(self.runs[0].config)

    @property
    def iqm_baseline(self) -> str:
        return self.iqm_rival.algorithm if self.iqm_rival else ""

    @property
    def iqm_ratio(self) -> float:
        """This row's final-return IQM over its rival's (NaN without one, or at a rival's
        IQM <= 0)."""
        bar = self.iqm_rival.iqm_ci()[0] if self.iqm_rival else math.nan
        return self.iqm_ci()[0] / bar if bar > 0 else math.nan

    @property
    def iqm_cis(self) -> str:
        return compare_cis(self, self.iqm_rival) if self.iqm_rival else ""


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


def task_key(task: str) -> tuple:
    return (TASK_ORDER.index(task), "") if task in TASK_ORDER else (len(TASK_ORDER), task)


def algo_order(algo: str, algorithm: str) -> tuple:
    from guidedrl.config.algorithms import report_order

    return (report_order(algo), algorithm)


def _algo_key(cell: Cell) -> tuple:
    return algo_order(cell.algo, cell.algorithm)


def _gain(c: Cell, base: Cell) -> float:
    """(c − base) / |base| of the mean maximum average return, in %."""
    b = float(base.max_avgs.mean())
    return (float(c.max_avgs.mean()) - b) / abs(b) * 100 if b else math.nan


def _best(c: Cell, rows: list[Cell], score=lambda b: b.max_avgs.mean()) -> Cell:
    """The row of highest ``score`` (by default the mean maximum average return) among
    those with as many seeds as ``c`` (or as the most seeds any row has, if fewer): while
    a study fills in, a row of one or two seeds is not a candidate against five, its mean
    being the noisier."""
    enough = min(len(c.runs), max(len(b.runs) for b in rows))
    return max((b for b in rows if len(b.runs) >= enough), key=score)


def best_of(c: Cell, rows: list[Cell]) -> Cell:
    """The row of highest final-return IQM among ``rows`` with as many seeds as ``c``
    (:func:`_best`'s rule)."""
    return _best(c, rows, score=lambda b: b.iqm_ci()[0])


def compare_cis(a: Cell, b: Cell) -> str:
    """``above`` or ``below`` when ``a``'s final-return IQM CI lies wholly above or below
    ``b``'s, ``overlap`` otherwise, ``—`` when either cell has no interval."""
    (_, lo_a, hi_a), (_, lo_b, hi_b) = a.iqm_ci(), b.iqm_ci()
    if any(math.isnan(x) for x in (lo_a, hi_a, lo_b, hi_b)):
        return "—"
    return "above" if lo_a > hi_b else "below" if hi_a < lo_b else "overlap"


def build_cells(runs: list[CellRun]) -> list[Cell]:
    """Group complete runs into cells; compute Δ and attach reference numbers."""
    groups: dict[tuple, Cell] = {}
    for r in runs:
        key = (r.task, r.observability, r.version, r.algorithm, r.budget)
        groups.setdefault(key, Cell(*key)).runs.append(r)
    cells = sorted(
        groups.values(),
        key=lambda c: (
            task_key(c.task),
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
        for c in group:
            if is_target_arm(c.runs[0].config):
                c.target_base = own_base(c, group)
        others = [c for c in group if c.algo != GUIDED_ALGO]
        for c in group:
            if c.algo == GUIDED_ALGO and others:
                c.iqm_rival = best_of(c, others)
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
        elif c.off_protocol == [seeds_reason(len(c.runs))] and len(c.runs) < REFERENCE_SEEDS:
            c.reference_fewer_seeds = ref
    return cells

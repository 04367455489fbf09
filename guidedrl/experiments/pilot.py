"""A pilot is a study feature: arms (the study's algorithms), a validation set, a rule
written before the first run, baselines scored beside, and the table of the verdict.

A study file's ``[pilot]`` table names them::

    [pilot]
    rule = "results/privileged-targets/RULE.md"   # must exist: written before any run
    scenarios = 5000                               # validation scenarios ...
    scenario-seed = 1                              # ... fixed_scenarios(5000, seed=1)
    min-success = 98.0                             # eligible: success >= this, and
    max-timeouts = 2.0                             #   time-outs <= this (percent)
    success-margin = 0.5                           # beats the bar: fewer crashes, and
                                                   #   success at most this below its
    [pilot.baselines]                              # finished runs scored beside; the
    sac = "results/.../sac/seed0"                  # bar is the eligible one with the
                                                   # fewest validation crashes

``guidedrl study FILE --score`` trains nothing: it scores every finished run of the
study and every baseline on the validation scenarios (never the 1,000 test scenarios of
seed 0 or any reported set; each run's result is cached in its
``driving-eval/validation.json``) and writes ``OUT/pilot.md`` and ``OUT/pilot.csv``: crash
% with its Wilson interval, success, time-outs, near passes, discounted return, speeds
while the pedestrian is hidden, and the rule's mechanical verdict — which arms are
eligible, their order (fewer crashes; then the larger slow-down near gaps; then the larger
discounted return) and which beat the bar. The rule file's prose says what follows
from the verdict; the table cites it.

``kind = "mujoco"`` scores final returns instead (:func:`mujoco_verdict`: each row's IQM
over its seeds against a report's best row, ``bar-table``); ``[pilot.bases]`` (arm = its
base row) says which rows are arms, so that a base or a student's teacher never passes.
"""

from __future__ import annotations

import csv
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from guidedrl.errors import ConfigError

PILOT_KEYS = {
    "kind": "kind",
    "bar-table": "bar_table",
    "ratio": "ratio",
    "bar": "bar",
    "rule": "rule",
    "scenarios": "scenarios",
    "scenario-seed": "scenario_seed",
    "min-success": "min_success",
    "max-timeouts": "max_timeouts",
    "success-margin": "success_margin",
    "baselines": "baselines",
    "bases": "bases",
}


@dataclass(frozen=True)
class PilotSpec:
    """A study file's ``[pilot]`` table (module docs)."""

    rule: Path
    kind: str = "driving"
    """``driving``: validation scenarios (below); ``mujoco``: the final-return IQM of each
    arm's seeds against the best non-privileged row of ``bar_table`` (a report's
    table.csv at the same budget), passing at ``ratio`` on every task."""
    bar_table: Path | None = None
    ratio: float = 0.95
    bar: str = "non-privileged"
    """Which rows of ``bar_table`` may set a MuJoCo bar: ``non-privileged`` (trained
    without the state: issue 44's rule) or ``non-guided`` (all but guided SAC's rows:
    issue 26's)."""
    scenarios: int = 5000
    scenario_seed: int = 1
    min_success: float = 98.0
    max_timeouts: float = 2.0
    success_margin: float = 0.5
    baselines: dict[str, Path] = field(default_factory=dict)
    bases: dict[str, str] = field(default_factory=dict)
    """Kind ``mujoco``: each arm's own base (arm row -> base row of the study). Given, only
    its keys are arms (the verdict's "Pass" names no base, and no other row such as a
    student's teacher); empty, every row of the study is an arm."""

    def __post_init__(self) -> None:
        if self.kind not in ("driving", "mujoco"):
            raise ConfigError(f"[pilot] kind must be driving or mujoco, got {self.kind!r}")
        if self.bar not in ("non-privileged", "non-guided"):
            raise ConfigError(f"[pilot] bar must be non-privileged or non-guided, got {self.bar!r}")
        if self.kind == "mujoco" and self.bar_table is None:
            raise ConfigError("[pilot] kind mujoco needs bar-table (a report's table.csv)")
        if self.scenario_seed == 0:
            raise ConfigError(
                "[pilot] scenario-seed 0 is the reported test set: a pilot scores on "
                "validation scenarios of another seed"
            )
        if self.bases and self.kind != "mujoco":
            raise ConfigError("[pilot.bases] is for kind mujoco (a driving pilot's baselines "
                              "are [pilot.baselines])")  # fmt: skip
        if not all(isinstance(v, str) for v in self.bases.values()):
            raise ConfigError(
                f"[pilot.bases] maps an arm to its base row's name, got {self.bases!r}"
            )
        if not isinstance(self.scenarios, int) or self.scenarios < 1:
            raise ConfigError(
                f"[pilot] scenarios must be a positive integer, got {self.scenarios!r}"
            )


def pilot_spec(path: str | Path) -> PilotSpec | None:
    """The ``[pilot]`` table of the study file at ``path`` (None without one); an
    unknown key is one line naming it."""
    whole = tomllib.loads(Path(path).read_text())
    data = whole.get("pilot")
    if data is None:
        return None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: [pilot] must be a table")
    unknown = sorted(set(data) - set(PILOT_KEYS))
    if unknown:
        raise ConfigError(
            f"{path}: unknown [pilot] key {unknown[0]!r} (known: {', '.join(PILOT_KEYS)})"
        )
    named = set(data.get("bases", {})) | set(map(str, data.get("bases", {}).values()))
    if unknown := sorted(named - set(whole.get("algorithms", {}))):
        raise ConfigError(f"{path}: [pilot.bases] names {unknown[0]!r}, not a row of the study")
    fields = {PILOT_KEYS[k]: v for k, v in data.items()}
    fields["rule"] = Path(fields.get("rule", ""))
    fields["baselines"] = {k: Path(v) for k, v in fields.get("baselines", {}).items()}
    if "bar_table" in fields:
        fields["bar_table"] = Path(fields["bar_table"])
    return PilotSpec(**fields)


def validation(run: Path, n: int, seed: int) -> dict:
    """The run's summary and hidden-pedestrian speeds on ``fixed_scenarios(n, seed)``,
    cached in ``run/driving-eval/validation.json``."""
    cache = run / "driving-eval" / "validation.json"
    if cache.is_file():
        saved = json.loads(cache.read_text())
        if (saved.get("scenarios"), saved.get("seed")) == (n, seed):
            return saved
    from guidedrl.driving_policy import load_driving_policy
    from guidedrl.envs.driving import evaluate_driving, fixed_scenarios
    from guidedrl.experiments.report.driving import hidden_speeds

    scenarios = fixed_scenarios(n, seed)
    _, actor, env_id = load_driving_policy(str(run))
    summary = evaluate_driving(actor, scenarios, env_id=env_id, seed=seed)[1]
    speeds = hidden_speeds(actor, env_id, scenarios, seed=seed)
    saved = {"scenarios": n, "seed": seed, "summary": summary, "speeds": speeds}
    cache.parent.mkdir(exist_ok=True)
    cache.write_text(json.dumps(saved, indent=1))
    return saved


@dataclass(frozen=True)
class Entry:
    """One scored arm or baseline."""

    name: str
    run: Path
    baseline: bool
    summary: dict
    speeds: dict

    def crashes(self, n: int) -> int:
        return round(self.summary["crash_pct"] * n / 100)


def verdict(spec: PilotSpec, entries: list[Entry]) -> dict[str, list[str] | str | None]:
    """The rule's mechanical part: eligible entries in order, the bar, the arms that beat
    it."""
    n = spec.scenarios

    def eligible(e: Entry) -> bool:
        s = e.summary
        return s["success_pct"] >= spec.min_success and s["timeout_pct"] <= spec.max_timeouts

    def key(e: Entry):
        return (e.crashes(n), -e.speeds["slowdown_kmh"], -e.summary["mean_discounted_return"])

    order = sorted((e for e in entries if eligible(e)), key=key)
    bars = [e for e in order if e.baseline]
    bar = bars[0] if bars else None
    beats = [
        e.name
        for e in order
        if not e.baseline
        and bar is not None
        and e.crashes(n) < bar.crashes(n)
        and e.summary["success_pct"] >= bar.summary["success_pct"] - spec.success_margin
    ]
    return {"order": [e.name for e in order], "bar": bar.name if bar else None, "beats": beats}


COLUMNS = (
    "entry", "kind", "run", "crashes", "crash_pct", "crash_lo", "crash_hi", "success_pct",
    "timeout_pct", "near_pass_pct", "mean_discounted_return", "gap_kmh", "slowdown_kmh",
)  # fmt: skip


def _row(e: Entry, n: int) -> dict:
    from guidedrl.experiments.report.statistics import wilson

    k = e.crashes(n)
    lo, hi = wilson(k, n)
    s, sp = e.summary, e.speeds
    return {
        "entry": e.name, "kind": "baseline" if e.baseline else "arm", "run": str(e.run),
        "crashes": k, "crash_pct": s["crash_pct"], "crash_lo": lo, "crash_hi": hi,
        "success_pct": s["success_pct"], "timeout_pct": s["timeout_pct"],
        "near_pass_pct": s["near_pass_pct"],
        "mean_discounted_return": s["mean_discounted_return"],
        "gap_kmh": sp["gap_kmh"], "slowdown_kmh": sp["slowdown_kmh"],
    }  # fmt: skip


def write_pilot(out: Path, spec: PilotSpec, entries: list[Entry], missing: list[str]) -> Path:
    """``OUT/pilot.csv`` and ``OUT/pilot.md``; returns the markdown's path."""
    rows = [_row(e, spec.scenarios) for e in entries]
    with open(out / "pilot.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    v = verdict(spec, entries)
    lines = [
        "# The pilot on validation data",
        "",
        f"Every entry's deployed actor on `fixed_scenarios({spec.scenarios}, "
        f"seed={spec.scenario_seed})`, on the id it trained on: validation scenarios, never "
        f"a reported set. The rule, written before the first pilot run: `{spec.rule}`. "
        f"Eligible: success >= {spec.min_success} % and time-outs <= {spec.max_timeouts} %; "
        "order: fewer crashes, then the larger slow-down near gaps (km/h, while the "
        "pedestrian is hidden), then the larger discounted return; the bar: the eligible "
        "baseline first in that order; an arm beats it with fewer crashes and success at "
        f"most {spec.success_margin} points below its.",
        "",
        "| entry | kind | crashes | crash % (95 % CI) | success % | time-out % | near pass % "
        "| discounted return | hidden, gap ahead km/h | slows near gaps by km/h |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['entry']} | {r['kind']} | {r['crashes']} | {r['crash_pct']:.2f} "
            f"({r['crash_lo']:.2f}–{r['crash_hi']:.2f}) | {r['success_pct']:.2f} "
            f"| {r['timeout_pct']:.2f} | {r['near_pass_pct']:.2f} "
            f"| {r['mean_discounted_return']:.2f} | {r['gap_kmh']:.1f} | {r['slowdown_kmh']:.1f} |"
        )
    lines += [
        "",
        f"- Order (eligible): {', '.join(v['order']) or 'none eligible'}",
        f"- The bar: {v['bar'] or 'no eligible baseline'}",
        f"- Beat the bar: {', '.join(v['beats']) or 'none'}",
    ]
    if missing:
        lines.append(f"- Not finished, not scored: {', '.join(missing)}")
        lines.append("- **Provisional**: the verdict holds once every entry above is scored")
    path = out / "pilot.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def score_pilot(study, spec: PilotSpec, log=print) -> Path:
    """Score ``study``'s finished runs and ``spec``'s baselines (module docs)."""
    from guidedrl.lock import is_finished

    if not spec.rule.is_file():
        raise ConfigError(
            f"[pilot] rule {spec.rule} not found: write the rule before the pilot is scored"
        )
    if spec.kind == "mujoco":
        return score_mujoco(study, spec)
    n, seed = spec.scenarios, spec.scenario_seed
    entries, missing = [], []
    for name, run in spec.baselines.items():
        if not is_finished(run):
            missing.append(f"{name} (baseline)")
            continue
        log(f"scoring baseline {name} ({run}) on {n} validation scenarios")
        v = validation(run, n, seed)
        entries.append(Entry(name, run, True, v["summary"], v["speeds"]))
    seeds = {r.algorithm: set() for r in study.runs}
    for r in study.runs:
        seeds[r.algorithm].add(r.seed)
    for r in study.runs:
        name = r.algorithm if len(seeds[r.algorithm]) == 1 else f"{r.algorithm}-seed{r.seed}"
        run = Path(r.config.run_dir)
        if not is_finished(run):
            missing.append(name)
            continue
        log(f"scoring {name} ({run}) on {n} validation scenarios")
        v = validation(run, n, seed)
        entries.append(Entry(name, run, False, v["summary"], v["speeds"]))
    study.out.mkdir(parents=True, exist_ok=True)
    return write_pilot(study.out, spec, entries, missing)


# --- a MuJoCo pilot: final returns against a report's best non-privileged row -------------


def best_row(table: Path, budget: int, bar: str) -> dict[str, tuple[str, float]]:
    """``{task: (row, final-return IQM)}`` of the best row of a report's ``table.csv``,
    partially observable, at ``budget`` steps, among those whose algorithm trains without
    the privileged state (``bar="non-privileged"``) or is not guided SAC (``"non-guided"``)."""
    from guidedrl.config.algorithms import ALGORITHMS

    best: dict[str, tuple[str, float]] = {}
    with open(table, newline="") as f:
        for r in csv.DictReader(f):
            row = ALGORITHMS.get(r["algo"])
            if row is None or r["observability"] != "partial":
                continue
            if row.privileged if bar == "non-privileged" else row.role == "guided":
                continue
            if int(r["budget"]) != budget or not r["iqm_final"]:
                continue
            value = float(r["iqm_final"])
            if r["task"] not in best or value > best[r["task"]][1]:
                best[r["task"]] = (r["algorithm"], value)
    return best


def _final_return(run: Path) -> float:
    with open(run / "progress.csv", newline="") as f:
        return float(list(csv.DictReader(f))[-1]["eval_return_mean"])


def mujoco_verdict(study, spec: PilotSpec):
    """``(rows, passed)``: per arm and task, the finished seeds' final returns, their IQM,
    the bar and the ratio; the arms at ``spec.ratio`` or more on every task with every
    seed finished."""
    import numpy as np

    from guidedrl.experiments.report.statistics import iqm
    from guidedrl.lock import is_finished

    bars = best_row(spec.bar_table, study.budget, spec.bar)
    finals: dict[str, dict[str, list[float]]] = {}
    wanted: dict[tuple[str, str], int] = {}  # each arm's own seeds on each task
    for r in study.runs:
        run = Path(r.config.run_dir)
        got = finals.setdefault(r.algorithm, {}).setdefault(r.task, [])
        wanted[r.algorithm, r.task] = wanted.get((r.algorithm, r.task), 0) + 1
        if is_finished(run):
            got.append(_final_return(run))
    arms = set(spec.bases) or set(finals)
    rows, passed = [], []
    for arm, tasks in finals.items():
        ok = arm in arms
        for task, got in tasks.items():
            name, bar = bars.get(task, ("none", float("nan")))
            value = float(iqm(np.asarray(got, float))) if got else float("nan")
            ratio = value / bar
            n = wanted[arm, task]
            ok = ok and len(got) == n and ratio >= spec.ratio
            rows.append((arm, task, len(got), got, value, name, bar, ratio, n))
        if ok:
            passed.append(arm)
    return rows, passed


def _role(row: str, bases: dict[str, str]) -> str:
    """A MuJoCo pilot's row as its table names it: an arm, an arm's base, or neither."""
    if not bases or row in bases:
        return row
    of = [arm for arm, base in bases.items() if base == row]
    return f"{row} (base of {', '.join(of)})" if of else f"{row} (not an arm)"


def score_mujoco(study, spec: PilotSpec) -> Path:
    """``OUT/pilot.md``: :func:`mujoco_verdict` as a table."""
    rows, passed = mujoco_verdict(study, spec)
    lines = [
        "# The pilot's MuJoCo stage",
        "",
        f"Each arm's final-return IQM over seeds {list(study.seeds)} at {study.budget:,} "
        f"steps against the best {spec.bar} row of `{spec.bar_table}` (the same budget); "
        f"an arm passes at a ratio >= {spec.ratio} on every task with every seed finished. "
        f"The rule: `{spec.rule}`.",
        "",
        f"| arm | task | seeds finished | final returns | IQM | best {spec.bar} row (IQM) "
        "| ratio |",
        "|---|---|---|---|---:|---|---:|",
    ]
    for arm, task, k, got, value, name, bar, ratio, n in rows:
        finals = " / ".join(f"{x:.0f}" for x in got) or "—"
        arm = _role(arm, spec.bases)
        iqm, rel = (f"{value:.1f}", f"{ratio:.2f}") if got else ("—", "—")  # none finished
        lines.append(
            f"| {arm} | {task} | {k}/{n} | {finals} | {iqm} | {name} ({bar:.1f}) | {rel} |"
        )
    lines += ["", f"- Pass: {', '.join(passed) or 'none'}"]
    study.out.mkdir(parents=True, exist_ok=True)
    with open(study.out / "pilot.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["arm", "task", "seeds_finished", "final_returns", "iqm", "bar_row", "bar",
                    "ratio", "passes"])  # fmt: skip
        for arm, task, k, got, value, name, bar, ratio, _ in rows:
            w.writerow([arm, task, k, " ".join(f"{x:.6g}" for x in got), value, name, bar,
                        ratio, arm in passed])  # fmt: skip
    path = study.out / "pilot.md"
    path.write_text("\n".join(lines) + "\n")
    return path

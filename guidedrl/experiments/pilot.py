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
"""

from __future__ import annotations

import csv
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from guidedrl.errors import ConfigError

PILOT_KEYS = {
    "rule": "rule",
    "scenarios": "scenarios",
    "scenario-seed": "scenario_seed",
    "min-success": "min_success",
    "max-timeouts": "max_timeouts",
    "success-margin": "success_margin",
    "baselines": "baselines",
}


@dataclass(frozen=True)
class PilotSpec:
    """A study file's ``[pilot]`` table (module docs)."""

    rule: Path
    scenarios: int = 5000
    scenario_seed: int = 1
    min_success: float = 98.0
    max_timeouts: float = 2.0
    success_margin: float = 0.5
    baselines: dict[str, Path] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.scenario_seed == 0:
            raise ConfigError(
                "[pilot] scenario-seed 0 is the reported test set: a pilot scores on "
                "validation scenarios of another seed"
            )
        if not isinstance(self.scenarios, int) or self.scenarios < 1:
            raise ConfigError(
                f"[pilot] scenarios must be a positive integer, got {self.scenarios!r}"
            )


def pilot_spec(path: str | Path) -> PilotSpec | None:
    """The ``[pilot]`` table of the study file at ``path`` (None without one); an
    unknown key is one line naming it."""
    data = tomllib.loads(Path(path).read_text()).get("pilot")
    if data is None:
        return None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: [pilot] must be a table")
    unknown = sorted(set(data) - set(PILOT_KEYS))
    if unknown:
        raise ConfigError(
            f"{path}: unknown [pilot] key {unknown[0]!r} (known: {', '.join(PILOT_KEYS)})"
        )
    fields = {PILOT_KEYS[k]: v for k, v in data.items()}
    fields["rule"] = Path(fields.get("rule", ""))
    fields["baselines"] = {k: Path(v) for k, v in fields.get("baselines", {}).items()}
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

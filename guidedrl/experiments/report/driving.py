"""The driving report: a study of the pedestrian-crossing task scored on fixed scenarios.

``guidedrl report --driving OUT [RUN ...]`` reads the studies whose output is ``OUT``
(the copy of each study file that ``guidedrl study`` keeps there, e.g.
``studies/driving-v2.toml`` and ``studies/imitation-gap.toml``; one row per algorithm and
observability, which one study file defines) and the run directories ``RUN`` (a row
each, beside the studies' rows: e.g. a pilot's seed), evaluates every finished run's
deployed control actor on the 1,000 fixed test scenarios
(seed 0) and on the collision-course suite, on the id it was trained on, and writes:

- ``table.md``: one row per algorithm and observability, mean ± std over its finished
  seeds, beside the scripted references (ttc-brake, cautious-ttc, keep-clear, cautious
  keep-clear, constant-speed) on the same task version and the original work's numbers;
  the crashes and successes pooled over seeds with 95 % Wilson intervals; training
  times; the speed while the pedestrian is hidden near and away from the gaps; the
  collision-course table;
- ``table.csv`` and ``collision_course.csv``: the two tables' rows;
- ``crashes.png`` and ``crashes.csv``: each learner's crash % on both scenario sets, by
  observability, with its pooled Wilson interval and its seed-level bootstrap interval;
- ``curves.png``: each row's evaluation return during training, by observability.

Evaluations are cached in each run's ``driving-eval/`` (``summary.json``,
``collision-course.json``, ``hidden-speeds.json``) for the scenarios and seed they were
computed on, so that a report of committed runs is a matter of seconds.
"""

from __future__ import annotations

import csv
import json
import math
import platform
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from guidedrl.config import ALWAYS_TUNED
from guidedrl.errors import GuidedRLError
from guidedrl.experiments.report.statistics import mean_ci, mean_difference_ci, wilson
from guidedrl.experiments.runs import last_progress_row
from guidedrl.lock import is_finished

METRICS = (
    ("success_pct", "success %"),
    ("crash_pct", "crash %"),
    ("mean_impact_speed_kmh", "impact km/h"),
    ("near_pass_pct", "near pass %"),
    ("timeout_pct", "time-out %"),
    ("offroad_pct", "off road %"),
    ("mean_time_to_goal_s", "time to goal s"),
    ("mean_discounted_return", "discounted return"),
)
# Guided SAC in the original work's Table 6.1 (1,000 trials, 10 seeds).
ORIGINAL = {
    "full": {"crash_pct": 1.2, "mean_impact_speed_kmh": 20.76, "near_pass_pct": 2.3},
    "partial": {"crash_pct": 1.8, "mean_impact_speed_kmh": 24.32, "near_pass_pct": 3.9},
}
SPEEDS = (
    ("gap_kmh", "hidden, gap < 25 m ahead: km/h"),
    ("open_kmh", "hidden, no gap ahead: km/h"),
    ("slowdown_kmh", "slows near gaps by km/h"),
)
SUITES = ("summary", "collision-course")  # the cache names of the two scenario sets


@dataclass
class Row:
    """An algorithm of a study on one observability, or a run reported beside the
    studies (:func:`beside_row`): its finished runs."""

    name: str  # "<algorithm>-<observability>", the row's name in every table
    observability: str
    env_id: str
    runs: list[Path] = field(default_factory=list)
    label: str = ""  # the name in a plot's legend (default: the name)
    algorithm: str = ""  # the study's row name (its colour in every figure)
    beside: bool = False  # a run reported beside the studies' rows

    def __post_init__(self):
        self.label = self.label or self.name
        self.algorithm = self.algorithm or self.name

    @property
    def config(self) -> dict:
        """Its first finished run's ``config.json`` ({} before any has finished)."""
        return json.loads((self.runs[0] / "config.json").read_text()) if self.runs else {}

    @property
    def algo(self) -> str:
        """The ``--algo`` its runs trained with ("" before any has finished)."""
        return self.config.get("algo", "")


def _studies(out: Path) -> list:
    from guidedrl.experiments.study_file import load_study

    copies = sorted(out.glob("*.toml")) if out.is_dir() else []
    if not copies:
        raise GuidedRLError(
            f"{out} is not the output of a study (it holds no study file; expected the "
            "copy that guidedrl study keeps there)"
        )
    return [load_study(copy, out=out) for copy in copies]


def study_rows(
    out: str | Path, beside: list | tuple = (), baselines: list | tuple = ()
) -> tuple[list[Row], list]:
    """The rows of every study whose output is ``out``, in each study file's order (the
    files by name); then the non-privileged rows of the studies whose output is each of
    ``baselines`` (those that never read the state: a study of new privileged designs
    beside the baselines it is compared with, without that output's own privileged rows
    of the same names); then one row for each finished run directory in ``beside`` (a
    run reported beside the study's rows, never pooled with them: e.g. a pilot's seed);
    and the studies (:class:`~guidedrl.experiments.study_file.Study`)."""
    out = Path(out)
    studies = _studies(out)
    base_studies = [s for b in baselines for s in _studies(Path(b))]
    rows: dict[tuple[str, str], Row] = {}
    origin: dict[tuple[str, str], Path] = {}
    for study, plain_only in [*((s, False) for s in studies), *((s, True) for s in base_studies)]:
        for run in row_runs(study, plain_only):
            key = (run.algorithm, run.observability)
            if origin.setdefault(key, study.path) != study.path:
                raise GuidedRLError(
                    f"{study.path}: algorithm {run.algorithm!r} ({run.observability}) is "
                    f"also in {origin[key]}; one row comes from one study file"
                )
            _check_driving(run.config.env, study.path)
            name = f"{run.algorithm}-{run.observability}"
            rows.setdefault(
                key, Row(name, run.observability, run.config.env, algorithm=run.algorithm)
            )
            if is_finished(run.config.run_dir):
                rows[key].runs.append(Path(run.config.run_dir))
    extra = [beside_row(run) for run in beside]
    return [*rows.values(), *extra], [*studies, *base_studies]


def row_runs(study, plain_only: bool) -> list:
    """The study's runs that its rows hold: all of them, or with ``plain_only`` (a
    ``--baselines`` study) only those that never read the state."""
    from guidedrl.experiments.report.cells import run_role

    if not plain_only:
        return list(study.runs)
    return [r for r in study.runs if run_role(r.config.to_dict()) == "baseline"]


def _check_driving(env: str, where: Path | str) -> None:
    from guidedrl.envs.driving.register import DRIVING_IDS

    if env not in DRIVING_IDS:
        raise GuidedRLError(f"{where}: {env} is not a pedestrian-crossing id")


def beside_row(run: str | Path) -> Row:
    """A finished run directory's own row, named after its parent directory (the
    algorithm's), its observability and the run itself: ``tgrl-partial (…/tgrl/seed0)``."""
    from guidedrl.envs.driving.register import observability_and_version

    run = Path(run)
    if not is_finished(run) or not (run / "config.json").is_file():
        raise GuidedRLError(
            f"{run} is not a finished run directory (no config.json or policy.safetensors)"
        )
    env = json.loads((run / "config.json").read_text()).get("env", "")
    _check_driving(env, run / "config.json")
    obs = observability_and_version(env)[0]
    algorithm = f"{run.parent.name}-{obs}"
    label = f"{algorithm} {run.name}, beside"
    return Row(f"{algorithm} ({run})", obs, env, [run], label, run.parent.name, beside=True)


def cached(run: Path, name: str, key: str, scenarios: list, seed: int, compute: Callable):
    """``compute(actor, env id)`` of the run's deployed actor on the id it was trained on,
    cached under ``key`` in ``run/driving-eval/NAME.json`` for these scenarios and seed."""
    cache = run / "driving-eval" / f"{name}.json"
    if cache.is_file():
        saved = json.loads(cache.read_text())
        if saved.get("scenarios") == len(scenarios) and saved.get("seed") == seed:
            return saved[key]
    from guidedrl.driving_policy import load_driving_policy

    _, actor, trained_on = load_driving_policy(str(run))
    value = compute(actor, trained_on)
    cache.parent.mkdir(exist_ok=True)
    cache.write_text(json.dumps({"scenarios": len(scenarios), "seed": seed, key: value}))
    return value


def evaluate_run(run: Path, scenarios: list, seed: int, suite: str = "summary") -> dict:
    """The run's summary on ``scenarios``, cached in ``run/driving-eval/SUITE.json``."""
    from guidedrl.envs.driving import evaluate_driving

    def summary(actor, env_id):
        return evaluate_driving(actor, scenarios, env_id=env_id, seed=seed)[1]

    return cached(run, suite, "summary", scenarios, seed, summary)


def hidden_speeds(policy, env_id: str, scenarios: list, seed: int = 0) -> dict[str, float]:
    """Mean speed (km/h) of ``policy`` at its decisions while the pedestrian is not seen:
    with a spawn gap less than 25 m ahead (where a hidden pedestrian may step out) and
    with none; their difference is how much it slows for what it cannot see. ``seed``
    fixes the episodes' sensor noise, as in :func:`evaluate_driving`."""
    from guidedrl.envs.driving import evaluate_driving
    from guidedrl.envs.driving.observation import raw_observation
    from guidedrl.envs.driving.policies import near_gap

    seen = {True: [], False: []}

    class Probe:  # the policy, recording what it is given
        def reset(self):
            getattr(policy, "reset", lambda: None)()

        def __call__(self, obs):
            raw = raw_observation(obs)
            if raw[9] < 0.5:
                seen[near_gap(float(raw[0]))].append(3.6 * float(raw[2]))
            return policy(obs)

    if hasattr(policy, "observe_reward"):
        Probe.observe_reward = lambda self, r: policy.observe_reward(r)
    evaluate_driving(Probe(), scenarios, env_id=env_id, seed=seed)
    gap, open_road = float(np.mean(seen[True])), float(np.mean(seen[False]))
    return {"gap_kmh": gap, "open_kmh": open_road, "slowdown_kmh": open_road - gap}


def cached_hidden_speeds(run: Path, scenarios: list) -> dict[str, float]:
    """:func:`hidden_speeds` of a run, cached in ``run/driving-eval/hidden-speeds.json``."""

    def speeds(actor, env_id):
        return hidden_speeds(actor, env_id, scenarios)

    return cached(run, "hidden-speeds", "speeds", scenarios, 0, speeds)


def fmt(values: list[float]) -> str:
    """One value to one decimal, or mean ± std (ddof 0) of several; NaNs left out."""
    vals = [v for v in values if not math.isnan(v)]
    if not vals:
        return "-"
    if len(vals) == 1:
        return f"{vals[0]:.1f}"
    return f"{np.mean(vals):.1f} ± {np.std(vals):.1f}"


def reference_rows(version: str, scenarios: list) -> list[tuple]:
    """Table rows ``(policy, observability, 1, {metric: text})`` of the scripted
    references on both observabilities of task ``version``."""
    from guidedrl.envs.driving import evaluate_driving
    from guidedrl.envs.driving.policies import constant_speed, reference_policies
    from guidedrl.envs.driving.register import driving_task_id, task_spec

    task = task_spec(driving_task_id("full", version))[0]  # the action map the controllers use
    out = []
    for ref, policy in (*reference_policies(task).items(), ("constant-speed", constant_speed)):
        for obs in ("full", "partial"):
            _, s = evaluate_driving(policy, scenarios, env_id=driving_task_id(obs, version), seed=0)
            out.append((ref, obs, 1, {k: fmt([s[k]]) for k, _ in METRICS}))
    return out


def learned_rows(rows: list[Row], scenarios: list, suite: str) -> list[tuple]:
    """Table rows ``(name, observability, seeds, {metric: text})`` of the study's rows,
    mean ± std over their finished seeds (``suite``: the cache the summaries are in)."""
    out = []
    for row in rows:
        if not row.runs:
            blank = {k: "not run yet" if k == "success_pct" else "" for k, _ in METRICS}
            out.append((row.name, row.observability, 0, blank))
            continue
        sums = [evaluate_run(r, scenarios, 0, suite) for r in row.runs]
        cells = {k: fmt([s[k] for s in sums]) for k, _ in METRICS}
        out.append((row.name, row.observability, len(row.runs), cells))
    return out


def suite_rows(rows: list[Row], version: str, scenarios: list, suite: str) -> list[tuple]:
    """The references on both observabilities of ``version``, then the study's rows."""
    return reference_rows(version, scenarios) + learned_rows(rows, scenarios, suite)


def pooled(summaries: list[dict], key: str, per_run: int) -> tuple[int, int, float, float]:
    """A rate (``key``, in percent) pooled over runs of ``per_run`` episodes each: the
    count of events, the episodes, and the 95 % Wilson interval in percent."""
    n = per_run * len(summaries)
    k = round(sum(s[key] for s in summaries) * per_run / 100)
    lo, hi = wilson(k, n)
    return k, n, lo, hi


def pooled_lines(rows: list[Row], scenarios: list) -> list[str]:
    """Crashes and successes of each row pooled over its finished seeds, with 95 % Wilson
    intervals: whether two rows' crash rates differ by more than chance."""
    lines = [
        "| run | seeds | episodes | crashes | crash % (95 % CI) | successes "
        "| success % (95 % CI) |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if not row.runs:
            continue
        sums = [evaluate_run(r, scenarios, 0) for r in row.runs]
        cells = [row.name, str(len(row.runs)), f"{len(scenarios) * len(row.runs):,}"]
        for key in ("crash_pct", "success_pct"):
            k, n, lo, hi = pooled(sums, key, len(scenarios))
            cells += [str(k), f"{100 * k / n:.2f} ({lo:.2f}–{hi:.2f})"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


SECOND_TEST_SEED = 44
"""The scenario seed of the second test set (issue 44; results/privileged-targets/RULE.md):
one that no table or choice had used when it was chosen."""


def second_test_lines(rows: list[Row], n: int) -> list[str]:
    """Each learned row's crashes on the second test set, ``fixed_scenarios(n, seed=44)``
    with the episodes' sensor noise of seed 44 (cached in each run's
    ``driving-eval/second-test.json``): pooled over its seeds with the 95 % Wilson
    interval, and the seed-level 95 % bootstrap interval of the seeds' crash rates."""
    from guidedrl.envs.driving import fixed_scenarios

    scenarios = fixed_scenarios(n, SECOND_TEST_SEED)
    lines = [
        "| run | seeds | episodes | crashes | crash % pooled (95 % Wilson) "
        "| crash % over seeds (95 % seed bootstrap) | success % |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if not row.runs:
            continue
        sums = [evaluate_run(r, scenarios, SECOND_TEST_SEED, "second-test") for r in row.runs]
        k, episodes, lo, hi = pooled(sums, "crash_pct", n)
        mean, blo, bhi = mean_ci(np.array([s["crash_pct"] for s in sums]))
        seeds = f"{mean:.2f} ({blo:.2f}–{bhi:.2f})" if len(sums) > 1 else f"{mean:.2f}"
        success = float(np.mean([s["success_pct"] for s in sums]))
        lines.append(
            f"| {row.name} | {len(row.runs)} | {episodes:,} | {k} "
            f"| {100 * k / episodes:.2f} ({lo:.2f}–{hi:.2f}) | {seeds} | {success:.2f} |"
        )
    return lines


def second_test_section(rows: list[Row], n: int) -> list[str]:
    """The report's section of :func:`second_test_lines`."""
    return [
        f"## The second test set ({n:,} scenarios of seed {SECOND_TEST_SEED})",
        "",
        f"`fixed_scenarios({n}, seed={SECOND_TEST_SEED})`, drawn with a seed no table or "
        "choice had used, so that a difference of a few tenths of a point in crash rate "
        "can be told from noise; the seed bootstrap resamples the seeds.",
        "",
        *second_test_lines(rows, n),
        "",
    ]


def target_pairs(rows: list[Row]) -> list[tuple[Row, Row | None]]:
    """Each finished row with a belief head or a distilled student, and its own base:
    the finished row of the same observability whose configuration is the same without
    it (:func:`~guidedrl.experiments.report.cells.is_own_base`); None where none is."""
    from guidedrl.experiments.report.cells import is_own_base, is_target_arm

    done = [(r, r.config) for r in rows if r.runs]  # each row's config.json read once
    pairs = []
    for arm, a in ((r, c) for r, c in done if is_target_arm(c)):
        base = next(
            (b for b, c in done if b is not arm and b.observability == arm.observability
             and is_own_base(a, c)),
            None,
        )  # fmt: skip
        pairs.append((arm, base))
    return pairs


def target_section(rows: list[Row], fixed: list, second_test: int = 0) -> list[str]:
    """``## The state as a learning target, beside its own base`` (issue 44, item 5):
    each design's crash % against its own base's on the fixed test scenarios, the
    collision course and (when scored) the second test set — the mean over seeds (equal
    to the pooled rate: every seed has the same episodes) and the difference with its
    seed-level 95 % bootstrap interval (each row's seeds resampled on their own)."""
    from guidedrl.envs.driving import collision_course_scenarios, fixed_scenarios

    pairs = target_pairs(rows)
    if not pairs:
        return []
    sets = [("test", fixed, 0, "summary"), ("collision course", collision_course_scenarios(), 0,
            "collision-course")]  # fmt: skip
    if second_test:
        sets.append(
            ("second test", fixed_scenarios(second_test, SECOND_TEST_SEED), SECOND_TEST_SEED,
             "second-test")
        )  # fmt: skip
    lines = [
        "## The state as a learning target, beside its own base",
        "",
        "Each row with a belief head or a distilled student against its own base (the row "
        "of the same observability whose flags are the same without it): crash % over "
        "seeds on each scenario set and the difference Δ = row − base with its seed-level "
        "95 % bootstrap interval (each row's seeds resampled on their own; an interval "
        "wholly below 0: fewer crashes than its base beyond the seeds' spread).",
        "",
        "| row | base | scenarios | seeds | crash % | base's | Δ crash % (95 % seed bootstrap) "
        "| success % | base's |",
        "|---|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for arm, base in pairs:
        if base is None:
            lines.append(f"| {arm.name} | not in this report | | | | | | | |")
            continue
        for name, scenarios, seed, suite in sets:
            a = [evaluate_run(r, scenarios, seed, suite) for r in arm.runs]
            b = [evaluate_run(r, scenarios, seed, suite) for r in base.runs]
            ca, cb = (np.array([x["crash_pct"] for x in v]) for v in (a, b))
            d, lo, hi = mean_difference_ci(ca, cb)
            delta = f"{d:+.2f} ({lo:+.2f} to {hi:+.2f})" if not math.isnan(lo) else f"{d:+.2f}"
            sa, sb = (float(np.mean([x["success_pct"] for x in v])) for v in (a, b))
            lines.append(
                f"| {arm.name} | {base.name} | {name} ({len(scenarios):,}) | {len(a)} / "
                f"{len(b)} | {ca.mean():.2f} | {cb.mean():.2f} | {delta} | {sa:.2f} | "
                f"{sb:.2f} |"
            )
    return [*lines, ""]


def speed_lines(rows: list[Row], version: str, scenarios: list) -> list[str]:
    """The partially observable rows' speeds while the pedestrian is hidden, references
    first: does a policy slow where it cannot see?"""
    from guidedrl.envs.driving.policies import reference_policies
    from guidedrl.envs.driving.register import driving_task_id, task_spec

    env_id = driving_task_id("partial", version)
    lines = [
        "| policy | seeds | " + " | ".join(h for _, h in SPEEDS) + " |",
        "|---|---|" + "---|" * len(SPEEDS),
    ]
    for ref, policy in reference_policies(task_spec(env_id)[0]).items():
        sp = hidden_speeds(policy, env_id, scenarios)
        lines.append(f"| {ref} | 1 | " + " | ".join(fmt([sp[k]]) for k, _ in SPEEDS) + " |")
    for row in rows:
        if row.observability != "partial" or not row.runs:
            continue
        sps = [cached_hidden_speeds(r, scenarios) for r in row.runs]
        cells = " | ".join(fmt([sp[k] for sp in sps]) for k, _ in SPEEDS)
        lines.append(f"| {row.name} | {len(row.runs)} | {cells} |")
    return lines


def run_time(run: Path) -> tuple[float, int, int]:
    """(training seconds, episodes, steps) from the run's last progress row."""
    last = last_progress_row(run)
    return float(last["time_elapsed"]), int(last["episodes"]), int(last["step"])


def markdown(rows: list) -> list[str]:
    head = "| policy | observability | seeds | " + " | ".join(h for _, h in METRICS) + " |"
    lines = [head, "|" + "---|" * (3 + len(METRICS))]
    return lines + [
        f"| {n} | {o} | {s} | " + " | ".join(c[k] for k, _ in METRICS) + " |" for n, o, s, c in rows
    ]


def write_csv(rows: list, path: Path) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["policy", "observability", "seeds", *(k for k, _ in METRICS)])
        for n, o, s, c in rows:
            w.writerow([n, o, s, *(c[k] for k, _ in METRICS)])
    return path


def crash_rates(rows: list[Row], scenarios: list, suite: str = "summary") -> list:
    """Each finished row's crash % per seed on ``scenarios`` (``suite``: the cache)."""
    from guidedrl.experiments.report.driving_figures import Crashes

    return [
        Crashes(
            row,
            suite,
            [evaluate_run(r, scenarios, 0, suite)["crash_pct"] for r in row.runs],
            len(scenarios),
        )
        for row in rows
        if row.runs
    ]


CRASHES_NOTE = (
    "`crashes.png` draws each learner's crash % by observability, on these scenarios and "
    "on the collision course: pooled with its 95 % Wilson interval (thick bar), and a "
    "seed-level 95 % percentile-bootstrap interval (thin bar: the seeds' crash rates "
    "resampled, since a seed's episodes are not independent draws of the method; none "
    "for one seed); its numbers are in `crashes.csv`."
)


def write_figures(rows: list[Row], fixed: list, report: Path) -> list[Path]:
    """``crashes.png`` and ``crashes.csv`` (the fixed test scenarios, then the collision
    course) and ``curves.png`` in ``report``."""
    from guidedrl.envs.driving import collision_course_scenarios
    from guidedrl.experiments.report.driving_figures import (
        plot_crashes,
        plot_driving_curves,
        write_crash_csv,
    )

    course = collision_course_scenarios()
    crashes = [
        (f"{len(fixed):,} fixed test scenarios (seed 0)", crash_rates(rows, fixed)),
        (
            f"collision course ({len(course)} scenarios)",
            crash_rates(rows, course, "collision-course"),
        ),
    ]
    return [
        plot_crashes(crashes, report / "crashes.png"),
        write_crash_csv(crashes, report / "crashes.csv"),
        plot_driving_curves(rows, report / "curves.png"),
    ]


def timing_lines(rows: list[Row]) -> list[str]:
    """Each run's training time and budget; a distilled student's with its teacher's
    steps and the method's total (issue 44: the teacher is part of the cost)."""
    from guidedrl.experiments.runs import read_run

    lines = []
    for row in rows:
        for r in row.runs:
            t, e, st = run_time(r)
            teacher = read_run(r).teacher_steps
            also = f"; + {teacher:,} of its teacher = {st + teacher:,} in all" if teacher else ""
            lines.append(
                f"- `{row.name}`: {t / 60:.0f} min for {e:,} episodes ({st:,} decisions{also})"
            )
    return lines or ["- none finished yet"]


def health_lines(rows: list[Row]) -> list[str]:
    """``## Run health`` of the rows' finished runs (:mod:`guidedrl.experiments.health`)."""
    from guidedrl.experiments.health import findings, section
    from guidedrl.experiments.report.collection import shown
    from guidedrl.experiments.runs import read_run

    runs = [run for row in rows for run in row.runs]
    checked = [(shown(run), findings(read_run(run))) for run in runs]
    return section([(name, f) for name, f in checked if f], len(runs))


def _span(seeds: list[int]) -> str:
    return f"{seeds[0]}–{seeds[-1]}" if len(seeds) > 1 else f"{seeds[0]}"


def _header(studies: list, beside: int, version: str, n: int, command: str) -> list[str]:
    out = studies[0].out  # the reported studies' (a --baselines study has its own)
    runs = [r for study in studies for r in row_runs(study, study.out != out)]
    if len(studies) == 1:
        seeds = f"seeds {_span(studies[0].seeds)}"
    else:
        seeds = "seeds " + ", ".join(f"{_span(s.seeds)} ({s.path.name})" for s in studies)
    episodes = {r.config.episodes for r in runs}
    budget = f"{episodes.pop():,} episodes per run" if len(episodes) == 1 else "episodes vary"
    tuned = all(r.config.sac.tune_alpha or r.config.algo in ALWAYS_TUNED for r in runs)
    lines = [
        f"# Pedestrian crossing {version}: {n} fixed test scenarios (seed 0)",
        "",
        f"Command: `{command}`  ",
        f"Training: {budget} (the original's budget), {seeds}"
        + (", tuned temperatures" if tuned else "")
        + ", every other flag at its default.  ",
    ]
    if beside:
        which = "The last learned row" if beside == 1 else f"The last {beside} learned rows"
        lines.append(
            f"{which} of each table: one run each, named with its directory, reported "
            "beside the study's rows and never pooled with them.  "
        )
    return [
        *lines,
        f"Machine: {platform.machine()}, 2 cores, one XLA thread per run.  ",
        "Learned rows: mean ± std over the finished seeds (column *seeds*); reference "
        "controllers are deterministic given the scenarios.",
        "",
    ]


def _baselines_line(baselines: list | tuple) -> list[str]:
    if not baselines:
        return []
    where = ", ".join(f"`{b}`" for b in baselines)
    return [
        f"Beside them, the non-privileged rows of {where} (named with `--baselines`: its "
        "rows that read the state are left out).",
        "",
    ]


def make_driving_report(
    out: str | Path,
    report_dir: str | Path,
    *,
    scenarios: int = 1000,
    command: str = "",
    beside: list | tuple = (),
    second_test: int = 0,
    baselines: list | tuple = (),
) -> list[Path]:
    """Write the driving report of the studies whose output is ``out``, of the
    non-privileged rows of the studies whose output is each of ``baselines``, and of the
    run directories ``beside`` (a row each, after the studies' rows), into
    ``report_dir``; returns the paths of ``table.md``, ``table.csv``,
    ``collision_course.csv``, ``crashes.png``, ``crashes.csv`` and ``curves.png``."""
    from guidedrl.envs.driving import collision_course_scenarios, fixed_scenarios
    from guidedrl.envs.driving.register import observability_and_version

    rows, studies = study_rows(out, beside, baselines)
    versions = {observability_and_version(row.env_id)[1] for row in rows}
    if len(versions) != 1:
        raise GuidedRLError(
            f"{out}: one report covers one task version, got {', '.join(sorted(versions))}"
        )
    version = versions.pop()
    fixed = fixed_scenarios(scenarios, 0)
    table = suite_rows(rows, version, fixed, "summary")
    for obs, ref in ORIGINAL.items():
        table.append(("original guided SAC", obs, 10, {k: f"{ref.get(k, '')}" for k, _ in METRICS}))
    course = suite_rows(rows, version, collision_course_scenarios(), "collision-course")
    text = [
        *_header(studies, len(beside), version, scenarios, command),
        *_baselines_line(baselines),
        *markdown(table),
        "",
        "Pooled over seeds (every episode of every finished seed; intervals that do not "
        "overlap mark a difference beyond chance, overlapping ones do not rule one out):",
        "",
        *pooled_lines(rows, fixed),
        "",
        CRASHES_NOTE,
        "",
        "Training time of each finished run:",
        "",
        *timing_lines(rows),
        *health_lines(rows),
        "",
        "## Slowing where the pedestrian may be hidden (partially observable)",
        "",
        "Mean speed at the decisions of the same scenarios while the pedestrian is not "
        "seen, with a spawn gap between the parked cars less than 25 m ahead and with none: "
        "only a car that has slowed past an occluded gap can stop for a late pedestrian.",
        "",
        *speed_lines(rows, version, fixed),
        "",
        "## Collision course (`collision_course.csv`)",
        "",
        f"The {len(collision_course_scenarios())} AEB-style scenarios of "
        "`guidedrl eval-driving --suite collision-course`: a "
        "pedestrian steps out from behind the parked cars on a collision course (a car "
        "holding its speed reaches the crossing line when the pedestrian reaches the lane "
        "centre), car 10–70 km/h, pedestrian 1.4 / 2.5 / 4.0 m/s, both kerbs. Outside the "
        "training distribution on purpose; the same runs, no retraining.",
        "",
        *markdown(course),
        "",
    ]
    if second_test:
        text += second_test_section(rows, second_test)
    text += target_section(rows, fixed, second_test)
    report = Path(report_dir)
    report.mkdir(parents=True, exist_ok=True)
    (report / "table.md").write_text("\n".join(text))
    return [
        report / "table.md",
        write_csv(table, report / "table.csv"),
        write_csv(course, report / "collision_course.csv"),
        *write_figures(rows, fixed, report),
    ]

"""The imitation-gap pilot of issue 26: one driving run per arm, scored on validation data.

Trains each arm (``ARMS``: flags of ``--algo guided-sac``) on
``guidedrl/PedestrianCrossing-PO-v2``, seed 0, for 10,000 episodes through the study
runner (finished runs are skipped, interrupted ones resume from their last checkpoint),
then scores every finished arm on the **5,000 validation scenarios** of seed 1
(``fixed_scenarios(5000, 1)``; never the 1,000 test scenarios of seed 0) and writes
``results/driving/v2/pilot/validation.md`` with the verdict of the rule written down
before the pilot ran (``results/driving/v2/pilot/RULE.md``). The ``published`` arm is the
committed run of the published setting, not retrained.

    python scripts/imitation_pilot.py --workers 2                  # train, then score
    python scripts/imitation_pilot.py --only imitation-none,critic-history
    python scripts/imitation_pilot.py --eval-only                  # score what is finished
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import shlex
import sys
from pathlib import Path

import numpy as np

from guidedrl.experiments.report.statistics import wilson

OUT = Path("results/driving/v2/pilot")
# The published setting's seed 0 of the driving result set (studies/driving-v2.toml; it
# lived in results/driving/v2/runs/guided-sac-partial/seed0 until the set became a study).
PUBLISHED_RUN = Path(
    "results/driving/v2/study/guidedrl-PedestrianCrossing-PO-v2-partial/guided-sac/seed0"
)
STEP_CAP = 2_000_000  # the 10,000-episode preset ends every run long before this
ENV = "guidedrl/PedestrianCrossing-PO-v2"
VALIDATION = (5000, 1)  # (scenarios, seed): the validation set of RULE.md
GUIDE_DECAY = {"schedule": "guide-prob", "guide_prob": 0.5, "guide_prob_final": 0.1}
GUIDE_DECAY |= {"guide_prob_decay": 0.5}
ARMS: dict[str, dict | None] = {  # name: GuidedSACConfig fields (None: the committed run)
    "published": None,
    "imitation-none": {"imitation": "none"},
    "critic-history": {"critic_input": "history"},
    "advisor": {"imitation_weighting": "advisor"},
    "cosil": {"imitation_target": 0.1},  # the value --imitation-target documents
    "gpo": {"guide_trust_region": 0.2},  # GPO's code's eps
    "guide-decay": GUIDE_DECAY,
    # BEST = cosil by RULE.md's fallback (session 13: no imitation arm eligible; cosil the
    # only one with success >= 97 %), with the cap its restart runs under (RULE.md's note)
    "guide-decay+cosil": GUIDE_DECAY | {"imitation_target": 0.1},
    # Only if no other arm meets the driving targets on validation (RULE.md, session 14)
    "tgrl": {"tgrl": True},
    # The memory hypothesis of the diagnosis (README.md; RULE.md, session 14): a history of
    # 16 decisions (3.2 s) outlasts every hesitation of 0.5-3.0 s
    "gpo+history-16": {"guide_trust_region": 0.2, "history": 16},
    "history-16": {"history": 16},  # the memory alone (RULE.md's note of session 15)
}
TRAIN_FIELDS = ("history",)  # TrainConfig fields an arm may set; the rest are GuidedSACConfig's
IMITATION_ARMS = ("imitation-none", "advisor", "cosil", "gpo")  # candidates for BEST
CONDITIONAL_ARMS = ("tgrl",)  # ordered only if no other arm meets the targets


def meets_targets(summary: dict) -> bool:
    """Issue 26's driving targets read on the validation scenarios (RULE.md, session 14)."""
    return (
        summary["crash_pct"] <= 0.6
        and summary["success_pct"] >= 98.5
        and summary["timeout_pct"] <= 2.0
    )


def configs(arms: dict[str, dict | None]) -> dict[str, object]:
    from guidedrl.config import GuidedSACConfig, SACConfig, TrainConfig

    return {
        name: TrainConfig(
            algo="guided-sac",
            env=ENV,
            steps=STEP_CAP,
            seed=0,
            out=str(OUT / "runs" / name / "seed0"),
            progress=False,
            sac=SACConfig(tune_alpha=True),
            guided=GuidedSACConfig(**{k: v for k, v in arm.items() if k not in TRAIN_FIELDS}),
            **{k: v for k, v in arm.items() if k in TRAIN_FIELDS},
        )
        for name, arm in arms.items()
        if arm is not None
    }


def validation(run: Path) -> dict:
    """The run's summary and hidden-pedestrian speeds on the validation scenarios, cached
    in ``run/driving-eval/validation.json`` (the pilot feature's scorer)."""
    from guidedrl.experiments.pilot import validation as scored

    return scored(run, *VALIDATION)


def verdict(scores: dict[str, dict]) -> list[str]:
    """RULE.md's stage-1 order and the arms that beat the published setting."""
    n = VALIDATION[0]

    def crashes(name):
        return round(scores[name]["summary"]["crash_pct"] * n / 100)

    def eligible(name):
        s = scores[name]["summary"]
        return s["success_pct"] >= 98.0 and s["timeout_pct"] <= 2.0

    def key(name):
        s = scores[name]
        return (
            crashes(name),
            -s["speeds"]["slowdown_kmh"],
            -s["summary"]["mean_discounted_return"],
        )

    met = [
        a
        for a in scores
        if a not in (*CONDITIONAL_ARMS, "published") and meets_targets(scores[a]["summary"])
    ]
    lines = []
    if met:
        held = [a for a in CONDITIONAL_ARMS if a in scores]
        scores = {a: sc for a, sc in scores.items() if a not in CONDITIONAL_ARMS}
        if held:
            lines.append(
                f"{', '.join(met)} meet the targets on validation: {', '.join(held)} "
                "is not ordered (RULE.md, session 14)"
            )
    order = sorted((a for a in scores if eligible(a)), key=key)
    lines.insert(0, "Stage-1 order (eligible arms): " + (", ".join(order) or "none eligible"))
    if "published" in scores:
        pub = scores["published"]["summary"]
        beats = [
            a
            for a in order
            if a != "published"
            and crashes(a) < crashes("published")
            and scores[a]["summary"]["success_pct"] >= pub["success_pct"] - 0.5
        ]
        lines.append("Beat the published setting: " + (", ".join(beats) or "none"))
    lines.append(best_line(scores, order, crashes))
    return lines


def best_line(scores: dict[str, dict], order: list[str], crashes) -> str:
    """RULE.md's BEST: the stage-1 winner among the four imitation arms, once all four
    are scored; without an eligible one, the fewest crashes among success >= 97 %."""
    missing = [a for a in IMITATION_ARMS if a not in scores]
    if missing:
        return f"BEST imitation remedy: not yet ({', '.join(missing)} unfinished)"
    eligible = [a for a in order if a in IMITATION_ARMS]
    if eligible:
        return f"BEST imitation remedy: {eligible[0]} (the first eligible in stage-1 order)"
    fallback = [a for a in IMITATION_ARMS if scores[a]["summary"]["success_pct"] >= 97.0]
    if not fallback:
        return "BEST imitation remedy: none (no imitation arm eligible or with success >= 97 %)"
    best = min(fallback, key=crashes)
    return (
        f"BEST imitation remedy: {best} (no imitation arm is eligible; RULE.md's fallback, "
        "the fewest validation crashes among those with success >= 97 %)"
    )


def table(scores: dict[str, dict]) -> list[str]:
    n = VALIDATION[0]
    lines = [
        "| arm | crashes | crash % (95 % CI) | success % | time-out % | near pass % "
        "| discounted return | hidden, gap ahead km/h | slows near gaps by km/h |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, sc in scores.items():
        s, sp = sc["summary"], sc["speeds"]
        k = round(s["crash_pct"] * n / 100)
        lo, hi = wilson(k, n)
        lines.append(
            f"| {name} | {k} | {s['crash_pct']:.2f} ({lo:.2f}–{hi:.2f}) | {s['success_pct']:.2f} "
            f"| {s['timeout_pct']:.2f} | {s['near_pass_pct']:.2f} "
            f"| {s['mean_discounted_return']:.2f} | {sp['gap_kmh']:.1f} "
            f"| {sp['slowdown_kmh']:.1f} |"
        )
    return lines


STAGE2_OUT = Path("results/pomdp/pilots/imitation")  # guidedrl study studies/imitation-pilot.toml
STAGE2_TASKS = ("HalfCheetah", "Walker2d")
STAGE2_SEEDS = (100, 101, 102)
POMDP_REPORT = Path("results/pomdp/report/table.csv")


def best_baselines(report: Path = POMDP_REPORT) -> dict[str, tuple[str, float]]:
    """RULE.md's stage-2 bar per task: the best non-guided partially observable row at
    100,000 steps by final-return IQM, as ``(algorithm, IQM)``."""
    best: dict[str, tuple[str, float]] = {}
    with open(report, newline="") as f:
        for r in csv.DictReader(f):
            if (
                r["task"] not in STAGE2_TASKS
                or (r["observability"], r["budget"]) != ("partial", "100000")
                or r["algo"] == "guided-sac"
            ):
                continue
            if r["task"] not in best or float(r["iqm_final"]) > best[r["task"]][1]:
                best[r["task"]] = (r["algorithm"], float(r["iqm_final"]))
    return best


def final_return(run: Path) -> float:
    """The last deterministic evaluation's mean return of a finished run."""
    with open(run / "progress.csv", newline="") as f:
        return float(list(csv.DictReader(f))[-1]["eval_return_mean"])


def stage2(finals: dict[str, dict[str, list[float]]], best: dict[str, tuple[str, float]]):
    """RULE.md's stage 2: per arm and task, the IQM of the final returns over the pilot
    seeds against the best baseline's; an arm passes at a ratio >= 0.95 on both tasks,
    with every seed finished. Returns the table's lines and the arms that pass."""
    from guidedrl.experiments.report.statistics import iqm

    lines = [
        "| arm | task | seeds finished | final returns | IQM | best baseline (IQM) | ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    passed = []
    for arm, tasks in finals.items():
        ok = True
        for task in STAGE2_TASKS:
            got = tasks.get(task, [])
            name, bar = best[task]
            done = len(got) == len(STAGE2_SEEDS)
            value = float(iqm(np.asarray(got, float))) if got else float("nan")
            ratio = value / bar
            ok = ok and done and ratio >= 0.95
            lines.append(
                f"| {arm} | {task} | {len(got)}/{len(STAGE2_SEEDS)} "
                f"| {' / '.join(f'{x:.0f}' for x in got) or '—'} | {value:.1f} "
                f"| {name} ({bar:.1f}) | {ratio:.2f} |"
            )
        if ok:
            passed.append(arm)
    return lines, passed


def score_stage2(arms: list[str]) -> None:
    from guidedrl.lock import is_finished

    finals = {}
    for arm in arms:
        finals[arm] = {}
        for task in STAGE2_TASKS:
            runs = [STAGE2_OUT / f"{task}-partial" / arm / f"seed{k}" for k in STAGE2_SEEDS]
            finals[arm][task] = [final_return(r) for r in runs if is_finished(r)]
    lines, passed = stage2(finals, best_baselines())
    text = [
        "# Imitation-gap pilot, stage 2: MuJoCo (RULE.md)",
        "",
        "Training: `guidedrl study studies/imitation-pilot.toml --out results/pomdp/pilots/"
        "imitation --workers 1`, 100,000 steps, pilot seeds 100–102, every other flag as in "
        "`results/pomdp`.  ",
        f"Scored by: `python scripts/imitation_pilot.py --stage-2` on {platform.machine()}, "
        f"{os.cpu_count()} cores. Bar: the best non-guided row of `{POMDP_REPORT}` by "
        "final-return IQM; an arm passes at a ratio >= 0.95 on both tasks.",
        "",
        *lines,
        "",
        "Pass stage 2: " + (", ".join(passed) or "none"),
        "",
    ]
    STAGE2_OUT.mkdir(parents=True, exist_ok=True)
    (STAGE2_OUT / "stage2.md").write_text("\n".join(text))
    print("\n".join(text))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--only", default=None, help="comma-separated arms to train")
    p.add_argument("--eval-only", action="store_true", help="skip training; score only")
    p.add_argument(
        "--stage-2",
        action="store_true",
        help="score stage 2 (the MuJoCo runs of studies/imitation-pilot.toml) only",
    )
    a = p.parse_args(argv)
    if a.stage_2:
        import tomllib

        study = tomllib.loads(Path("studies/imitation-pilot.toml").read_text())
        return score_stage2(list(study["algorithms"]))
    if a.workers < 1:
        p.error(f"--workers must be >= 1, got {a.workers}")
    only = a.only.split(",") if a.only else [n for n, arm in ARMS.items() if arm is not None]
    unknown = [n for n in only if n not in ARMS or ARMS[n] is None]
    if unknown:
        trainable = [n for n, arm in ARMS.items() if arm is not None]
        p.error(f"--only: unknown arm {', '.join(unknown)}; known: {', '.join(trainable)}")
    made = configs({n: ARMS[n] for n in ARMS if ARMS[n] is not None and n in only})
    failed = {}
    if not a.eval_only:
        from guidedrl.experiments.runner import run_all
        from guidedrl.experiments.status import Kind

        status = run_all(list(made.values()), a.workers)
        failed = {run: s for run, s in status.items() if s.kind is Kind.FAILED}

    from guidedrl.lock import is_finished

    runs = {"published": PUBLISHED_RUN}
    for name, arm in ARMS.items():
        run = OUT / "runs" / name / "seed0"
        if arm is not None and is_finished(run):
            runs[name] = run
    scores = {name: validation(run) for name, run in runs.items()}
    command = shlex.join(["python", "scripts/imitation_pilot.py", *(argv or sys.argv[1:])])
    text = [
        "# Imitation-gap pilot: validation scores (5,000 scenarios, seed 1)",
        "",
        f"Last written by: `{command}` (any command of this script rescores every finished "
        "arm from its committed policy; `--eval-only` trains nothing).  ",
        f"Training: {ENV}, seed 0, 10,000 episodes per arm, tuned temperatures.  ",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, one XLA thread per run.  ",
        "Rule (written before the pilot ran): `RULE.md`. Finished arms only.",
        "",
        *table(scores),
        "",
        *verdict(scores),
        "",
    ]
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "validation.md").write_text("\n".join(text))
    print("\n".join(text))
    for run, s in failed.items():
        print(f"{run}: {s}", file=sys.stderr)
    if failed:
        sys.exit(f"{len(failed)} run(s) failed")


if __name__ == "__main__":
    main()

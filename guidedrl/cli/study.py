"""``guidedrl study`` and ``guidedrl report``: the command-line side of studies.

:func:`add_parsers` adds both subcommands to an existing ``add_subparsers()`` object
(each sets ``func``, which takes the parsed namespace and the command line and returns
the exit status); :mod:`guidedrl.cli` wires them in and turns errors into one line.
"""

from __future__ import annotations

import argparse
import shlex


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def add_parsers(subparsers) -> None:
    """Add ``study`` and ``report`` to ``subparsers`` (from ``add_subparsers``); their
    parsers are of the class ``subparsers`` was made with, so errors stay one line."""
    p = subparsers.add_parser(
        "study",
        help="run every run of a study file (skipping finished ones)",
        description="Train every (task, observability, algorithm, seed) run of a TOML "
        "study file into OUT/<task>-<observability>/<algorithm>/seed<k>. Finished runs "
        "are skipped, interrupted ones resumed or restarted, failed ones reported. Presets: "
        "studies/smoke.toml, studies/thesis.toml, studies/ablations.toml, "
        "studies/driving-v2.toml.",
    )
    p.add_argument("file", metavar="FILE", help="study file (TOML)")
    p.add_argument(
        "--out", default=None, help="output directory (default: the file's out, or results/<stem>)"
    )
    p.add_argument(
        "--budget", type=int, default=None, metavar="STEPS", help="override every run's steps"
    )
    p.add_argument(
        "--seeds", type=int, default=None, metavar="N", help="run only the first N seeds"
    )
    for flag, what in (
        ("--tasks", "tasks (or env ids)"),
        ("--algorithms", "algorithms (the file's names, e.g. sac-h4)"),
        ("--observability", "observabilities (partial, full, custom)"),
    ):
        p.add_argument(
            flag,
            type=_names,
            default=None,
            metavar="A,B",
            help=f"run only these {what} of the file (comma-separated)",
        )
    p.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="local processes, or one Ray task per run (default: local)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=2,
        metavar="N",
        help="runs at a time here, or CPUs of a local Ray instance (default: 2)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="Ray cluster to join (e.g. auto, ray://head:10001); default: start a local one",
    )
    p.add_argument(
        "--retries",
        type=int,
        default=None,
        metavar="N",
        help="with --backend ray: submit a run again, from its last checkpoint, at most N "
        "times when its worker or node is lost (default 2; a run that fails by itself is "
        "never retried)",
    )
    p.add_argument(
        "--score",
        action="store_true",
        help="train nothing: score a study's finished runs and its [pilot]'s baselines "
        "(driving: on validation scenarios; kind mujoco: final-return IQM against its bar "
        "table); write OUT/pilot.md, OUT/pilot.csv with the verdict of the pilot's rule",
    )
    p.add_argument(
        "--plan",
        action="store_true",
        help="train nothing: print what the study (with the slices and overrides given) "
        "costs - runs, hours per run at the reference rates, core-hours, hours here and on "
        "a cluster (--nodes, --cores), replay-buffer memory",
    )
    p.add_argument("--nodes", type=int, default=8, help="with --plan: nodes (default 8)")
    p.add_argument("--cores", type=int, default=16, help="with --plan: runs per node (default 16)")
    p.set_defaults(func=cmd_study)
    _add_report_parser(subparsers)


def _add_report_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "report",
        help="tables and figures of run directories",
        description="Search DIRs for run directories (config.json + progress.csv), say "
        "how many runs came from where, and write table.md and table.csv (maximum average "
        "and final return, mean ± std over seeds, IQM with a 95%-bootstrap CI, guided SAC's "
        "gain over the best baseline, and the original's numbers beside cells that follow "
        "its protocol: -v4, 1M steps, 10 seeds, its history and settings) and the figures "
        "(headline.png, aggregate.png with aggregate.csv, ablations/, curves.png where "
        "every panel fits 6 rows; figures.md says what each shows). Runs of different "
        "configurations are never pooled.",
    )
    p.add_argument("dirs", metavar="DIR", nargs="+", help="study output or run directories")
    p.add_argument(
        "--out",
        default=None,
        metavar="REPORT_DIR",
        help="where to write the report (default: ./report-<DIR's name> for one DIR, "
        "./report for several; never inside a DIR unless given here)",
    )
    p.add_argument(
        "--baselines",
        nargs="+",
        action="extend",
        default=[],
        metavar="BASE_DIR",
        help="also read the non-privileged runs under BASE_DIR (rows that never read the "
        "state: what a study of new privileged designs is compared with), leaving out its "
        "privileged rows, which may share a name with the DIRs' own; with --driving, "
        "BASE_DIR is a study output as the first DIR is",
    )
    p.add_argument(
        "--driving",
        action="store_true",
        help="the first DIR is the output of pedestrian-crossing studies "
        "(studies/driving-v2.toml, studies/imitation-gap.toml), any further DIR a finished "
        "run to report beside them (a row of its own, never pooled): score the finished "
        "runs on the fixed test scenarios and the collision course and write table.md, "
        "table.csv, collision_course.csv (crashes, impact speed, near passes, pooled "
        "Wilson intervals, speeds while the pedestrian is hidden), crashes.png and "
        "crashes.csv (crash %% with its Wilson and seed-level bootstrap intervals) and "
        "curves.png",
    )
    p.add_argument(
        "--scenarios",
        type=int,
        default=1000,
        help="with --driving: fixed test scenarios (seed 0) to score on (default 1000)",
    )
    p.add_argument(
        "--second-test",
        type=int,
        default=0,
        metavar="N",
        help="with --driving: also score every learned row on N scenarios of seed 44, a "
        "second test set no choice has seen (issue 44: 10000), pooled and seed-bootstrap "
        "intervals (default 0: not scored)",
    )
    p.set_defaults(func=cmd_report)


def cmd_study(ns: argparse.Namespace, argv: list[str]) -> int:
    from guidedrl.experiments.study import run_study

    if ns.score:
        return _score(ns)
    if ns.plan:
        return _plan(ns)

    summary = run_study(
        ns.file,
        out=ns.out,
        budget=ns.budget,
        seeds=ns.seeds,
        backend=ns.backend,
        workers=ns.workers,
        address=ns.address,
        retries=ns.retries,
        tasks=ns.tasks,
        algorithms=ns.algorithms,
        observability=ns.observability,
        command=shlex.join(["guidedrl", *argv]),
    )
    print(summary)
    from guidedrl.envs.driving.register import DRIVING_IDS

    driving = summary.study.runs and all(r.config.env in DRIVING_IDS for r in summary.study.runs)
    print(f"report: guidedrl report {'--driving ' if driving else ''}{summary.study.out}")
    return 0 if summary.ok else 1


def cmd_report(ns: argparse.Namespace, argv: list[str]) -> int:
    import sys

    from guidedrl.errors import check_count
    from guidedrl.experiments.report import default_out, make_report

    out = ns.out or default_out(ns.dirs)
    if ns.driving:
        from guidedrl.experiments.report.driving import make_driving_report

        check_count("--scenarios", ns.scenarios)
        command = shlex.join(["guidedrl", *argv])
        out_dir, *beside = ns.dirs
        if ns.second_test:
            check_count("--second-test", ns.second_test)
        paths = make_driving_report(
            out_dir, out, scenarios=ns.scenarios, command=command, beside=beside,
            second_test=ns.second_test, baselines=ns.baselines,
        )  # fmt: skip
        for path in paths:
            print(f"wrote {path}")
        return 0
    paths = make_report(
        ns.dirs,
        out,
        baselines=ns.baselines,
        log=print,
        warn=lambda w: print(f"guidedrl report: warning: {w}", file=sys.stderr),
    )
    for path in paths:
        print(f"wrote {path}")
    return 0


def _score(ns: argparse.Namespace) -> int:
    from guidedrl.errors import GuidedRLError
    from guidedrl.experiments.pilot import pilot_spec, score_pilot
    from guidedrl.experiments.study_file import load_study

    spec = pilot_spec(ns.file)
    if spec is None:
        raise GuidedRLError(f"--score needs a [pilot] table in {ns.file}")
    study = load_study(
        ns.file, ns.out, ns.budget, ns.seeds, tasks=ns.tasks, algorithms=ns.algorithms,
        observability=ns.observability,
    )  # fmt: skip
    path = score_pilot(study, spec)
    print(f"wrote {path} and {path.with_suffix('.csv')}")
    return 0


def _plan(ns: argparse.Namespace) -> int:
    from guidedrl.errors import check_count
    from guidedrl.experiments.plan import plan_lines
    from guidedrl.experiments.study_file import load_study

    for flag, value in (("--workers", ns.workers), ("--nodes", ns.nodes), ("--cores", ns.cores)):
        check_count(flag, value)
    study = load_study(
        ns.file, ns.out, ns.budget, ns.seeds, tasks=ns.tasks, algorithms=ns.algorithms,
        observability=ns.observability,
    )  # fmt: skip
    print("\n".join(plan_lines(study, ns.workers, ns.nodes, ns.cores)))
    return 0

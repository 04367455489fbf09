"""``guidedrl eval-driving`` and ``guidedrl drive-video``: the driving task's test phase.

``POLICY`` is a run directory (its deployed control actor, acting on observations and
its own history or recurrent state only, on the id it was trained on: that id fixes the
decision interval and observation encoding) or a built-in reference controller:
``constant-speed`` (never brakes), ``ttc-brake`` (brakes at the limit when the visible
pedestrian's time-to-collision falls under 2 s), ``keep-clear`` (TTC braking that keeps
3.2 m, beyond the near-miss band) or ``cautious-keep-clear`` (that, slowing near the
gaps where a pedestrian may be hidden); all read either observation layout. Both are
loaded by :func:`guidedrl.driving_policy.load_driving_policy` (importable from here too,
as in earlier releases).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from guidedrl.driving_policy import BUILTIN, load_driving_policy  # re-exported
from guidedrl.errors import GuidedRLError, check_count


def resolve_env_id(trained_on: str | None, observability: str | None, env: str | None) -> str:
    """The id to evaluate on: ``--env``, else the trained id at ``--observability``
    (its PO or fully observable id), else (a built-in controller) the v0 id of
    ``--observability``."""
    from guidedrl.envs.driving import DRIVING_IDS
    from guidedrl.envs.driving.register import driving_task_id, observability_and_version

    if env is not None:
        if env not in DRIVING_IDS:
            raise GuidedRLError(f"--env {env!r} is not a driving id ({', '.join(DRIVING_IDS)})")
        seen = observability_and_version(env)[0]
        if observability is not None and seen != observability:
            raise GuidedRLError(
                f"--env {env} is {seen}ly observable, not --observability {observability}"
            )
        if (
            trained_on is not None
            and observability_and_version(env)[1] != observability_and_version(trained_on)[1]
        ):
            raise GuidedRLError(
                f"--env {env} is another version than the policy's {trained_on} "
                "(its decision interval and observation differ)"
            )
        return env
    base = trained_on or DRIVING_IDS[1]
    if observability is None:
        return base
    return driving_task_id(observability, observability_and_version(base)[1])


def _policy_and_id(ns: argparse.Namespace) -> tuple[str, Any, str]:
    """``(name, policy, env id)`` of ``--policy`` on the id it runs on; a built-in
    controller is made for that id's action map."""
    from guidedrl.envs.driving.register import task_spec

    if ns.policy in BUILTIN:  # any id: made once the id is known
        env_id = resolve_env_id(None, ns.observability, ns.env)
        name, policy, _ = load_driving_policy(ns.policy, task_spec(env_id)[0])
        return name, policy, env_id
    name, policy, trained_on = load_driving_policy(ns.policy)
    return name, policy, resolve_env_id(trained_on, ns.observability, ns.env)


SUITES = ("fixed", "collision-course")


def _scenarios(ns: argparse.Namespace) -> tuple[list[dict], str]:
    """The scenarios ``eval-driving`` runs and a phrase that names them."""
    from guidedrl.envs.driving import collision_course_scenarios, fixed_scenarios

    if ns.scenarios is not None and (ns.scenario_file is not None or ns.suite != "fixed"):
        given = f"--scenario-file {ns.scenario_file}" if ns.scenario_file else f"--suite {ns.suite}"
        raise GuidedRLError(f"--scenarios {ns.scenarios} counts fixed draws; {given} has its own")
    if ns.scenario_file is not None:
        if ns.suite != "fixed":
            raise GuidedRLError(
                f"give --suite {ns.suite} or --scenario-file {ns.scenario_file}, not both"
            )
        try:
            loaded = json.loads(Path(ns.scenario_file).read_text())
        except (OSError, ValueError) as e:
            raise GuidedRLError(f"--scenario-file {ns.scenario_file}: {e}") from e
        if not (isinstance(loaded, list) and loaded and all(isinstance(d, dict) for d in loaded)):
            raise GuidedRLError(
                f"--scenario-file {ns.scenario_file} must hold a non-empty JSON list of "
                "reset option objects"
            )
        return loaded, f"{len(loaded)} scenarios of {ns.scenario_file}"
    if ns.suite == "collision-course":
        scenarios = collision_course_scenarios()
        return scenarios, f"{len(scenarios)} collision-course scenarios"
    n = 1000 if ns.scenarios is None else ns.scenarios
    check_count("--scenarios", n)
    return fixed_scenarios(n, ns.seed), f"{n} scenarios (seed {ns.seed})"


def _default_out(ns: argparse.Namespace) -> Path:
    """``driving-eval/<policy>`` for the fixed draws; a suite or a file of scenarios gets
    its own folder beside it (``<policy>-collision-course``, ``<policy>-<file stem>``),
    so that one evaluation does not overwrite another."""
    name = Path(ns.policy).name
    if ns.scenario_file is not None:
        name += f"-{Path(ns.scenario_file).stem}"
    elif ns.suite != "fixed":
        name += f"-{ns.suite}"
    return Path("driving-eval") / name


def cmd_eval_driving(ns: argparse.Namespace, argv: list[str]) -> int:
    from guidedrl.envs.driving import (
        evaluate_driving,
        summary_markdown,
        write_summary_csv,
        write_summary_markdown,
    )
    from guidedrl.envs.driving.evaluation import write_episodes_csv
    from guidedrl.envs.driving.register import observability_and_version

    check_count("--seed", ns.seed, minimum=0)
    scenarios, named = _scenarios(ns)
    name, policy, env_id = _policy_and_id(ns)
    observability = observability_and_version(env_id)[0]
    try:
        episodes, summary = evaluate_driving(policy, scenarios, env_id=env_id, seed=ns.seed)
    except ValueError as e:  # a bad option of a user's scenario, named by check_options
        raise GuidedRLError(str(e)) from e
    out = Path(ns.out) if ns.out else _default_out(ns)
    out.mkdir(parents=True, exist_ok=True)
    table = {f"{name}, {observability}": summary}
    write_summary_csv(table, out / "summary.csv")
    write_summary_markdown(table, out / "summary.md")
    write_episodes_csv(episodes, out / "episodes.csv")
    print(summary_markdown(table))
    print(f"{named} on {env_id}; written to {out}/summary.csv, summary.md")
    if ns.by_behaviour:
        _print_by_behaviour(scenarios, episodes, out)
    if ns.contrast_safe:
        _print_contrast(ns, scenarios, episodes, out, env_id)
    return 0


def _print_by_behaviour(scenarios, episodes, out: Path) -> None:
    """``--by-behaviour``: the episodes by the pedestrian's behaviour (by_behaviour.csv)."""
    import csv

    from guidedrl.envs.driving.evaluation import by_behaviour

    rows = by_behaviour(scenarios, episodes)
    with open(out / "by_behaviour.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print("| behaviour | episodes | crashes | time-outs | successes | discounted return, "
          "time-outs | successes |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['behaviour']} | {r['episodes']} | {r['crashes']} | {r['timeouts']} "
            f"| {r['successes']} | {r['timeout_discounted_return']:.2f} "
            f"| {r['success_discounted_return']:.2f} |"
        )


def _print_contrast(ns, scenarios, episodes, out: Path, env_id: str) -> None:
    """``--contrast-safe RUN...``: the scenarios where POLICY crashes and none of the safe
    runs does (contrast.csv), each ``--show`` run's ending beside them, and the
    ``drive-video`` command of the first."""
    from guidedrl.driving_policy import load_driving_policy
    from guidedrl.envs.driving import evaluate_driving
    from guidedrl.envs.driving.evaluation import contrast

    def outcomes(run: str):  # a built-in controller runs on POLICY's id
        _, actor, trained_on = load_driving_policy(run)
        return evaluate_driving(actor, scenarios, env_id=trained_on or env_id, seed=ns.seed)[0]

    safe = [outcomes(r) for r in ns.contrast_safe]
    shown = {r: outcomes(r) for r in ns.show}
    listed = contrast(episodes, safe)
    print(f"{len(listed)} of {len(scenarios)} scenarios: {ns.policy} crashes, none of "
          f"{', '.join(ns.contrast_safe)}")  # fmt: skip
    with open(out / "contrast.csv", "w") as f:
        f.write("scenario," + ",".join(ns.show) + "\n")
        for i in listed:
            f.write(f"{i}," + ",".join(_word(shown[r][i]) for r in ns.show) + "\n")
            beside = "; ".join(f"{r}: {_word(shown[r][i])}" for r in ns.show)
            print(f"scenario {i}" + (f": {beside}" if beside else ""))
    if listed:  # the same scenario seed: another seed's scenario i is another scenario
        print(f"guidedrl drive-video --policy {ns.policy} --seed {ns.seed} "
              f"--scenario {listed[0]} --out ...")  # fmt: skip


def _word(e) -> str:
    if e.collision:
        return f"crash {e.impact_speed_kmh:.0f} km/h"
    if e.timeout:
        return "time-out"
    return f"{'success' if e.success else 'off road'} {e.min_distance_m:.1f} m"


def cmd_drive_video(ns: argparse.Namespace, argv: list[str]) -> int:
    from guidedrl.envs import make
    from guidedrl.envs.driving import fixed_scenarios, record_gif
    from guidedrl.envs.driving.evaluation import episode_seed
    from guidedrl.envs.driving.render import episode_frames
    from guidedrl.video import check_gif_path

    check_count("--seed", ns.seed, minimum=0)
    if not 0 <= ns.scenario < 1000:
        raise GuidedRLError(f"--scenario must be in [0, 1000), got {ns.scenario}")
    check_gif_path(ns.out)
    _, policy, env_id = _policy_and_id(ns)
    env = make(env_id, render_mode="rgb_array", disable_env_checker=True)
    options = fixed_scenarios(1000, ns.seed)[ns.scenario]
    # the episode eval-driving counts: the same scenario and the same sensor noise
    seed = episode_seed(ns.seed, ns.scenario)
    frames, info = episode_frames(env, policy, seed, dict(options))
    n = record_gif(frames, ns.out, fps=env.metadata.get("render_fps"))
    print(f"{n} frames written to {ns.out} ({env_id}): {ending(info)}")
    return 0


def ending(info: dict) -> str:
    """How an episode ended, from its last step's info: ``crash at 23.1 km/h``,
    ``success``, ``time-out``, ``off road``; with its closest approach."""
    if info.get("collision"):
        what = f"crash at {float(info['impact_speed_kmh']):.1f} km/h"
    elif info.get("reached_goal"):
        what = "success"
    elif info.get("timed_out"):
        what = "time-out"
    elif info.get("offroad"):
        what = "off road"
    else:
        what = "not ended"
    return f"{what}, closest approach {float(info.get('min_distance', math.nan)):.2f} m"


def _add_policy_flags(p) -> None:
    """The flags that say which policy runs on which task (read by :func:`resolve_env_id`)."""
    p.add_argument("--policy", required=True, help=f"run directory, or one of {', '.join(BUILTIN)}")
    p.add_argument("--seed", type=int, default=0, help="scenario seed (default: 0)")
    p.add_argument(
        "--observability",
        choices=("full", "partial"),
        default=None,
        help="evaluate on the fully or partially observable id (default: the run's own, or partial "
        "for a built-in controller)",
    )
    p.add_argument(
        "--env",
        default=None,
        help="driving id to run on (default: the run's own id; built-in controllers: "
        "guidedrl/PedestrianCrossing-PO-v0, or guidedrl/PedestrianCrossing-v0 with "
        "--observability full)",
    )


def add_parsers(sub) -> None:
    p = sub.add_parser(
        "eval-driving",
        help="evaluate a policy on fixed driving scenarios (1,000 draws, a suite or yours)",
        description="Run POLICY (a run directory or a built-in controller) on the "
        "same seeded scenarios of the pedestrian-crossing task (or a suite, or a file of "
        "your own) and write summary.csv, "
        "summary.md and episodes.csv: crash %, mean impact speed, near-pass %, success "
        "% and mean time to goal.",
    )
    _add_policy_flags(p)
    p.add_argument(
        "--scenarios",
        type=int,
        default=None,
        help="fixed draws of the training distribution, with --suite fixed (default: 1000)",
    )
    p.add_argument(
        "--suite",
        choices=SUITES,
        default=SUITES[0],
        help="fixed: --scenarios draws of the training distribution (seed --seed); "
        "collision-course: the 126 AEB-style pedestrians who step out from behind the parked "
        "cars on a collision course, car speeds 10-70 km/h (default: fixed)",
    )
    p.add_argument(
        "--scenario-file",
        default=None,
        help="a JSON list of reset option dicts to run instead of a suite (your own scenarios)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="directory for summary.csv, summary.md and episodes.csv (default: "
        "driving-eval/<policy>, or driving-eval/<policy>-<suite or file stem>)",
    )
    p.add_argument(
        "--by-behaviour",
        action="store_true",
        help="also count crashes, time-outs and successes by the scenario's pedestrian "
        "behaviour (by_behaviour.csv), with the discounted return of each ending",
    )
    p.add_argument(
        "--contrast-safe",
        nargs="+",
        default=[],
        metavar="RUN_DIR",
        help="also list the scenarios where POLICY crashes and none of these runs does, "
        "on the same scenarios and sensor noise (contrast.csv), with drive-video's command",
    )
    p.add_argument(
        "--show",
        nargs="+",
        default=[],
        metavar="RUN_DIR",
        help="with --contrast-safe: runs whose ending is printed beside each listed scenario",
    )
    p.set_defaults(func=cmd_eval_driving)

    p = sub.add_parser(
        "drive-video",
        help="record one driving episode as a GIF",
        description="Record one of the fixed scenarios as a top-down GIF.",
    )
    _add_policy_flags(p)
    p.add_argument("--out", required=True, help="output .gif file")
    p.add_argument("--scenario", type=int, default=0, help="index of the fixed scenario")
    p.set_defaults(func=cmd_drive_video)

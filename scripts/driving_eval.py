"""Evaluate a trained run on the fixed driving scenarios of the id it was trained on.

``guidedrl eval-driving`` (0.2) replays v0 only: it checks for the 10-entry observation
and builds the v0 task. Until it reads the id from the policy's metadata, this script
does the same job for any driving id, v1 included, with the same policy loading
(:class:`guidedrl.driving_cli.HistoryActor`) and the same table files:

    python scripts/driving_eval.py RUN_DIR --scenarios 300 [--out DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from guidedrl.driving_cli import HistoryActor
from guidedrl.envs.driving import (
    evaluate_driving,
    fixed_scenarios,
    summary_markdown,
    write_summary_csv,
    write_summary_markdown,
)
from guidedrl.envs.driving.evaluation import write_episodes_csv
from guidedrl.envs.driving.register import task_spec
from guidedrl.policy import Policy


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="run directory with policy.safetensors")
    p.add_argument("--scenarios", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="default: RUN/driving-eval")
    ns = p.parse_args(argv)
    run = Path(ns.run)
    policy = Policy.load(run / "policy.safetensors")
    env_id = policy.meta["env"]
    _, observability = task_spec(env_id)
    episodes, summary = evaluate_driving(
        HistoryActor(policy), fixed_scenarios(ns.scenarios, ns.seed), env_id=env_id, seed=ns.seed
    )
    table = {f"{policy.meta.get('algo', 'policy')} ({run.name}), {env_id}": summary}
    out = Path(ns.out) if ns.out else run / "driving-eval"
    write_summary_csv(table, out / "summary.csv")
    write_summary_markdown(table, out / "summary.md")
    write_episodes_csv(episodes, out / "episodes.csv")
    print(summary_markdown(table))
    print(
        f"mean discounted return {summary['mean_discounted_return']:.2f}; "
        f"{ns.scenarios} scenarios, {observability}; written to {out}"
    )
    return summary


if __name__ == "__main__":
    main()

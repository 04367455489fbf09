"""Driving results (issue 4): train SAC / guided SAC, then evaluate every policy on the
same 1,000 fixed scenarios and record a GIF of a late-appearing pedestrian.

Trains (resumable: finished runs are skipped) SAC on the fully observable task, SAC and
guided SAC on the partially observable one, all with the same budget and seed, then
writes ``OUT/table.md``/``table.csv`` with constant-speed and ttc-brake beside them.

    python scripts/driving_results.py --steps 100000 --seed 0 --out results/driving
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import numpy as np

from guidedrl.cli.driving import load_driving_policy
from guidedrl.config import TrainConfig
from guidedrl.envs.driving import (
    PedestrianCrossingEnv,
    evaluate_driving,
    fixed_scenarios,
    record_gif,
    summary_markdown,
    write_summary_csv,
)
from guidedrl.experiments.runner import run_all

RUNS = {  # name: (algo, env id)
    "sac-full": ("sac", "guidedrl/PedestrianCrossing-v0"),
    "sac-partial": ("sac", "guidedrl/PedestrianCrossing-PO-v0"),
    "guided-sac-partial": ("guided-sac", "guidedrl/PedestrianCrossing-PO-v0"),
}


def first_visible_distance(scenario: dict, seed: int) -> float:
    """How far ahead (m) the pedestrian first becomes visible to a constant-speed car."""
    env = PedestrianCrossingEnv(observability="partial")
    obs, info = env.reset(seed=seed, options=dict(scenario))
    done = False
    while not done:
        if info["visible"]:
            return float(info["state"][4] - info["state"][0])
        obs, _, term, trunc, info = env.step(np.array([0.0, 0.0], np.float32))
        done = term or trunc
    return float("inf")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenarios", type=int, default=1000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="results/driving")
    a = p.parse_args()
    out = Path(a.out)
    configs = {
        name: TrainConfig(
            algo=algo, env=env, steps=a.steps, seed=a.seed, out=str(out / "runs" / name)
        )
        for name, (algo, env) in RUNS.items()
    }
    run_all(list(configs.values()), a.workers)

    scenarios = fixed_scenarios(a.scenarios, 0)
    rows = {}
    for spec, obs in [
        ("constant-speed", "full"),
        ("constant-speed", "partial"),
        ("ttc-brake", "full"),
        ("ttc-brake", "partial"),
        (configs["sac-full"].run_dir, "full"),
        (configs["sac-partial"].run_dir, "partial"),
        (configs["guided-sac-partial"].run_dir, "partial"),
    ]:
        name, policy = load_driving_policy(spec)
        _, summary = evaluate_driving(policy, scenarios, obs, seed=0)
        rows[f"{name}, {obs}"] = summary
        print(f"{name} ({obs}): crash {summary['crash_pct']:.1f} %", flush=True)
    write_summary_csv(rows, out / "table.csv")
    cmd = "python " + " ".join(sys.argv)
    (out / "table.md").write_text(
        f"# Pedestrian crossing: {a.scenarios} fixed test scenarios (seed 0)\n\n"
        f"Command: `{cmd}`  \nTraining budget of each learned policy: {a.steps:,} env steps "
        f"(seed {a.seed}, default flags; the original trained 10,000 episodes).  \n"
        f"Machine: {platform.machine()}, 2 cores.\n\n{summary_markdown(rows)}\n\n"
        "Reference (original guided SAC, 1,000 trials): fully observable 1.2 % crashes, "
        "20.76 km/h, 2.3 % near passes; partially observable 1.8 %, 24.32 km/h, 3.9 %.\n"
    )
    # A GIF of guided SAC where the pedestrian appears late (first seen < 20 m ahead).
    late = [
        i for i, s in enumerate(scenarios[:200]) if first_visible_distance(s, 1000 * 0 + i) < 20.0
    ]
    index = late[0] if late else 0
    _, policy = load_driving_policy(configs["guided-sac-partial"].run_dir)
    import gymnasium as gym

    env = gym.make(
        "guidedrl/PedestrianCrossing-PO-v0", render_mode="rgb_array", disable_env_checker=True
    )
    record_gif(
        env,
        out / "guided-sac-late-pedestrian.gif",
        policy=policy,
        seed=index,
        options=dict(scenarios[index]),
    )
    print(f"GIF of scenario {index} written")


if __name__ == "__main__":
    main()

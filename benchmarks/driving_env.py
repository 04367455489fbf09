"""Speed of the pedestrian-crossing task on one core (one Python thread, no parallelism).

Prints environment steps per second with uniformly random actions for each v0 id (the
task as first built, so that the numbers compare with those measured then), built
two ways: the class itself (what the evaluation uses) and ``gymnasium.make(id,
disable_env_checker=True)`` (what training code gets, with Gymnasium's order-enforcing
wrapper but no checker). Random actions are drawn up front with NumPy, so the timed loop
holds only ``step`` (and ``reset`` at episode ends), not ``action_space.sample()``.
Then times the 1,000-scenario evaluation of the TTC-brake controller in the partially
observable task. Targets: >= 20,000 steps/s, evaluation < 30 s.

    python benchmarks/driving_env.py --steps 200000 --scenarios 1000 --repeats 3
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

from guidedrl.envs.driving import (
    V0_CONFIG,
    PedestrianCrossingEnv,
    evaluate_driving,
    fixed_scenarios,
    register_driving_tasks,
    summary_markdown,
    ttc_brake,
)
from guidedrl.envs.driving.register import DRIVING_IDS_V0


def steps_per_second(env: gym.Env, steps: int, seed: int = 0) -> tuple[float, int]:
    """Random-action throughput, and the number of episodes it covered."""
    actions = np.random.default_rng(seed).uniform(-1.0, 1.0, (steps, 2)).astype(np.float32)
    # Mostly straight driving, so episodes last as long as in evaluation rather than
    # ending off the road after a few random swerves.
    actions[:, 0] *= 0.05
    env.reset(seed=seed)
    episodes = 0
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
            episodes += 1
    return steps / (time.perf_counter() - start), episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=200_000, help="timed steps per variant")
    parser.add_argument("--scenarios", type=int, default=1000, help="evaluation scenarios")
    parser.add_argument(
        "--repeats", type=int, default=3, help="timings per variant (best and median shown)"
    )
    args = parser.parse_args()
    register_driving_tasks()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average (1 min) at start: {load:.2f} on {os.cpu_count()} cores")
    for env_id, observability in zip(DRIVING_IDS_V0, ("full", "partial"), strict=True):
        for how, env in (
            ("class", PedestrianCrossingEnv(V0_CONFIG, observability=observability)),
            ("gym.make(disable_env_checker=True)", gym.make(env_id, disable_env_checker=True)),
        ):
            rates = sorted(steps_per_second(env, args.steps)[0] for _ in range(args.repeats))
            print(
                f"{env_id:36s} {how:36s} best {rates[-1]:8,.0f}  "
                f"median {rates[len(rates) // 2]:8,.0f} steps/s"
            )

    start = time.perf_counter()
    scenarios = fixed_scenarios(args.scenarios)
    episodes, summary = evaluate_driving(ttc_brake(), scenarios, "partial", config=V0_CONFIG)
    wall = time.perf_counter() - start
    steps = sum(e.steps for e in episodes)
    print(
        f"evaluation: TTC brake, partial, {len(scenarios)} scenarios, {steps} steps: "
        f"{wall:.2f} s wall ({steps / wall:,.0f} steps/s including the policy)"
    )
    print(summary_markdown({"TTC brake": summary}))


if __name__ == "__main__":
    main()

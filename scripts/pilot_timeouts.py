"""Issue 26's pilot, a diagnosis: each finished arm's time-outs and crashes on validation
scenarios, counted by the scenario's ``pedestrian_behaviour``.

Validation data only (``fixed_scenarios(5000, seed=1)``, the first ``--scenarios`` of
them, episode seeds ``(1, i)`` as ``scripts/imitation_pilot.py`` scores them): never the
test scenarios.

    python scripts/pilot_timeouts.py results/driving/v2/pilot/runs/gpo/seed0 ...
"""

from __future__ import annotations

import argparse
from collections import Counter

from guidedrl.driving_policy import load_driving_policy
from guidedrl.envs.driving import evaluate_driving, fixed_scenarios


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--scenarios", type=int, default=1500)
    a = p.parse_args()
    scenarios = fixed_scenarios(5000, 1)[: a.scenarios]
    kinds = Counter(s["pedestrian_behaviour"] for s in scenarios)
    print(f"{a.scenarios} validation scenarios (seed 1) by behaviour: {dict(kinds)}")
    for run in a.runs:
        _, actor, env_id = load_driving_policy(run)
        episodes, _ = evaluate_driving(actor, scenarios, env_id=env_id, seed=1)
        timeouts, crashes = Counter(), Counter()
        for s, e in zip(scenarios, episodes, strict=True):
            timeouts[s["pedestrian_behaviour"]] += e.timeout
            crashes[s["pedestrian_behaviour"]] += e.collision
        print(f"{run}: time-outs {dict(+timeouts)}, crashes {dict(+crashes)}", flush=True)
        # the task's own objective on the scenarios whose pedestrian stops at the lane edge
        stop = [e for s, e in zip(scenarios, episodes, strict=True)
                if s["pedestrian_behaviour"] == "stop"]  # fmt: skip
        for name, group in (("waits (time-out)", [e for e in stop if e.timeout]),
                            ("passes (success)", [e for e in stop if e.success])):  # fmt: skip
            if group:
                mean = sum(e.discounted_return for e in group) / len(group)
                print(f"  stop scenarios, {name}: {len(group)}, mean discounted return {mean:.2f}")


if __name__ == "__main__":
    main()

"""The fixed test scenarios on which some runs crash and others do not (issue 26, item 5:
"a GIF of the chosen arm on a test scenario where the published guided SAC crashes and
SAC does not").

Every run is scored on the first ``--scenarios`` of the 1,000 fixed test scenarios
(seed 0), each episode with the evaluation's own sensor noise, so that
``guidedrl drive-video --policy RUN --scenario I`` replays the very episode counted here.
A scenario is listed when at least one ``--crashes`` run crashes in it and no ``--safe``
run does; each ``--show`` run's ending is printed beside it. The GIF is then recorded on
the first listed scenario in which the *first* ``--crashes`` run crashes, whatever the
``--show`` runs do there (the choice does not look at them):

    PO=results/driving/v2/study/guidedrl-PedestrianCrossing-PO-v2-partial
    python scripts/contrast_scenarios.py --crashes $PO/guided-sac/seed{0,1,2} \\
        --safe $PO/sac/seed{0,1,2} --show $PO/guided-tgrl/seed1
"""

from __future__ import annotations

import argparse

from guidedrl.driving_policy import load_driving_policy
from guidedrl.envs.driving import evaluate_driving, fixed_scenarios


def outcomes(run: str, scenarios: list) -> list:
    _, actor, env_id = load_driving_policy(run)
    return evaluate_driving(actor, scenarios, env_id=env_id, seed=0)[0]


def word(e) -> str:
    if e.collision:
        return f"crash {e.impact_speed_kmh:.0f} km/h"
    if e.timeout:
        return "time-out"
    return f"{'success' if e.success else 'off road'}, {e.min_distance_m:.1f} m"


def contrast(crashes: list[list], safe: list[list]) -> list[int]:
    """Indices where some run of ``crashes`` crashes and no run of ``safe`` does (each a
    list of per-scenario outcomes), in scenario order."""
    n = len(crashes[0])
    return [
        i
        for i in range(n)
        if any(r[i].collision for r in crashes) and not any(r[i].collision for r in safe)
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--crashes", nargs="+", required=True, metavar="RUN_DIR")
    p.add_argument("--safe", nargs="+", required=True, metavar="RUN_DIR")
    p.add_argument("--show", nargs="*", default=[], metavar="RUN_DIR")
    p.add_argument("--scenarios", type=int, default=1000)
    a = p.parse_args()
    scenarios = fixed_scenarios(1000, 0)[: a.scenarios]
    bad = [outcomes(r, scenarios) for r in a.crashes]
    good = [outcomes(r, scenarios) for r in a.safe]
    shown = [outcomes(r, scenarios) for r in a.show]
    listed = contrast(bad, good)
    n = len(scenarios)
    print(f"{len(listed)} of {n} test scenarios: a --crashes run crashes, none of --safe")
    print("| scenario | --crashes runs crashing | " + " | ".join(a.show) + " |")
    print("|---|---|" + "---|" * len(a.show))
    for i in listed:
        k = sum(r[i].collision for r in bad)
        print(f"| {i} | {k}/{len(bad)} | " + " | ".join(word(r[i]) for r in shown) + " |")
    first = next((i for i in listed if bad[0][i].collision), None)
    if first is None:
        print(f"none where {a.crashes[0]} crashes")
    else:
        for run in a.show:
            print(f"guidedrl drive-video --policy {run} --scenario {first} --out ...")
        print(f"guidedrl drive-video --policy {a.crashes[0]} --scenario {first} --out ...")


if __name__ == "__main__":
    main()

"""What each imitation-gap remedy costs per gradient step, against the published guided SAC.

At HalfCheetah's sizes (batch 100, [256, 256], H = 4), the gradient steps/s of the jitted
50-step update of guided SAC with each remedy of issue 26 on, and the ratio of its time
per step to the published update's, measured in the same run with the arms interleaved
(round-robin, ``--repeats`` rounds, medians), so a load that comes and goes hits every
arm alike. Issue 26's targets: at most 1.3x for an arm without a third network, 1.7x for
ADVISOR's (an auxiliary imitator) and TGRL's (a reference actor).

    python benchmarks/remedy_cost.py [--repeats 7]
"""

from __future__ import annotations

import os

os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"

import argparse  # noqa: E402

from update_arms import halfcheetah_arm, median_seconds  # noqa: E402

from guidedrl.config import GuidedSACConfig  # noqa: E402

ARMS = {  # name: (GuidedSACConfig fields, target ratio)
    "published": ({}, None),
    "imitation none": ({"imitation": "none"}, 1.3),
    "critic history": ({"critic_input": "history"}, 1.3),
    "cosil": ({"imitation_target": 0.1}, 1.3),
    "gpo": ({"guide_trust_region": 0.2}, 1.3),
    "advisor": ({"imitation_weighting": "advisor"}, 1.7),
    "advisor complement": ({"imitation_weighting": "advisor", "advisor_rl": "complement"}, 1.7),
    "tgrl": ({"tgrl": True}, 1.7),  # a third actor: the reward-only reference
    "all three": (
        {"imitation_weighting": "advisor", "imitation_target": 0.1, "guide_trust_region": 0.2},
        1.7,
    ),
}


def make_arm(fields: dict):
    return halfcheetah_arm("guided-sac", {}, guided=GuidedSACConfig(**fields))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    a = p.parse_args()
    if a.repeats < 1:
        p.error(f"--repeats must be >= 1, got {a.repeats}")
    arms = {name: make_arm(fields) for name, (fields, _) in ARMS.items()}
    median = median_seconds(arms, a.repeats)
    base = median["published"]
    print(f"{'arm':>20} | steps/s | time per step / published | target")
    for name, (_, target) in ARMS.items():
        t = median[name]
        ok = "" if target is None else f"<= {target} {'met' if t / base <= target else 'MISSED'}"
        print(f"{name:>20} | {1 / t:7.1f} | {t / base:5.2f} | {ok}")


if __name__ == "__main__":
    main()

"""What the belief head costs per gradient step, against the same algorithm without it.

At HalfCheetah's sizes (batch 100, [256, 256], H = 4, a 17-dimensional state; recurrent
SAC: its default windows, 16 of 32 steps, and a 5-step update), the gradient steps/s of
the jitted 50-step update of each algorithm with and without ``--belief-weight 1`` (SAC
also with the heads on its critics, ``--belief-trunk critic``), and the ratio of the two
times per step, measured in the same run with the arms interleaved (round-robin,
``--repeats`` rounds, medians), so that a load that comes and goes hits every arm alike.
Issue 44's target: at most 1.2x.

    python benchmarks/belief_cost.py [--repeats 7]
"""

from __future__ import annotations

import os

os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"

import argparse  # noqa: E402

from update_arms import halfcheetah_arm, median_seconds  # noqa: E402

from guidedrl.config import GuidedSACConfig  # noqa: E402

TARGET = 1.2
ROWS = {  # name: (algo, guided section fields, where the head sits)
    "sac (H = 4)": ("sac", None),
    "sac --belief-trunk critic": ("sac", None, "critic"),
    "asym-sac": ("asym-sac", None),
    "guided-sac": ("guided-sac", {}),
    "guided-sac --tgrl": ("guided-sac", {"tgrl": True}),
    "recurrent-sac": ("recurrent-sac", None),  # its windows: 16 of 32 steps, no history
}


def make_arm(algo: str, guided: dict | None, weight: float, trunk: str = "actor"):
    extra = {"guided": GuidedSACConfig(**guided)} if guided is not None else {}
    sac = {"belief_weight": weight} | ({"belief_trunk": trunk} if weight else {})
    return halfcheetah_arm(algo, sac, **extra)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    a = p.parse_args()
    if a.repeats < 1:
        p.error(f"--repeats must be >= 1, got {a.repeats}")
    arms = {
        (name, w): make_arm(*row[:2], w, *row[2:]) for name, row in ROWS.items() for w in (0, 1)
    }
    median = median_seconds(arms, a.repeats)
    print(f"{'algorithm':>25} | steps/s without | with the head | time per step ratio | target")
    for name in ROWS:
        t0, t1 = (median[(name, w)] for w in (0, 1))
        ok = "met" if t1 / t0 <= TARGET else "MISSED"
        print(f"{name:>25} | {1 / t0:15.1f} | {1 / t1:13.1f} | {t1 / t0:19.2f} | <= {TARGET} {ok}")


if __name__ == "__main__":
    main()

"""The pedestrian-crossing task's objective, measured with scripted policies.

For v0 (``V0_CONFIG``), v1 (``V1_CONFIG``) and v2 (``V2_CONFIG``), fully and
partially observable,
prints the mean discounted return (gamma = 0.98 per decision) of each scripted policy on
the same fixed scenarios, with its success, crash and time-out rates, and the entropy
stream ``gamma alpha H / (1 - gamma)`` that SAC with a fixed temperature collects whatever
it does. A learnable design ranks TTC-like driving clearly above standing still, creeping,
constant speed and full throttle, and above the entropy stream, in both observabilities.

    python benchmarks/driving_objective.py --scenarios 1000
    python benchmarks/driving_objective.py --scenarios 300 --only v1 --set action_repeat=2

``--set field=value`` (repeatable) changes a field of the v1 and v2 configs, to try a
variant; ``--metrics`` also prints the full :func:`evaluate_driving` table of the braking
controllers on v2.
"""

from __future__ import annotations

import argparse
import ast
import time

from guidedrl.envs.driving import evaluate_driving, fixed_scenarios, summary_markdown
from guidedrl.envs.driving.config import DISCOUNT, V0_CONFIG, V1_CONFIG, V2_CONFIG, DrivingConfig
from guidedrl.envs.driving.policies import (
    brake_when_seen,
    constant_speed,
    full_throttle,
    hold_speed,
    reference_policies,
)

ALPHA = 0.2
"""SAC's published fixed temperature."""
ENTROPIES = (1.25, 1.386)
"""Nats: the committed SAC actors' entropy, and a uniform action on [-1, 1]^2 (2 ln 2)."""


def scripted_policies(config: DrivingConfig) -> dict:
    """The scripted policies, by name; creeping and braking use ``config``'s action map."""
    return {
        "stand still": hold_speed(0.0, config),
        "creep 5 km/h": hold_speed(5.0, config),
        "creep 10 km/h": hold_speed(10.0, config),
        "constant speed": constant_speed,
        "full throttle": full_throttle,
        "brake when seen": brake_when_seen(),
        **reference_policies(config),
    }


def entropy_stream(alpha: float = ALPHA, entropy: float = ENTROPIES[1]) -> float:
    """What a fixed-temperature SAC agent's soft value holds for the entropy alone, from
    the next decision on for ever: ``gamma alpha H / (1 - gamma)``."""
    return DISCOUNT * alpha * entropy / (1.0 - DISCOUNT)


def objective(config: DrivingConfig, scenarios: list, observability: str) -> dict[str, dict]:
    """``{policy: summary}`` of every scripted policy on ``scenarios``."""
    return {
        name: evaluate_driving(policy, scenarios, observability, config=config)[1]
        for name, policy in scripted_policies(config).items()
    }


def print_objective(name: str, config: DrivingConfig, scenarios: list) -> dict:
    results = {}
    for observability in ("full", "partial"):
        start = time.perf_counter()
        results[observability] = objective(config, scenarios, observability)
        took = time.perf_counter() - start
        print(f"\n### {name}, {observability} ({len(scenarios)} scenarios, {took:.0f} s)\n")
        print(
            "| policy | discounted return | success % | crash % | near pass % | time-out % "
            "| decisions |"
        )
        print("|---|---|---|---|---|---|---|")
        for policy, s in results[observability].items():
            print(
                f"| {policy} | {s['mean_discounted_return']:.2f} | {s['success_pct']:.1f} | "
                f"{s['crash_pct']:.1f} | {s['near_pass_pct']:.1f} | {s['timeout_pct']:.1f} | "
                f"{s['mean_decisions']:.1f} |"
            )
    return results


def _parse_set(items: list[str]) -> dict:
    changes = {}
    for item in items:
        key, _, value = item.partition("=")
        try:
            changes[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            changes[key] = value
    return changes


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--only", choices=("v0", "v1", "v2"), default=None)
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    p.add_argument("--metrics", action="store_true")
    ns = p.parse_args(argv)
    changes = _parse_set(ns.set)
    versions = {
        "v0": V0_CONFIG,
        "v1": V1_CONFIG.replace(**changes),
        "v2": V2_CONFIG.replace(**changes),
    }
    scenarios = fixed_scenarios(ns.scenarios, ns.seed)
    print(f"gamma {DISCOUNT} per decision; fixed alpha {ALPHA}")
    for h in ENTROPIES:
        print(
            f"entropy stream gamma alpha H / (1 - gamma) at H = {h}: {entropy_stream(ALPHA, h):.2f}"
        )
    for name, config in versions.items():
        if ns.only not in (None, name):
            continue
        changed = {k: v for k, v in vars(config).items() if getattr(V0_CONFIG, k) != v}
        print(f"\n{name} = DrivingConfig({', '.join(f'{k}={v!r}' for k, v in changed.items())})")
        print_objective(name, config, scenarios)
    if ns.metrics:
        v2 = versions["v2"]
        table = {}
        for observability in ("full", "partial"):
            for name in ("ttc-brake", "cautious-ttc", "keep-clear", "cautious keep-clear"):
                policy = scripted_policies(v2)[name]
                _, s = evaluate_driving(policy, scenarios, observability, config=v2)
                table[f"{name} on v2, {observability}"] = s
        print()
        print(summary_markdown(table))


if __name__ == "__main__":
    main()

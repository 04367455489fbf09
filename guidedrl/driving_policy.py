"""The policies that drive the pedestrian-crossing task's test phase: a trained run's
deployed control actor or a built-in reference controller, by one name
(:func:`load_driving_policy`). ``guidedrl eval-driving`` and ``drive-video``
(:mod:`guidedrl.cli.driving`) and the driving report
(:mod:`guidedrl.experiments.report.driving`) load them here.

A run directory gives its deployed control actor (:func:`guidedrl.load_policy`), acting
on observations and its own history or recurrent state only, with the id it was trained
on (that id fixes the decision interval and observation encoding). The built-in
controllers (:data:`BUILTIN`): ``constant-speed`` (never brakes), ``ttc-brake`` (brakes
at the limit when the visible pedestrian's time-to-collision falls under 2 s),
``keep-clear`` (TTC braking that keeps 3.2 m, beyond the near-miss band) and
``cautious-keep-clear`` (that, slowing near the gaps where a pedestrian may be hidden);
all read either observation layout.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from guidedrl.errors import GuidedRLError
from guidedrl.inputs import Source

BUILTIN = ("constant-speed", "ttc-brake", "keep-clear", "cautious-keep-clear")
# Built-in name -> its name in policies.reference_policies (and the result tables).
_REFERENCE = {
    "ttc-brake": "ttc-brake",
    "keep-clear": "keep-clear",
    "cautious-keep-clear": "cautious keep-clear",
}


def load_driving_policy(spec: str, config: Any = None) -> tuple[str, Any, str | None]:
    """``(name, callable, env id)`` for a built-in name (id None: any; ``config``, a
    :class:`~guidedrl.envs.driving.config.DrivingConfig`, gives the keep-clear controllers
    the task's action map) or a run directory (the id it was trained on, whose decision
    interval and observation it needs)."""
    from guidedrl.envs.driving import DRIVING_IDS, constant_speed
    from guidedrl.envs.driving.policies import reference_policies

    if spec == "constant-speed":
        return spec, constant_speed, None
    if spec in BUILTIN:
        return spec, reference_policies(config)[_REFERENCE[spec]], None
    run = Path(spec)
    if not run.is_dir():
        raise GuidedRLError(
            f"--policy {spec!r} is neither a run directory nor one of {', '.join(BUILTIN)}"
        )
    from guidedrl.deploy import load_policy

    policy = load_policy(run)
    if policy.policy.input.source != Source.HISTORY:
        raise GuidedRLError(
            f"the policy reads {policy.policy.input.source}; the driving test phase gives "
            "observations only"
        )
    env = policy.env_id or ""
    if env not in DRIVING_IDS:
        raise GuidedRLError(f"{run} was trained on {env!r}, not the pedestrian-crossing task")
    return f"{policy.algo or 'policy'} ({run.name})", policy, env


__all__ = ["BUILTIN", "load_driving_policy"]

"""Environment ids: the one place that makes and parses them.

A POMDP task is ``guidedrl/POMDP-<task>-<version>`` (partially observable) or the plain
Gymnasium ``<task>-<version>`` (fully observable); the driving task is
``guidedrl/PedestrianCrossing-<version>`` (fully observable) or
``guidedrl/PedestrianCrossing-PO-<version>``.
"""

from __future__ import annotations

import re

POMDP_PREFIX = "guidedrl/POMDP-"
VERSIONS = ("v4", "v5")  # of the POMDP MuJoCo tasks
OBSERVABILITIES = ("partial", "full")

_ENV = re.compile(
    r"^(?:(?P<pomdp>guidedrl/POMDP-)|.*/)?(?P<task>.+?)(?P<po>-PO)?(?:-(?P<version>v\d+))?$"
)


def pomdp_id(task: str, version: str = "v4") -> str:
    """``guidedrl/POMDP-Hopper-v4``."""
    return f"{POMDP_PREFIX}{task}-{version}"


def task_id(task: str, observability: str, version: str = "v4") -> str:
    """``guidedrl/POMDP-Hopper-v4`` for partial observability, ``Hopper-v4`` for full."""
    if observability == "partial":
        return pomdp_id(task, version)
    return f"{task}-{version}"


def parse_id(env: str) -> tuple[str, str, str]:
    """``(task, observability, version)`` of an id: ``guidedrl/POMDP-Hopper-v4`` ->
    ``(Hopper, partial, v4)``, ``Hopper-v4`` -> ``(Hopper, full, v4)``,
    ``guidedrl/PedestrianCrossing-PO-v0`` -> ``(PedestrianCrossing, partial, v0)``."""
    m = _ENV.match(env)
    assert m is not None  # the pattern matches every string
    partial = bool(m["pomdp"] or m["po"])
    return m["task"], "partial" if partial else "full", m["version"] or ""

"""Environment ids: the one place that makes and parses them.

A POMDP task is ``guidedrl/POMDP-<task>-<version>`` (partially observable) or the plain
Gymnasium ``<task>-<version>`` (fully observable); the driving task is
``guidedrl/PedestrianCrossing-<version>`` (fully observable) or
``guidedrl/PedestrianCrossing-PO-<version>``.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable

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


def _version_number(version: str) -> int:
    return int(version[1:]) if version[1:].isdigit() else 0


def close_ids(env_id: str, known: Iterable[str]) -> list[str]:
    """Ids of ``known`` that ``env_id`` may have meant, best first.

    First the ids of a task whose name is close to the typed one (case aside), ranked
    by the version's distance (``v4`` when none was typed) and then by observability,
    so ``Hoper-v4`` gives ``Hopper-v4``, ``guidedrl/POMDP-Hopper-v4``, ``Hopper-v5``, ...;
    then ids close as whole strings. Whether an id can be made here is not checked.
    """
    task, observability, version = parse_id(env_id)
    want = _version_number(version or "v4")
    known = [k for k in known if k != env_id]
    parsed = {k: parse_id(k) for k in known}
    names = {p[0].lower(): p[0] for p in parsed.values()}
    close = difflib.get_close_matches(task.lower(), list(names), n=3, cutoff=0.7)
    rank = {names[name]: i for i, name in enumerate(close)}
    by_task = sorted(
        (k for k in known if parsed[k][0] in rank),
        key=lambda k: (
            rank[parsed[k][0]],
            abs(_version_number(parsed[k][2]) - want),
            parsed[k][1] != observability,
            k,
        ),
    )
    whole = difflib.get_close_matches(env_id, known, n=5, cutoff=0.6)
    return list(dict.fromkeys(by_task + whole))

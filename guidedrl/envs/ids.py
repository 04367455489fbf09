"""Environment ids: the one place that makes and parses them.

A POMDP task is ``guidedrl/POMDP-<task>-<version>`` (partially observable) or the plain
Gymnasium ``<task>-<version>`` (fully observable); the driving task is
``guidedrl/PedestrianCrossing-<version>`` (fully observable) or
``guidedrl/PedestrianCrossing-PO-<version>``. Any other id (a user's own, or a
Gymnasium task guidedrl does not mask) is *custom*: its observability is not guessed
from its name but is what a study file says of it (:mod:`guidedrl.experiments.study_file`).
An id may be Gymnasium's ``module:id``; the module part does not change what it parses to.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable

from guidedrl.envs.layouts import LAYOUTS

POMDP_PREFIX = "guidedrl/POMDP-"
VERSIONS = ("v4", "v5")  # of the POMDP MuJoCo tasks
OBSERVABILITIES = ("partial", "full")  # of guidedrl's own tasks
CUSTOM = "custom"  # any other id, unless a study file says which
STUDY_OBSERVABILITIES = (*OBSERVABILITIES, CUSTOM)  # what a study may say of an env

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
    ``guidedrl/PedestrianCrossing-PO-v0`` -> ``(PedestrianCrossing, partial, v0)``; any
    other id is custom: ``mymod:acme/Arm-v1`` -> ``(acme/Arm, custom, v1)``,
    ``Pendulum-v1`` -> ``(Pendulum, custom, v1)``."""
    bare = bare_id(env)
    m = _ENV.match(bare)
    assert m is not None  # the pattern matches every string
    ours = bare.startswith("guidedrl/")
    if not ours and not ("/" not in bare and m["task"] in LAYOUTS and not m["po"]):
        task = bare[: m.start("version") - 1] if m["version"] else bare
        return task, CUSTOM, m["version"] or ""
    partial = bool(m["pomdp"] or m["po"])
    return m["task"], "partial" if partial else "full", m["version"] or ""


def reports_state_when_full(env: str) -> bool:
    """Whether a fully observable id still reports a privileged state ``info["state"]``
    that guided and asymmetric SAC can train on: the driving task's true state (beside
    its observation encoding); a plain MuJoCo id has none."""
    return re.fullmatch(r"guidedrl/PedestrianCrossing-v\d+", env) is not None


def bare_id(env: str) -> str:
    """The registered id of Gymnasium's ``module:id`` (``env`` itself without a module)."""
    return env.split(":", 1)[-1]


def env_dir(env: str) -> str:
    """The directory name a study gives an id of its ``env`` list (before
    ``-<observability>``): the registered id with ``/`` as ``-``
    (``mymod:acme/Arm-v1`` -> ``acme-Arm-v1``)."""
    return bare_id(env).replace("/", "-")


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

"""Making an environment: :func:`make`, the one place guidedrl calls ``gymnasium.make``;
:func:`check_id` and :func:`suggest` tell a user whether an id can be made here and which
ids they may have meant. Re-exported by :mod:`guidedrl.envs`, where users import them.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import os
import re
import sys
import warnings

import gymnasium as gym

from guidedrl.envs.ids import VERSIONS, close_ids, parse_id
from guidedrl.envs.layouts import LAYOUTS
from guidedrl.errors import ConfigError

SUGGESTIONS = 3  # ids offered for a wrong one


@contextlib.contextmanager
def quiet_versions(env_id: str):
    """Silence Gymnasium's "out of date, consider v5" notice while making ``env_id`` if
    it is one of the MuJoCo tasks guidedrl masks at ``-v4``: the version it recommends
    (the original's observation layout), so the notice would only bury real messages.
    Every other warning, and every other id, is left alone."""
    task, _, version = parse_id(env_id)
    if task not in LAYOUTS or version != VERSIONS[0]:
        yield
        return
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", r".*is out of date", DeprecationWarning)
        yield


def _reason(e: BaseException) -> str:
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(e)).strip()  # Gymnasium colours some messages
    first = text.splitlines()[0].rstrip(".") if text else ""
    return f"{type(e).__name__}: {first}" if first else type(e).__name__


def _hint(env_id: str) -> str:
    close = suggest(env_id)
    if close:
        return f"; did you mean {', '.join(close)}?"
    namespace = env_id.split("/")[0] if "/" in env_id and ":" not in env_id else None
    if namespace and not any(k.startswith(f"{namespace}/") for k in gym.registry):
        # a user's own id, trained after `import module` in Python: name its module
        return f"; if a module of yours registers it, write it as module:id ({namespace}:{env_id}?)"
    return ""


def import_env_module(env_id: str) -> str:
    """The registered id of ``env_id``, importing its module first when it is Gymnasium's
    ``module:id`` (``mypend:mypend/HiddenVel-v0`` imports ``mypend``, which registers
    ``mypend/HiddenVel-v0``), as ``gymnasium.make`` reads it. The current directory is
    searched as ``python -c`` searches it, also from the ``guidedrl`` console script. A
    module that cannot be imported, or that does not register the id, is a
    :class:`~guidedrl.errors.ConfigError` of one line naming which and why."""
    module, sep, bare = env_id.partition(":")
    if not sep:
        return env_id
    if not module or not bare:
        raise ConfigError(f"environment id {env_id!r}: expected module:id, as gymnasium.make")
    if module not in sys.modules:
        cwd = os.getcwd()
        added = cwd not in sys.path and "" not in sys.path
        if added:
            sys.path.append(cwd)
        try:
            importlib.import_module(module)
        except Exception as e:
            raise ConfigError(
                f"environment {env_id!r}: cannot import module {module!r} ({_reason(e)})"
            ) from None
        finally:
            if added:
                sys.path.remove(cwd)
    if bare not in gym.registry:
        ours = [k for k in gym.registry if k.split("/")[0] == bare.split("/")[0] and "/" in k]
        also = f"; it registers {', '.join(ours)}" if ours else f"{_hint(bare)}"
        raise ConfigError(
            f"environment {env_id!r}: module {module!r} does not register {bare!r}{also}"
        )
    return bare


def module_record(env_id: str) -> dict:
    """``{"env_module": {"name", "file", "sha256"}}`` for a ``module:id`` whose module is
    imported (what a run's config.json records, so that a later ``guidedrl eval`` from
    elsewhere can say which file it needs); ``{}`` for any other id."""
    module, sep, _ = env_id.partition(":")
    mod = sys.modules.get(module) if sep else None
    file = getattr(mod, "__file__", None)
    if not file:
        return {}
    import hashlib

    path = os.path.abspath(file)
    with open(path, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    return {"env_module": {"name": module, "file": path, "sha256": digest}}


def module_hint(recorded: dict | None) -> str:
    """What to do when a run's own module cannot be imported: the file it trained with
    (``recorded``: :func:`module_record`'s value) and where Python would find it. Nothing
    is imported from that path: the user decides."""
    if not recorded or not recorded.get("file"):
        return ""
    import hashlib

    path = recorded["file"]
    where = os.path.dirname(path)
    if os.path.basename(path) == "__init__.py":  # a package: its parent is on the path
        where = os.path.dirname(where)
    if not os.path.isfile(path):
        state = " (that file is gone)"
    else:
        with open(path, "rb") as f:
            same = hashlib.sha256(f.read()).hexdigest() == recorded.get("sha256")
        state = "" if same else " (that file has changed since)"
    return f"; the run trained with {path}{state}: run from {where} or set PYTHONPATH={where}"


def make(env_id: str, **kwargs) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)``: the one place guidedrl makes an environment.
    ``env_id`` may be ``module:id`` (:func:`import_env_module`).

    An unknown id, or any failure of ``gymnasium.make`` (a task whose dependencies are
    missing here, such as the mujoco-py ``-v2``/``-v3`` tasks, or a bad keyword), raises
    :class:`~guidedrl.errors.ConfigError` with one line naming the id and the cause and
    suggesting ids that can be made here.
    """
    env_id = import_env_module(env_id)
    if env_id not in gym.registry:
        raise ConfigError(f"unknown environment id {env_id!r}{_hint(env_id)}")
    try:
        with quiet_versions(env_id):
            return gym.make(env_id, **kwargs)
    except ConfigError:
        raise
    except Exception as e:
        if kwargs and _problem(env_id) is None:  # the id is fine; its arguments are not
            args = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
            raise ConfigError(f"cannot make {env_id!r} with {args} ({_reason(e)})") from e
        raise ConfigError(f"cannot make {env_id!r} here ({_reason(e)}){_hint(env_id)}") from e


@functools.cache
def _problem(env_id: str) -> str | None:
    """Why ``env_id`` cannot be made here, or None; found by making it once (cached)."""
    if env_id not in gym.registry:
        return "unknown"
    try:
        with quiet_versions(env_id), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a probe's warnings are not the user's
            gym.make(env_id).close()
    except Exception as e:
        return _reason(e)
    return None


def suggest(env_id: str, n: int = SUGGESTIONS) -> list[str]:
    """Up to ``n`` registered ids close to ``env_id`` that can be made here, best first."""
    out = []
    for candidate in close_ids(env_id, list(gym.registry)):
        if _problem(candidate) is None:
            out.append(candidate)
            if len(out) == n:
                break
    return out


def check_id(env_id: str) -> None:
    """Raise :class:`~guidedrl.errors.ConfigError` unless ``env_id`` is registered and can
    be made here (checked once per id and process); the message suggests close ids.
    ``module:id`` imports the module first (:func:`import_env_module`)."""
    env_id = import_env_module(env_id)
    problem = _problem(env_id)
    if problem == "unknown":
        raise ConfigError(f"unknown environment id {env_id!r}{_hint(env_id)}")
    if problem is not None:
        raise ConfigError(f"cannot make {env_id!r} here ({problem}){_hint(env_id)}")

"""Study files: a small TOML file names a grid of runs; :func:`load_study` resolves it
into validated run configs (:func:`guidedrl.experiments.study.run_study` trains them).

A study file (``studies/*.toml`` are the presets) says which tasks, observabilities,
algorithms and seeds to cross, at which budget::

    tasks = ["Hopper", "Walker2d"]        # the POMDP task names of guidedrl.envs
    env = ["mymod:acme/Arm-v1"]           # and/or any environment ids (module:id)
    observability = ["partial", "full"]   # default ["partial"]; partial = the id
                                          # guidedrl/POMDP-<task>-<version>, full = <task>-<version>
    version = "v4"                        # default v4 (the original's observation layout)
    seeds = 10                            # seeds 0..9, or an explicit list [0, 3, 7]
    budget = 1_000_000                    # environment steps of every run
    out = "results/hopper"                # optional; default results/<file stem>

    [eval]                                # optional: eval_every / eval_episodes
    every = 10_000
    episodes = 10

    [defaults]                            # optional: flags given to every algorithm
    hidden-sizes = [256, 256]

    [algorithms.sac-h4]                   # one table per algorithm: a name and its flags
    algo = "sac"
    history = 4

    [algorithms.sac-tuned-alpha]          # where a row runs, if not everywhere:
    algo = "sac"
    tune-alpha = true
    tasks = ["Hopper"]                    #   some of the file's tasks / env ids only,
    seeds = 5                             #   its own seeds (a count or a list),
    observability = ["partial"]           #   some observabilities only

``order`` (top level) says which runs train first: ``"algorithm"`` (the default: the
tables in the file's order), ``"task"`` (cell by cell: a study cut short leaves whole
tasks) or ``"seed"`` (seed 0 of every row, then seed 1: a study cut short leaves a
comparable slice). One file can so be the whole recipe of a results directory whose
rows have different tasks and seeds (``studies/pomdp.toml`` is ``results/pomdp``'s).
``publish = "results/x"`` (top level) copies each run there as it finishes, without its
checkpoints, while ``out`` (``"~/..."`` allowed) keeps the runs being trained: a long
study trains outside the work tree and commits from inside it. A call with ``--out`` or
``--budget`` (a smoke run) publishes nothing, and a published run of another config is
never overwritten. Relative ``out`` and ``publish`` are relative to the working
directory (the repository root for the presets).

``retrain-before = "0.5.0"`` (top level, or in an algorithm's table for that row only;
needs ``publish``) brings a results directory up to the current code: a published run
that an older guidedrl trained (its config.json's ``guidedrl_version``) counts as not
finished, trains again in ``out``, and replaces the published one when it finishes —
until then the old run stays where it is. A finished run in ``out`` itself that is older
is an error (its published copy is the one to keep; remove it from ``out`` to retrain).

``env`` names environments by id, beside or instead of ``tasks``: a list (each id's
observability is then ``custom``) or a table that says it, ``[env]`` with
``"mymod:acme/Arm-v1" = "partial"`` (one of partial, full, custom). What it says labels
the runs' directories and the report's rows; privileged algorithms are skipped on
``full`` ones as on fully observable tasks. The runs of an id live in
``OUT/<id with / as ->-<observability>/...`` (``OUT/acme-Arm-v1-custom/sac/seed0``).

A flag is any field of :class:`~guidedrl.config.TrainConfig` or of its nested sections
(``alpha``, ``policy-delay``, ``imitation``, ...), written with dashes or underscores,
or a nested table ``[algorithms.x.guided]``. A section flag in ``[defaults]`` reaches
only the algorithms that read that section (``alpha`` is not given to td3); in an
algorithm's own table it must belong to that algorithm, as on the command line. The
study owns ``env``, ``steps``, ``seed`` and ``out``; runs are single-threaded and quiet,
so ``threads``, ``progress`` and ``overwrite`` are not flags here either.

Every run's config is built and validated before anything runs; a bad file raises one
:class:`~guidedrl.errors.ConfigError` naming the file, line, key and reason. An
algorithm that needs the privileged state (guided-sac, asym-sac) on a fully observable
task is *skipped with a note* (``Study.skipped``), not rejected, so one file can cross
sac, td3 and guided-sac with both observabilities as the original work did.

Runs live in ``OUT/<task>-<observability>/<algorithm>/seed<k>``. Finished runs (with
``policy.safetensors``) are skipped, interrupted ones resumed from their last checkpoint
or restarted, failures reported per run (:mod:`guidedrl.experiments.runner`). A finished run
whose saved config differs from the study's (another budget, changed flags) is an error,
not a silent skip.

A distilled student's ``teacher`` may be another row of the same file, written
``teacher = "{row:NAME}"``: each student run's teacher is then row NAME's run on the same
cell and seed, and the runner trains it first (a student waits for its teacher; one
whose teacher fails fails too, naming it), so one command trains both — locally or on
Ray. The teacher row must run on every cell and seed its students do.

How many runs at a time: ``benchmarks/README.md`` (section "Studies: runs side by side").
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from guidedrl.config import (
    ALGOS,
    PRIVILEGED_ALGOS,
    SECTIONS,
    TrainConfig,
    misplaced_section,
)
from guidedrl.config.reflect import sections
from guidedrl.envs.ids import (
    OBSERVABILITIES,
    STUDY_OBSERVABILITIES,
    VERSIONS,
    bare_id,
    env_dir,
    reports_state_when_full,
    task_id,
)
from guidedrl.errors import ConfigError, check_count
from guidedrl.experiments.toml_keys import Where

STUDY_KEYS = (
    "name",
    "description",
    "tasks",
    "env",
    "observability",
    "version",
    "seeds",
    "budget",
    "out",
    "publish",
    "order",
    "retrain-before",
    "eval",
    "defaults",
    "algorithms",
    "pilot",  # read by guidedrl.experiments.pilot (guidedrl study FILE --score)
)
EVAL_KEYS = {"every": "eval_every", "episodes": "eval_episodes"}
ORDERS = ("algorithm", "task", "seed")
"""The study's ``order``: which runs train first. ``algorithm``: the file's algorithm
tables in turn (each on every cell, seed by seed); ``task``: cell by cell (a study cut
short leaves whole tasks); ``seed``: seed 0 of every row first, then seed 1, ... (a study
cut short leaves a comparable slice)."""
# keys of an [algorithms.NAME] table that say where it runs, not how it trains
PLACEMENT_KEYS = ("observability", "tasks", "seeds")
# ... and which of its published runs count as finished
ROW_KEYS = (*PLACEMENT_KEYS, "retrain-before")
_VERSION = re.compile(r"\d+(\.\d+)*")
# TrainConfig fields a study file may not set, and why.
RESERVED = {
    "env": "the study sets it from tasks, observability and version, or from env",
    "steps": "the study's budget sets it",
    "seed": "the study's seeds set it",
    "out": "runs live in OUT/<task>-<observability>/<algorithm>/seed<k>",
    "overwrite": "finished runs are skipped, interrupted ones resumed or restarted",
    "threads": "study runs are single-threaded",
    "progress": "study runs show one overall progress bar",
    "eval_every": "set it in the [eval] table as every",
    "eval_episodes": "set it in the [eval] table as episodes",
}
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


def _tasks() -> tuple[str, ...]:
    from guidedrl.envs.layouts import LAYOUTS

    return tuple(LAYOUTS)


@dataclass(frozen=True)
class StudyRun:
    """One cell-and-seed of a study and the config that trains it. ``task`` is the task
    name, or the id of an ``env`` entry."""

    task: str
    observability: str
    algorithm: str
    seed: int
    config: TrainConfig
    retrain_before: str | None = None
    """A published run trained by a guidedrl older than this is trained again (the
    ``retrain-before`` key of the file or of the row); None: any finished run counts."""

    def stale(self, saved: dict) -> bool:
        """Whether a finished run's saved config.json (``saved``) is older than
        ``retrain_before`` (one that names no version is)."""
        if self.retrain_before is None:
            return False
        return version_key(saved.get("guidedrl_version")) < version_key(self.retrain_before)

    @property
    def cell(self) -> str:
        """The cell's directory name, ``<task or env id>-<observability>`` (the layout's)."""
        return Path(self.config.run_dir).parent.parent.name


@dataclass(frozen=True)
class Study:
    """A study file resolved into its runs (every config already validated)."""

    path: Path
    name: str
    out: Path
    budget: int
    seeds: tuple[int, ...]
    runs: tuple[StudyRun, ...]
    skipped: tuple[str, ...]
    """Notes on algorithm x observability combinations left out (privileged on full)."""
    publish: Path | None = None
    """Where each finished run is copied without its checkpoints (the study file's
    ``publish``): the results a work tree commits, while ``out`` (outside it) keeps the
    unfinished runs' checkpoints for whichever checkout resumes them."""


# --- flags ----------------------------------------------------------------------------


def _flag_fields() -> dict[str, Any]:
    """The flags a study file may set (every config field but ``algo``)."""
    from guidedrl.config.reflect import flags

    return {name: f for name, f in flags().items() if name != "algo"}


def _flags(
    where: Where, table: dict, keys: tuple[str, ...], algo: str | None
) -> dict[str, tuple[tuple[str, ...], Any]]:
    """Validate a table of flags; returns ``{field: (key path, value)}``.

    ``algo`` None means the ``[defaults]`` table: section flags are kept for whichever
    algorithm reads them. Otherwise a section flag of another algorithm is an error.
    """
    fields = _flag_fields()
    out: dict[str, tuple[tuple[str, ...], Any]] = {}
    for key, value in table.items():
        path = (*keys, key)
        name = key.replace("-", "_")
        if name in sections() and isinstance(value, dict):
            for sub_key, sub_value in value.items():
                sub_name = sub_key.replace("-", "_")
                if sub_name not in fields or fields[sub_name].section != name:
                    known = ", ".join(f.name for f in dataclasses.fields(sections()[name]))
                    raise where.error(
                        (*path, sub_key), f"unknown flag of section {name} (known: {known})"
                    )
                out.update(_flags(where, {sub_key: sub_value}, path, algo))
            continue
        if name in RESERVED:
            raise where.error(path, f"not a study flag: {RESERVED[name]}")
        if name not in fields:
            close = difflib.get_close_matches(name, list(fields), n=3, cutoff=0.6)
            hint = f"; did you mean {', '.join(c.replace('_', '-') for c in close)}?"
            raise where.error(path, "unknown flag" + (hint if close else ""))
        section = fields[name].section
        why = misplaced_section(algo, section) if algo is not None and section else None
        if why:
            raise where.error(path, why)
        try:
            out[name] = (path, fields[name].coerce(value))
        except ValueError as e:
            raise where.error(path, str(e)) from None
    return out


def _build_config(
    where: Where,
    algo: str,
    flags: dict[str, tuple[tuple[str, ...], Any]],
    table_keys: tuple[str, ...],
    fixed: dict[str, Any],
) -> TrainConfig:
    from guidedrl.config import config_from_flags

    fields = _flag_fields()
    read = {  # a [defaults] flag of a section this algorithm does not read is left out
        name: value
        for name, (_, value) in flags.items()
        if fields[name].section is None or fields[name].section in SECTIONS[algo]
    }
    try:
        return config_from_flags({"algo": algo, **read, **fixed})
    except ConfigError as e:
        # Point at the flag the message names, if the file set it; else at the table.
        keys = table_keys
        for name, (path, _) in flags.items():
            if re.search(rf"--{re.escape(name.replace('_', '-'))}\b", str(e)):
                keys = path
                break
        raise where.error(keys, str(e)) from None


# --- the study file -------------------------------------------------------------------


def _str_list(
    where: Where, data: dict, key: str, default: list[str] | None, at: tuple[str, ...] = ()
) -> list[str]:
    """``data[key]`` as a non-empty list of distinct strings (a string: a list of one);
    ``at`` is the key path of ``data`` in the file, for the error's line."""
    value = data.get(key, default)
    if value is None:
        raise where.error(at, f"missing {key}")
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise where.error((*at, key), f"expected a non-empty list of strings, got {value!r}")
    if len(set(value)) != len(value):
        raise where.error((*at, key), f"duplicate entries in {value!r}")
    return value


def _positive_int(where: Where, keys: tuple[str, ...], value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise where.error(keys, f"expected a positive integer, got {value!r}")
    return value


def _choose(where: Where, keys: tuple[str, ...], value: str, known: tuple[str, ...], what: str):
    if value in known:
        return
    close = difflib.get_close_matches(value, list(known), n=2, cutoff=0.5)
    hint = f"; did you mean {' or '.join(close)}?" if close else ""
    raise where.error(keys, f"unknown {what} {value!r}{hint} (known: {', '.join(known)})")


def _envs(where: Where, data: dict) -> dict[str, str]:
    """The ``env`` entries: ``{id: observability}`` (``custom`` where a list gives none)."""
    value = data.get("env")
    if value is None:
        return {}
    if isinstance(value, dict):
        for env, obs in value.items():
            if not isinstance(obs, str):
                raise where.error(("env", env), f"expected an observability, got {obs!r}")
            _choose(where, ("env", env), obs, STUDY_OBSERVABILITIES, "observability")
        entries = dict(value)
    else:
        entries = dict.fromkeys(_str_list(where, data, "env", None), "custom")
    for env in entries:
        if not bare_id(env) or env.startswith(":"):
            raise where.error(("env",), f"expected an environment id (or module:id), got {env!r}")
    seen: dict[str, str] = {}
    for env in entries:
        if env_dir(env) in seen:
            raise where.error(
                ("env",),
                f"{seen[env_dir(env)]!r} and {env!r} would share the run directory "
                f"{env_dir(env)}-<observability>",
            )
        seen[env_dir(env)] = env
    return entries


def _slice(path: Path, flag: str, only: list[str] | None, known: list[str]) -> list[str]:
    """The entries of ``known`` named in ``only`` (all of them when ``only`` is None)."""
    if only is None:
        return known
    if not only:
        raise ConfigError(f"{flag} needs at least one name")
    for name in only:
        if name not in known:
            raise ConfigError(f"{flag} {name}: not in {path} (it has: {', '.join(known)})")
    return [k for k in known if k in only]


def _read(path: Path) -> tuple[Where, dict]:
    """The file's text as TOML, its top-level keys checked; errors name the line."""
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"cannot read study file {path}: {e.strerror or e}") from None
    where = Where(path, text)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.fullmatch(r"(.*) \(at line (\d+), column (\d+)\)", str(e))
        loc = f"{path}:{m.group(2)}:{m.group(3)}" if m else str(path)
        raise ConfigError(f"{loc}: invalid TOML: {m.group(1) if m else e}") from None
    for key in data:
        if key not in STUDY_KEYS:
            close = difflib.get_close_matches(key, STUDY_KEYS, n=2, cutoff=0.6)
            hint = f"; did you mean {' or '.join(close)}?" if close else ""
            raise where.error((key,), f"unknown study key{hint} (known: {', '.join(STUDY_KEYS)})")
    return where, data


def _seeds_value(where: Where, keys: tuple[str, ...], value: Any) -> list[int]:
    """A ``seeds`` value: a count (seeds 0..N-1) or a list of distinct seeds >= 0."""
    if isinstance(value, int) and not isinstance(value, bool):
        return list(range(_positive_int(where, keys, value)))
    if not (
        isinstance(value, list)
        and value
        and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)
        and len(set(value)) == len(value)
    ):
        raise where.error(keys, f"expected a count or a list of distinct seeds >= 0, got {value!r}")
    return value


def version_key(version: object) -> tuple[int, ...]:
    """A guidedrl version's sort key: ``"0.5.0"`` and ``"0.5"`` are ``(0, 5)`` (trailing
    zeros dropped); anything that does not start with a dotted number (no version saved)
    sorts first."""
    m = _VERSION.match(version) if isinstance(version, str) else None
    parts = [int(part) for part in m.group(0).split(".")] if m else []
    while len(parts) > 1 and parts[-1] == 0:  # "0.5" is "0.5.0"
        parts.pop()
    return tuple(parts) if m else (-1,)


def _retrain_before(where: Where, keys: tuple, table: dict, default: str | None) -> str | None:
    """A ``retrain-before`` key (a version such as ``"0.5.0"``), validated; ``default``
    where the table has none."""
    import guidedrl

    value = table.get(keys[-1], default) if isinstance(table, dict) else default
    if value is not None and not (isinstance(value, str) and _VERSION.fullmatch(value)):
        raise where.error(keys, f'expected a guidedrl version such as "0.5.0", got {value!r}')
    if value is not None and version_key(value) > version_key(guidedrl.__version__):
        raise where.error(
            keys, f"{value} is newer than this guidedrl ({guidedrl.__version__}): every run "
            "it trains would be older than it"
        )  # fmt: skip
    return value


def _seed_list(where: Where, data: dict) -> list[int]:
    """The file's seeds (a count or a list): every row's, unless its table says its own."""
    return _seeds_value(where, ("seeds",), data.get("seeds", 1))


def _budget_and_out(where: Where, data: dict, budget, out, path: Path) -> tuple[int, Path]:
    if budget is not None:
        check_count("--budget", budget)
    elif "budget" in data:
        budget = _positive_int(where, ("budget",), data["budget"])
    else:
        raise where.error((), "missing budget (environment steps per run)")
    if out is None:
        out = data.get("out", f"results/{path.stem}")
        if not isinstance(out, str) or not out:
            raise where.error(("out",), f"expected a directory name, got {out!r}")
    # absolute (Ray workers need not share our cwd); "~" is the home directory
    return budget, Path(out).expanduser().resolve()


def _publish(where: Where, data: dict, out: Path) -> Path | None:
    value = data.get("publish")
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise where.error(("publish",), f"expected a directory name, got {value!r}")
    publish = Path(value).expanduser().resolve()
    if publish == out or out in publish.parents or publish in out.parents:
        raise where.error(
            ("publish",), f"{value!r} must lie outside out ({out}), and out outside it"
        )
    return publish


def _fixed(where: Where, data: dict, budget: int) -> dict[str, Any]:
    """What every run of the study shares: its budget and the ``[eval]`` settings."""
    fixed: dict[str, Any] = {"steps": budget, "progress": False, "threads": 1}
    ev = data.get("eval", {})
    if not isinstance(ev, dict):
        raise where.error(("eval",), "expected a table [eval] with every and episodes")
    for key, value in ev.items():
        if key not in EVAL_KEYS:
            raise where.error(
                ("eval", key), f"unknown eval setting (known: {', '.join(EVAL_KEYS)})"
            )
        fixed[EVAL_KEYS[key]] = _positive_int(where, ("eval", key), value)
    return fixed


def _cells(
    where: Where, data: dict, envs: dict[str, str], path: Path, only_tasks, only_observability
) -> list[tuple]:
    """``(task or env id, observability, env id, directory)`` of every cell, in the
    file's order, less those a ``--tasks`` / ``--observability`` slice leaves out
    (``envs``: the file's ``env`` entries, :func:`_envs`)."""
    if "tasks" not in data and not envs:
        raise where.error((), "missing tasks (or env: environment ids)")
    tasks = _str_list(where, data, "tasks", None) if "tasks" in data else []
    for i, task in enumerate(tasks):
        _choose(where, ("tasks",), task, _tasks(), f"task (entry {i + 1})")
    observabilities = _str_list(where, data, "observability", ["partial"])
    for obs in observabilities:
        _choose(where, ("observability",), obs, OBSERVABILITIES, "observability")
    kept = _slice(path, "--tasks", only_tasks, [*tasks, *envs])
    said = list(dict.fromkeys([*(observabilities if tasks else []), *envs.values()]))
    kept_obs = _slice(path, "--observability", only_observability, said)
    observabilities = [o for o in observabilities if o in kept_obs]
    version = data.get("version", "v4")
    if not isinstance(version, str):
        raise where.error(("version",), f'expected a string such as "v4", got {version!r}')
    _choose(where, ("version",), version, VERSIONS, "version")
    cells = [
        (task, obs, task_id(task, obs, version), f"{task}-{obs}")
        for obs in observabilities
        for task in tasks
        if task in kept
    ]
    return cells + [
        (env, obs, env, f"{env_dir(env)}-{obs}")
        for env, obs in envs.items()
        if env in kept and obs in kept_obs
    ]


@dataclass(frozen=True)
class _Placement:
    """Where one algorithm table runs: its ``observability``, ``tasks`` and ``seeds``
    keys. ``tasks`` names tasks (or env ids: every observability) or cells
    (``<task>-<observability>``); ``seeds`` maps such a name, or ``default``, to seeds.
    None: every cell / the study's seeds."""

    observabilities: tuple[str, ...] | None = None
    tasks: tuple[str, ...] | None = None
    seeds: dict[str, tuple[int, ...]] | None = None

    def keeps(self, task: str, obs: str, cell: str) -> bool:
        return (self.observabilities is None or obs in self.observabilities) and (
            self.tasks is None or task in self.tasks or cell in self.tasks
        )

    def seeds_of(self, task: str, cell: str, study: list[int]) -> list[int]:
        """The cell's seeds: its own entry, its task's, ``default``, or the study's."""
        for name in (cell, task, "default"):
            if self.seeds is not None and name in self.seeds:
                return list(self.seeds[name])
        return study


def _placement(where: Where, keys: tuple[str, ...], table: dict, names: list[str]) -> _Placement:
    """The table's placement keys, validated (``names``: the tasks, env ids and cells the
    file may name)."""
    obs = tasks = seeds = None
    if "observability" in table:
        obs = tuple(_str_list(where, table, "observability", None, keys))
        for o in obs:
            _choose(where, (*keys, "observability"), o, STUDY_OBSERVABILITIES, "observability")
    if "tasks" in table:
        tasks = tuple(_str_list(where, table, "tasks", None, keys))
        for task in tasks:
            _choose(where, (*keys, "tasks"), task, tuple(names), "task or cell of this study")
    if "seeds" in table:
        value = table["seeds"]
        if not isinstance(value, dict):
            seeds = {"default": tuple(_seeds_value(where, (*keys, "seeds"), value))}
        else:
            seeds = {}
            for name, v in value.items():
                if name != "default":
                    _choose(where, (*keys, "seeds", name), name, tuple(names), "task or cell")
                seeds[name] = tuple(_seeds_value(where, (*keys, "seeds", name), v))
    return _Placement(obs, tasks, seeds)


def _names(where: Where, data: dict, envs: dict[str, str]) -> list[str]:
    """What an algorithm table's ``tasks`` and ``seeds`` may name: the file's tasks and
    env ids, and their cells ``<task>-<observability>`` (the file's observabilities)."""
    tasks = _str_list(where, data, "tasks", None) if "tasks" in data else []
    observabilities = _str_list(where, data, "observability", ["partial"])
    cells = [f"{t}-{o}" for t in tasks for o in observabilities]
    return [*tasks, *envs, *cells, *(f"{env_dir(e)}-{o}" for e, o in envs.items())]


def _algorithm(
    where: Where, alg_name: str, table: Any, default_flags: dict, cells: list[str]
) -> tuple[str, dict, _Placement]:
    """``(algo, flags, placement)`` of the table ``[algorithms.<alg_name>]``, validated;
    the placement (its ``observability``, ``tasks`` and ``seeds`` keys) limits the
    algorithm to those cells and seeds."""
    keys = ("algorithms", alg_name)
    if not isinstance(table, dict):
        raise where.error(keys, "expected a table with algo = ... and flags")
    placement = _placement(where, keys, table, cells)
    table = {k: v for k, v in table.items() if k not in ROW_KEYS}
    if not _NAME.fullmatch(alg_name):
        raise where.error(keys, "algorithm names become directory names: use A-Z a-z 0-9 _ . + -")
    algo = table.get("algo")
    if algo is None:
        raise where.error(keys, f"missing algo (one of {', '.join(ALGOS)})")
    if not isinstance(algo, str):
        raise where.error((*keys, "algo"), f"expected a string, got {algo!r}")
    _choose(where, (*keys, "algo"), algo, ALGOS, "algorithm")
    own = _flags(where, {k: v for k, v in table.items() if k != "algo"}, keys, algo)
    return algo, {**default_flags, **own}, placement


_ROW_REF = re.compile(r"\{row:([^{}]+)\}")


def _teacher_row(where: Where, alg_name: str, flags: dict, rows: dict) -> str | None:
    """The row a ``teacher = "{row:NAME}"`` flag names (validated), or None."""
    path, teacher = flags.get("teacher", (None, None))
    m = _ROW_REF.fullmatch(teacher) if isinstance(teacher, str) else None
    if m is None:
        return None
    name = m.group(1)
    if name not in rows or name == alg_name:
        others = ", ".join(n for n in rows if n != alg_name) or "none"
        raise where.error(path, f"{teacher} names no other algorithm of this file ({others})")
    return name


def _row_runs(
    where: Where, row: tuple, cells: list, seeds: list[int], skipped: list[str], fixed: dict,
    out_dir: Path, rows: dict,
) -> list[tuple[StudyRun, int]]:  # fmt: skip
    """One algorithm table's runs on the kept cells, each with its seed's position in the
    row's seeds; a privileged row's fully observable cells are left out with a note in
    ``skipped``. ``fixed`` holds what every run shares; ``rows`` every table of the file
    (a ``{row:NAME}`` teacher's)."""
    alg_name, algo, flags, placement, retrain = row
    teacher = _teacher_row(where, alg_name, flags, rows)
    runs = []
    for task, obs, env, cell_dir in cells:
        if not placement.keeps(task, obs, cell_dir):
            continue
        if obs == "full" and algo in PRIVILEGED_ALGOS and not reports_state_when_full(env):
            what = "fully observable tasks" if task != env else f"{env} (full)"
            note = (
                f"{alg_name} ({algo}) skipped on {what}: it trains on the privileged "
                "state that only the partially observable ids report"
            )
            if note not in skipped:
                skipped.append(note)
            continue
        for i, seed in enumerate(placement.seeds_of(task, cell_dir, seeds)):
            run_dir = out_dir / cell_dir / alg_name / f"seed{seed}"
            cell = {**fixed, "env": env, "seed": seed, "out": str(run_dir)}
            own = flags
            if teacher is not None:
                theirs = rows[teacher][2]
                if not (
                    theirs.keeps(task, obs, cell_dir)
                    and seed in theirs.seeds_of(task, cell_dir, seeds)
                ):
                    raise where.error(
                        flags["teacher"][0],
                        f"{{row:{teacher}}} has no run on {cell_dir} seed {seed} to teach "
                        f"{alg_name}'s",
                    )
                path = str(out_dir / cell_dir / teacher / f"seed{seed}")
                own = {**flags, "teacher": (flags["teacher"][0], path)}
            cfg = _build_config(where, algo, own, ("algorithms", alg_name), cell)
            runs.append((StudyRun(task, obs, alg_name, seed, cfg, retrain), i))
    return runs


def _in_order(order: str, placed: list[tuple[StudyRun, int]], cells: list) -> list[StudyRun]:
    """The runs in the study's ``order`` (module docs); stable: the file's order within."""
    if order == "task":
        names = list(dict.fromkeys(task for task, *_ in cells))
        obs = list(dict.fromkeys(o for _, o, *_ in cells))
        placed = sorted(
            placed, key=lambda p: (names.index(p[0].task), obs.index(p[0].observability))
        )
    elif order == "seed":
        placed = sorted(placed, key=lambda p: p[1])  # seed 0 of every row, then seed 1, ...
    return [run for run, _ in placed]


def load_study(
    path: str | Path,
    out: str | Path | None = None,
    budget: int | None = None,
    seeds: int | None = None,
    *,
    tasks: list[str] | None = None,
    algorithms: list[str] | None = None,
    observability: list[str] | None = None,
) -> Study:
    """Parse and validate a study file; builds (and so validates) every run's config.

    ``out`` overrides the file's output directory, ``budget`` its steps, ``seeds`` keeps
    the first N of its seeds; ``tasks``, ``algorithms`` and ``observability`` keep only
    those entries of the file (a slice: the same run directories as the whole study).
    Nothing is written.
    """
    path = Path(path)
    where, data = _read(path)
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise where.error(("name",), f"expected a non-empty string, got {name!r}")
    envs = _envs(where, data)
    cells = _cells(where, data, envs, path, tasks, observability)
    seed_list = _seed_list(where, data)
    if seeds is not None:
        check_count("--seeds", seeds)
    overridden = out is not None or budget is not None  # a smoke run: never published
    budget, out_dir = _budget_and_out(where, data, budget, out, path)
    fixed = _fixed(where, data, budget)
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise where.error(("defaults",), "expected a table of flags")
    default_flags = _flags(where, defaults, ("defaults",), None)
    tables = data.get("algorithms")
    if not isinstance(tables, dict) or not tables:
        raise where.error(
            ("algorithms",), "expected one or more tables [algorithms.NAME] with algo = ..."
        )
    order = data.get("order", "algorithm")
    if not isinstance(order, str):
        raise where.error(("order",), f"expected one of {', '.join(ORDERS)}, got {order!r}")
    _choose(where, ("order",), order, ORDERS, "order")
    names = _names(where, data, envs)
    rows = {}  # name: (algo, flags, placement), every table validated, sliced or not
    retrain = _retrain_before(where, ("retrain-before",), data, None)
    retrains = {}  # name: its retrain-before (the file's where its table has none)
    for alg_name, table in tables.items():
        rows[alg_name] = _algorithm(where, alg_name, table, default_flags, names)
        keys = ("algorithms", alg_name, "retrain-before")
        retrains[alg_name] = _retrain_before(where, keys, table, retrain)
    keep = _slice(path, "--algorithms", algorithms, list(tables))
    whole = tasks is None and observability is None and algorithms is None
    skipped: list[str] = []
    placed = []  # (run, its seed's position in its row's seeds)
    for alg_name in keep:
        row = (alg_name, *rows[alg_name], retrains[alg_name])
        mine = _row_runs(where, row, cells, seed_list, skipped, fixed, out_dir, rows)
        if whole and not mine and not any(n.startswith(f"{alg_name} (") for n in skipped):
            raise where.error(("algorithms", alg_name), "runs nowhere: its tasks and "
                              "observability name no cell of this file")  # fmt: skip
        placed += mine
    if seeds is not None:
        most = max((i + 1 for _, i in placed), default=0)
        if seeds > most:
            raise ConfigError(f"--seeds {seeds}: the rows of {path} have at most {most} seeds")
        placed = [(r, i) for r, i in placed if i < seeds]
    if not placed:
        raise where.error((), "no runs: every algorithm was skipped")
    runs = _in_order(order, placed, cells)
    publish = None if overridden else _publish(where, data, out_dir)
    if publish is None and not overridden and any(retrains.values()):
        raise where.error(
            ("retrain-before",),
            "needs publish: a stale published run stays until the run "
            "that replaces it, trained in out, finishes",
        )
    every_seed = tuple(sorted({r.seed for r in runs}))
    return Study(path, name, out_dir, budget, every_seed, tuple(runs), tuple(skipped), publish)

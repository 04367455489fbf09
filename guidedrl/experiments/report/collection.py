"""Where runs come from: run discovery under the given directories, grouped by study
output or directory, with the checks that refuse to pool runs that do not belong
together."""

from __future__ import annotations

import re
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from guidedrl.envs.ids import STUDY_OBSERVABILITIES, env_dir, parse_id
from guidedrl.errors import GuidedRLError
from guidedrl.experiments.report.cells import Cell, CellRun, run_role, task_key
from guidedrl.experiments.report.reference import flat, given_text
from guidedrl.experiments.runs import find_runs, read_run


def _study_observability(path: Path, env: str, task: str, obs: str) -> str | None:
    """The observability of a run laid out as a study's (``<cell>/<algorithm>/seed<k>``):
    the task's, or for an id of a study's ``env`` list what the study said of it (its
    cell is ``<id with / as ->-<observability>``); None for a run laid out otherwise."""
    if not re.fullmatch(r"seed\d+", path.name):
        return None
    cell = path.parent.parent.name
    if cell == f"{task}-{obs}":
        return obs
    return next((o for o in STUDY_OBSERVABILITIES if cell == f"{env_dir(env)}-{o}"), None)


def _read_run(path: Path) -> CellRun:
    run = read_run(path)
    task, obs, version = parse_id(run.config["env"])
    said = _study_observability(path, run.config["env"], task, obs)
    label = run.label if said is None else path.parent.name
    obs = said or obs
    return CellRun(run, task, obs, version, label)


def shown(path: Path) -> str:
    """``path`` relative to the working directory when under it (no machine paths in
    committed reports), else absolute."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


STUDY_DEPTH = 3  # a study's runs are OUT/<task>-<observability>/<algorithm>/seed<k>
MAX_SOURCES_SHOWN = 10


def _source(path: Path) -> tuple[Path, bool]:
    """The study output holding run ``path`` (a directory with ``status.json`` at most
    :data:`STUDY_DEPTH` levels up), else the directory holding it; and whether it is a
    study."""
    for parent in path.parents[:STUDY_DEPTH]:
        if (parent / "status.json").is_file():
            return parent, True
    return path.parent, False


@dataclass
class Source:
    """Runs found in one place: a study's output directory or a plain directory."""

    path: Path
    study: bool
    runs: list[CellRun] = field(default_factory=list)

    def describe(self) -> str:
        complete = sum(r.complete for r in self.runs)
        found = sorted({r.version for r in self.runs if r.version})
        versions = f"version{'s' * (len(found) > 1)} {'/'.join(found) or '-'}"
        budgets = " / ".join(f"{b:,}" for b in sorted({r.budget for r in self.runs}))
        left = f", {len(self.runs) - complete} not finished" if complete < len(self.runs) else ""
        kind = "study" if self.study else "directory"
        return (
            f"{shown(self.path)} ({kind}): {len(self.runs)} run{'s' * (len(self.runs) > 1)}"
            f"{left}; {versions}; budget{'s' * (' / ' in budgets)} {budgets} steps"
        )


@dataclass
class Collection:
    """The runs under some directories, where they came from, and what to warn about."""

    runs: list[CellRun]
    sources: list[Source]
    warnings: list[str]
    nested: dict[Path, int] = field(default_factory=dict)  # left-out study -> its runs
    privileged_left: dict[Path, int] = field(default_factory=dict)  # --baselines' others

    @property
    def complete(self) -> list[CellRun]:
        return [r for r in self.runs if r.complete]

    @property
    def incomplete(self) -> list[CellRun]:
        return [r for r in self.runs if not r.complete]

    def summary(self) -> list[str]:
        """``read N runs from M places:`` and one line per place (the first ten)."""
        n, m = len(self.runs), len(self.sources)
        lines = [f"read {n} run{'s' * (n > 1)} from {m} place{'s' * (m > 1)}:"]
        lines += [f"  {src.describe()}" for src in self.sources[:MAX_SOURCES_SHOWN]]
        if m > MAX_SOURCES_SHOWN:
            rest = self.sources[MAX_SOURCES_SHOWN:]
            k = sum(len(s.runs) for s in rest)
            lines.append(
                f"  ... and {len(rest)} more place{'s' * (len(rest) > 1)} ({k} run{'s' * (k > 1)})"
            )
        for where, k in self.privileged_left.items():
            lines.append(
                f"  left out {shown(where)}: {k} run{'s' * (k > 1)} that read the state "
                "(--baselines reads the non-privileged rows only)"
            )
        for where, k in self.nested.items():
            lines.append(
                f"  left out {shown(where)}: {k} run{'s' * (k > 1)} of a study inside the "
                "study reported (name it to report it too)"
            )
        return lines


def mixing_error(cells: list[Cell]) -> str | None:
    """Why some cell pools runs that are not seeds of one configuration, or None."""
    for c in cells:
        first = c.runs[0]
        for r in c.runs[1:]:
            a, b = flat(first.config), flat(r.config)
            diff = sorted(k for k in a.keys() & b.keys() if a[k] != b[k])
            if diff:
                k = diff[0]
                return (
                    f"{cell_name(c)} would pool runs of different configurations: "
                    f"{shown(first.path)} has {k} {given_text(a[k])}, {shown(r.path)} has "
                    f"{given_text(b[k])}"
                    + (f" (and {len(diff) - 1} more)" if len(diff) > 1 else "")
                    + ". Report each on its own, or name their algorithms apart"
                )
        seen: dict[int, CellRun] = {}
        for r in c.runs:
            seed = int(r.config["seed"])
            if seed in seen:
                return (
                    f"{cell_name(c)} has seed {seed} twice ({shown(seen[seed].path)} and "
                    f"{shown(r.path)}): runs of different studies? Report each on its own"
                )
            seen[seed] = r
    return None


def cell_name(c: Cell) -> str:
    version = f" ({c.version})" if c.version else ""
    return f"{c.task}{version} {c.observability} {c.algorithm} at {c.budget:,} steps"


def collect(dirs: list[str | Path], baselines: list[str | Path] = ()) -> Collection:
    """Every run under ``dirs``, and the non-privileged runs under ``baselines`` (rows
    that never read the state, :func:`~guidedrl.experiments.report.cells.run_role`: what
    a study of new privileged designs is compared with, without the other study's own
    privileged rows of the same names), grouped by where they came from; warnings for
    runs of several places or task versions. :class:`GuidedRLError` if there is none."""
    if isinstance(dirs, str | Path):
        dirs = [dirs]
    resolved = [Path(d).resolve() for d in dirs]
    beside = [Path(b).resolve() for b in baselines]
    for b, r in zip(baselines, beside, strict=True):
        if any(r == d or r in d.parents or d in r.parents for d in resolved):
            raise GuidedRLError(
                f"--baselines {b}: it overlaps a reported DIR; name each place once"
            )
    paths = find_runs([*dirs, *baselines])
    if not paths:
        shown = ", ".join(map(str, dirs))
        raise GuidedRLError(f"no run directories (config.json + progress.csv) under {shown}")
    named = [*resolved, *beside]
    studies = [d for d in named if (d / "status.json").is_file()]
    runs: list[CellRun] = []
    sources: dict[Path, Source] = {}
    nested: dict[Path, int] = defaultdict(int)
    left_privileged: dict[Path, int] = defaultdict(int)
    for p in paths:
        where, study = _source(p)
        # A study kept inside another (a pilot under results/pomdp/pilots/) is a study of
        # its own: reported when named, not mixed into the rows of the study around it.
        if study and where not in named and any(s in where.parents for s in studies):
            nested[where] += 1
            continue
        r = _read_run(p)
        if any(b == p or b in p.parents for b in beside) and run_role(r.config) != "baseline":
            left_privileged[where] += 1
            continue
        runs.append(r)
        sources.setdefault(where, Source(where, study)).runs.append(r)
    if not runs:
        raise GuidedRLError(
            f"the runs under {', '.join(map(str, dirs))} all belong to studies inside it "
            f"({', '.join(map(shown, nested))}); name one of those to report it"
        )
    found = Collection(
        runs, sorted(sources.values(), key=lambda s: str(s.path)), [], dict(nested),
        dict(left_privileged),
    )  # fmt: skip
    if len(found.sources) > 1:
        found.warnings.append(
            f"runs of {len(found.sources)} places are reported together; a cell pools runs "
            "of several places only when their configurations agree"
        )
    versions: dict[str, set[str]] = defaultdict(set)
    for r in runs:
        versions[r.task].add(r.version)
    for task, vs in sorted(versions.items(), key=lambda kv: task_key(kv[0])):
        if len(vs) > 1:
            found.warnings.append(
                f"{task} has runs of versions {', '.join(sorted(vs))}: different tasks whose "
                "returns are not comparable, kept in separate rows"
            )
    return found


def default_out(dirs: list[str | Path]) -> Path:
    """Where ``guidedrl report DIR...`` writes without ``--out``: ``./report-<DIR's name>``
    for one directory, ``./report`` for several; never inside a scanned directory (then
    :class:`GuidedRLError` asks for ``--out``)."""
    resolved = [Path(d).resolve() for d in dirs]
    out = Path(f"report-{resolved[0].name}" if len(resolved) == 1 else "report")
    target = out.resolve()
    for given, d in zip(dirs, resolved, strict=True):
        if target == d or d in target.parents:
            raise GuidedRLError(
                f"the default report directory {out} would be inside {given}, which is "
                "being searched for runs; pass --out"
            )
    return out

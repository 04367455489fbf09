"""Running a study: every run of a study file (:mod:`guidedrl.experiments.study_file`)
trained here or on Ray by :mod:`guidedrl.experiments.runner`.

Runs live in ``OUT/<task>-<observability>/<algorithm>/seed<k>``. Finished runs (with
``policy.safetensors``) are skipped, interrupted ones resumed from their last checkpoint
or restarted, failures reported per run. A finished run whose saved config differs from
the study's (another budget, changed flags) is an error, not a silent skip. How many
runs at a time: ``benchmarks/README.md`` (section "Studies: runs side by side").
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from guidedrl.errors import ConfigError
from guidedrl.experiments.status import FINISHED, Kind, RunStatus
from guidedrl.experiments.study_file import Study, StudyRun, load_study
from guidedrl.files import atomic_write


@dataclass
class StudySummary:
    """What :func:`run_study` did: ``status[run_dir]`` is a
    :class:`~guidedrl.experiments.status.RunStatus`, written ``done``, ``skipped
    (finished)``, ``skipped (in use by ...)`` or ``failed: <reason>``."""

    study: Study
    status: dict[str, RunStatus]
    notes: list[str] = dataclasses.field(default_factory=list)  # from the runner

    @property
    def done(self) -> list[str]:
        return self._of(Kind.DONE)

    @property
    def finished_before(self) -> list[str]:
        return self._of(Kind.FINISHED)

    @property
    def elsewhere(self) -> list[str]:
        """Runs another process was training (``skipped (in use by ...)``)."""
        return self._of(Kind.IN_USE)

    @property
    def failed(self) -> dict[str, RunStatus]:
        return {d: s for d, s in self.status.items() if s.kind is Kind.FAILED}

    def _of(self, kind: Kind) -> list[str]:
        return [d for d, s in self.status.items() if s.kind is kind]

    @property
    def ok(self) -> bool:
        return not self.failed

    def __str__(self) -> str:
        lines = [
            f"study {self.study.name}: {len(self.status)} runs in {self.study.out}: "
            f"{len(self.done)} done, {len(self.finished_before)} finished before, "
            + (f"{len(self.elsewhere)} in use by another process, " if self.elsewhere else "")
            + f"{len(self.failed)} failed"
        ]
        lines += [f"  note: {note}" for note in [*self.study.skipped, *self.notes]]
        lines += [f"  FAILED {d}: {s.headline}" for d, s in self.failed.items()]
        return "\n".join(lines)


def check_finished_runs(study: Study) -> None:
    """Refuse to skip a finished run whose saved config is not the one the study asks for."""
    from guidedrl.experiments.one_run import config_differences
    from guidedrl.lock import is_finished

    stale = []
    for run in study.runs:
        finished = is_finished(run.config.run_dir)
        differ = config_differences(run.config) if finished else None
        if differ:
            raise ConfigError(
                f"{run.config.run_dir} holds a finished run with another config "
                f"({', '.join(differ[:3])}); choose another --out or remove that run"
            )
        if finished and study.publish is not None and run.stale(saved_config(run.config.run_dir)):
            stale.append(run)
    if stale:
        more = f" and {len(stale) - 1} more" if len(stale) > 1 else ""
        raise ConfigError(
            f"{stale[0].config.run_dir}{more} hold finished runs older than the study's "
            f"retrain-before {stale[0].retrain_before}; remove them from out to train them "
            "again"
        )


def saved_config(run_dir: str | Path) -> dict:
    """A run directory's config.json ({} where it has no readable one)."""
    try:
        saved = json.loads((Path(run_dir) / "config.json").read_text())
    except (OSError, ValueError):
        return {}
    return saved if isinstance(saved, dict) else {}


def published(study: Study, run_dir: str | Path) -> Path | None:
    """Where the study publishes ``run_dir`` (None without ``publish``)."""
    if study.publish is None:
        return None
    try:
        return study.publish / Path(run_dir).resolve().relative_to(study.out.resolve())
    except ValueError:
        return None


def finished_in_publish(study: Study, run: StudyRun) -> bool:
    """A run not finished in OUT whose published copy is finished, with the same config
    and not older than the run's ``retrain-before``: done, though its OUT is gone (a
    fresh machine, another home directory)."""
    from guidedrl.experiments.one_run import config_differences
    from guidedrl.lock import is_finished

    config = run.config
    dest = published(study, config.run_dir)
    if dest is None or is_finished(config.run_dir) or not is_finished(dest):
        return False
    if run.stale(saved_config(dest)):  # trained again (stale_in_publish)
        return False
    return not config_differences(dataclasses.replace(config, out=str(dest)))


def stale_in_publish(study: Study, run: StudyRun) -> bool:
    """Whether the run's published copy is finished but older than its ``retrain-before``
    (trained again)."""
    from guidedrl.lock import is_finished

    dest = published(study, run.config.run_dir)
    return dest is not None and is_finished(dest) and run.stale(saved_config(dest))


def run_study(
    path: str | Path,
    out: str | Path | None = None,
    budget: int | None = None,
    seeds: int | None = None,
    backend: str = "local",
    workers: int = 2,
    address: str | None = None,
    *,
    retries: int | None = None,
    tasks: list[str] | None = None,
    algorithms: list[str] | None = None,
    observability: list[str] | None = None,
    command: str | None = None,
    progress: bool = True,
    log=print,
) -> StudySummary:
    """Run every run of the study file at ``path`` that is not finished yet.

    ``backend="local"`` trains ``workers`` single-threaded runs at a time on this
    machine; ``backend="ray"`` makes each run a Ray task (``ray.init(address=address)``,
    or a local Ray instance with ``workers`` CPUs when no address is given); a run whose
    Ray worker or node is lost is submitted again up to ``retries`` times
    (:mod:`~guidedrl.experiments.cluster`). Failed runs are reported in the summary;
    they do not stop the others. ``tasks``, ``algorithms``
    and ``observability`` run a slice of the file (:func:`load_study`).

    OUT keeps a copy of the study file (under its own name), ``status.json`` (every run
    this or an earlier call of a study into OUT ran, with its status) and, when
    ``command`` is given, the command line appended to ``commands.txt``. A study with a
    ``publish`` directory copies every finished run there as it finishes (and those
    finished before, at the start), without checkpoints or whole-agent files
    (:func:`publish_runs`). ``status.json`` records each run's status as the run ends
    (and the whole call's at its end), so that a long study's file is never stale.
    """
    from guidedrl.experiments.runner import run_all

    _check_backend(backend, workers, address, retries)
    study = load_study(
        path, out, budget, seeds, tasks=tasks, algorithms=algorithms, observability=observability
    )
    check_finished_runs(study)
    for note in study.skipped:
        log(f"note: {note}")
    _open_out(study, command)
    notes: list[str] = []
    publish_runs(study, notes=notes)
    elsewhere = {r.config.run_dir for r in study.runs if finished_in_publish(study, r)}
    if elsewhere:
        log(f"note: {len(elsewhere)} runs finished in {study.publish} only: skipped")

    def on_end(cfg, st: RunStatus) -> None:
        # status.json says what became of each run as it ends, not only when the call
        # does: a 1M-step study's call lasts days, and its published copy with it.
        try:
            _record_status(study.out, StudySummary(study, {cfg.run_dir: st}, notes))
        except (OSError, ConfigError) as e:  # the runs go on; the call's end records it
            notes.append(f"status.json not updated after {cfg.run_dir}: {e}")
        publish_runs(study, [cfg.run_dir] if st.kind is Kind.DONE else [], notes)

    status = run_all(
        [r.config for r in study.runs if r.config.run_dir not in elsewhere],
        workers,
        log,
        backend=backend,
        address=address,
        progress=progress,
        retries=retries,
        notes=notes,
        on_end=on_end,
    )
    status |= dict.fromkeys(elsewhere, FINISHED)
    summary = StudySummary(
        study, {r.config.run_dir: status[r.config.run_dir] for r in study.runs}, notes
    )
    _record_status(study.out, summary)
    publish_runs(study, notes=summary.notes)  # with runs another process finished meanwhile
    return summary


def _open_out(study: Study, command: str | None) -> None:
    """OUT with a copy of the study file, its status.json and the command line."""
    study.out.mkdir(parents=True, exist_ok=True)
    (study.out / study.path.name).write_text(study.path.read_text())
    _inherit_published(study)
    # status.json marks OUT as a study's output from the start: a study inside another
    # directory (a pilot under results/pomdp/pilots/) stays out of that directory's
    # report even while, or after, its first call is killed.
    _record_status(study.out, StudySummary(study, {}))
    if command is not None:
        with open(study.out / "commands.txt", "a") as f:
            f.write(command + "\n")


def _inherit_published(study: Study) -> None:
    """A fresh OUT (a new machine) takes up what ``publish`` recorded of earlier calls:
    its ``commands.txt`` (when OUT has none) and the entries of its ``status.json`` that
    OUT's lacks, so that publishing OUT's files, which replaces them, loses no history."""
    if study.publish is None:
        return
    commands = study.publish / "commands.txt"
    if commands.is_file() and not (study.out / "commands.txt").exists():
        (study.out / "commands.txt").write_text(commands.read_text())
    earlier = _read_status(study.publish, study.publish / "status.json")
    status_file = study.out / "status.json"
    with _holding(status_file):
        current = _read_status(study.out, status_file)
        if set(earlier) - set(current):
            with atomic_write(status_file) as tmp:
                merged = earlier | current
                tmp.write_text(json.dumps(merged, indent=2, sort_keys=True) + "\n")


# What a published run leaves behind: its resumable state and whole-agent file (its lock
# and claim lie beside the run directory, not in it: guidedrl.lock.beside).
UNPUBLISHED = ("checkpoints", "agent.safetensors")


def publish_runs(
    study: Study, run_dirs: list[str] | None = None, notes: list[str] | None = None
) -> list[Path]:
    """Copy the study's finished runs (``run_dirs`` of them; None: every one) from OUT
    to its ``publish`` directory, without checkpoints or whole-agent files, with OUT's
    study file, ``status.json`` and ``commands.txt``; the run directories written.

    A run is copied whole beside its place and then renamed into it, so a killed copy
    never looks finished, and a retrained run leaves none of its old files. A published
    run with another config (another budget, other flags) is never overwritten, and a
    copy that fails (a full disk): each is a line in ``notes``, and the study goes on.
    Nothing without a ``publish`` directory."""
    import shutil

    from guidedrl.experiments.one_run import config_differences
    from guidedrl.lock import is_finished

    if study.publish is None:
        return []
    say = notes.append if notes is not None else print
    runs = {r.config.run_dir: r.config for r in study.runs}
    written = []
    for run_dir in runs if run_dirs is None else run_dirs:
        run, cfg = Path(run_dir), runs[run_dir]
        if not is_finished(run):
            continue
        dest = published(study, run)
        if _same_files(run, dest, ("policy.safetensors", "progress.csv", "config.json")):
            continue  # published already, unchanged since
        if config_differences(dataclasses.replace(cfg, out=str(dest))):
            say(f"not published: {dest} holds a run with another config")
            continue
        part = dest.with_name(f".{dest.name}.publishing")
        try:
            shutil.rmtree(part, ignore_errors=True)
            shutil.copytree(run, part, ignore=shutil.ignore_patterns(*UNPUBLISHED))
            shutil.rmtree(dest, ignore_errors=True)
            part.rename(dest)
        except OSError as e:
            say(f"not published: {run} -> {dest}: {e.strerror or e}")
            continue
        written.append(dest)
    try:
        study.publish.mkdir(parents=True, exist_ok=True)
        for name in (study.path.name, "status.json", "commands.txt"):
            if (study.out / name).is_file():
                shutil.copy2(study.out / name, study.publish / name)
    except OSError as e:
        say(f"not published: the study's files to {study.publish}: {e.strerror or e}")
    return written


def _same_files(a: Path, b: Path, names: tuple[str, ...]) -> bool:
    """Whether ``b`` holds each of ``names`` as ``a`` does (size and modification time,
    which a copy keeps)."""
    try:
        stats = [((a / n).stat(), (b / n).stat()) for n in names]
    except OSError:
        return False
    return all((x.st_size, x.st_mtime_ns) == (y.st_size, y.st_mtime_ns) for x, y in stats)


def _check_backend(backend: str, workers: int, address: str | None, retries) -> None:
    from guidedrl.experiments.cluster import require_ray
    from guidedrl.experiments.runner import BACKENDS, check_workers

    if backend not in BACKENDS:
        raise ConfigError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    check_workers(workers)
    if address is not None and backend != "ray":
        raise ConfigError("--address needs --backend ray")
    if retries is not None and backend != "ray":
        raise ConfigError("--retries needs --backend ray (a local run is not retried)")
    if backend == "ray":
        require_ray()


def _record_status(out: Path, summary: StudySummary) -> None:
    """Merge the summary into ``OUT/status.json``, one study process at a time (a run
    another process was training keeps the status that process records). Each status is
    written as its text (:meth:`~guidedrl.experiments.status.RunStatus.to_json`), as
    every earlier release wrote it. A run an earlier call trained (``done``) stays
    ``done`` when a later call skips it as finished."""
    status_file = out / "status.json"
    with _holding(status_file):
        merged = _read_status(out, status_file)
        for k, v in summary.status.items():
            key = _under(out, k)
            kept = v.kind is Kind.IN_USE or (v.kind is Kind.FINISHED and merged.get(key) == "done")
            if key not in merged or not kept:
                merged[key] = v.to_json()
        with atomic_write(status_file) as tmp:
            tmp.write_text(json.dumps(merged, indent=2, sort_keys=True) + "\n")


@contextlib.contextmanager
def _holding(path: Path, seconds: float = 60.0) -> Iterator[None]:
    """Hold ``path``'s lock, waiting while another study process writes it."""
    from guidedrl.lock import RunInUse, hold_run

    deadline = time.monotonic() + seconds
    lock = contextlib.ExitStack()
    while True:
        try:
            lock.enter_context(hold_run(path))
            break
        except RunInUse:
            if time.monotonic() > deadline:
                raise ConfigError(
                    f"{path} stayed locked by another process for {seconds:.0f} s"
                ) from None
            time.sleep(0.1)
    with lock:
        yield


def _read_status(out: Path, status_file: Path) -> dict[str, str]:
    """``status.json`` as {run relative to OUT: status text}, kept as written (an entry
    this release would not write survives the merge); empty when missing or unreadable.
    :func:`read_status` reads the statuses themselves."""
    try:
        earlier = json.loads(status_file.read_text())
    except (OSError, ValueError):
        return {}
    return {_under(out, k): v for k, v in earlier.items()} if isinstance(earlier, dict) else {}


def read_status(out: str | Path) -> dict[str, RunStatus]:
    """A study output's ``OUT/status.json`` as {run relative to OUT: its status}, in the
    text of this or any earlier release (empty when there is none);
    :class:`~guidedrl.errors.ConfigError` naming the entry that is no status."""
    out = Path(out)
    status: dict[str, RunStatus] = {}
    for run, text in _read_status(out, out / "status.json").items():
        try:
            status[run] = RunStatus.from_json(text)
        except ValueError as e:
            raise ConfigError(f"{out / 'status.json'}: {run}: {e}") from None
    return status


def _under(out: Path, run_dir: str | Path) -> str:
    """``run_dir`` relative to the study's OUT when under it (``status.json`` is committed
    with results: no machine paths in it), else as given."""
    try:
        return str(Path(run_dir).resolve().relative_to(Path(out).resolve()))
    except ValueError:
        return str(run_dir)


__all__ = [
    "StudySummary",
    "check_finished_runs",
    "load_study",
    "publish_runs",
    "stale_in_publish",
    "read_status",
    "run_study",
]

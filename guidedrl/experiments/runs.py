"""The one reader of run directories (``config.json`` + ``progress.csv``), used by the
report and by ``guidedrl plot``."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from guidedrl.config.provenance import current_names
from guidedrl.errors import GuidedRLError


@dataclass(frozen=True)
class RunDir:
    path: Path
    config: dict
    progress: dict[str, np.ndarray]  # column -> one value per row (NaN where empty)

    @property
    def label(self) -> str:
        """A plotted line's name: the algorithm and its history length."""
        return f"{self.config['algo']} H={self.config.get('history') or 0}"

    @property
    def steps(self) -> np.ndarray:
        return self.progress.get("step", np.zeros(0)).astype(np.int64)

    @property
    def returns(self) -> np.ndarray:
        return self.progress.get("eval_return_mean", np.zeros(0))

    @property
    def teacher_steps(self) -> int | None:
        """The environment steps of the teacher a distilled student learned from (the
        method's cost beside its own steps), or None for a run without one."""
        return teacher_steps(self.progress)


def teacher_steps(progress: dict[str, np.ndarray]) -> int | None:
    """The last ``teacher_steps`` of a run's progress columns (None: not a student)."""
    column = progress.get("teacher_steps")
    kept = column[~np.isnan(column)] if column is not None else np.zeros(0)
    return int(round(kept[-1])) if kept.size else None


def read_run(path: str | Path) -> RunDir:
    """Read a run directory; :class:`GuidedRLError` names what is missing or malformed."""
    path = Path(path)
    if not (path / "config.json").is_file():
        raise GuidedRLError(f"{path} is not a run directory (no config.json)")
    if not (path / "progress.csv").is_file():
        raise GuidedRLError(f"no progress.csv in {path}")
    try:
        cfg = current_names(json.loads((path / "config.json").read_text()))
        with open(path / "progress.csv", newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, ValueError) as e:
        raise GuidedRLError(f"cannot read run directory {path}: {e}") from None
    for key in ("env", "algo", "steps", "seed"):
        if key not in cfg:
            raise GuidedRLError(f"{path / 'config.json'} has no {key!r}; not a guidedrl run")
    columns = list(rows[0]) if rows else ["step", "eval_return_mean"]
    try:
        progress = {
            k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows])
            for k in columns
        }
        if "step" not in progress or "eval_return_mean" not in progress:
            raise KeyError("step or eval_return_mean")
    except (KeyError, TypeError, ValueError) as e:
        raise GuidedRLError(f"{path / 'progress.csv'} is malformed: {e}") from None
    return RunDir(path, cfg, progress)


def last_progress_row(path: str | Path) -> dict[str, str]:
    """The last row of a run's progress.csv, as text; ``OSError`` without the file,
    ``IndexError`` for a file with no row."""
    with open(Path(path) / "progress.csv", newline="") as f:
        return list(csv.DictReader(f))[-1]


def find_runs(dirs: list[str | Path]) -> list[Path]:
    """Every directory under ``dirs`` (or one of them) with config.json and progress.csv."""
    found: set[Path] = set()
    for d in dirs:
        d = Path(d)
        if not d.is_dir():
            raise GuidedRLError(f"not a directory: {d}")
        for cfg in [d / "config.json", *d.rglob("config.json")]:
            if cfg.is_file() and (cfg.parent / "progress.csv").is_file():
                found.add(cfg.parent.resolve())
    # A directory inside a run (checkpoints, tb) is part of that run, not another one.
    return sorted(p for p in found if not any(a in found for a in p.parents))

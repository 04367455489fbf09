"""Run logging: ``progress.csv`` (one row per evaluation) and TensorBoard event files."""

from __future__ import annotations

import csv
import math
import os
import shutil
import sys
from pathlib import Path

from guidedrl.files import atomic_write

BASE_COLUMNS = (
    "step",
    "episodes",
    "eval_return_mean",
    "eval_return_std",
    "eval_return_min",
    "eval_return_max",
    "eval_length_mean",
    "train_return_mean",
    "train_episodes",
    "steps_per_second",
    "time_elapsed",
    "peak_rss_mib",
)
# Columns that measure the machine (wall time, memory): the only ones that differ between
# identical runs.
MACHINE_COLUMNS = ("steps_per_second", "time_elapsed", "peak_rss_mib")


def peak_rss_mib() -> float:
    """This process's peak resident memory so far, in MiB (``getrusage``'s maximum
    resident set size: KiB on Linux, bytes on macOS); 0 where the platform has none."""
    try:
        import resource
    except ImportError:  # Windows
        return 0.0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (2**20 if sys.platform == "darwin" else 2**10)


class ProgressLogger:
    """Appends rows with a fixed header; every row is flushed and fsynced when written.

    ``resume_step``: continue an interrupted run. Rows after that step (written after the
    checkpoint being resumed) are dropped, so the file continues without duplicated or
    missing rows, and the TensorBoard events are rewritten from the kept rows.
    """

    def __init__(
        self,
        run_dir: Path,
        metric_names: tuple[str, ...],
        tensorboard: bool,
        resume_step: int | None = None,
    ):
        self.columns = BASE_COLUMNS + tuple(metric_names)
        self.path = run_dir / "progress.csv"
        kept: list[dict[str, str]] = []
        if resume_step is not None and self.path.is_file():
            with open(self.path, newline="") as f:
                kept = [r for r in csv.DictReader(f) if int(r["step"]) <= resume_step]
        with atomic_write(self.path) as tmp, open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.columns)
            writer.writeheader()
            writer.writerows(kept)
        self.rows_written = len(kept)
        self._file = open(self.path, "a", newline="")  # noqa: SIM115
        self._csv = csv.DictWriter(self._file, fieldnames=self.columns)
        self._tb = None
        if tensorboard:
            from tensorboardX import SummaryWriter

            shutil.rmtree(run_dir / "tb", ignore_errors=True)
            self._tb = SummaryWriter(str(run_dir / "tb"))
            for r in kept:
                self._log_tb({k: (float(v) if v != "" else None) for k, v in r.items()})

    def write(self, row: dict[str, float]) -> None:
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"unknown progress columns {sorted(unknown)}")
        self._csv.writerow({k: _fmt(row.get(k)) for k in self.columns})
        self._file.flush()
        os.fsync(self._file.fileno())
        self.rows_written += 1
        self._log_tb(row)

    def _log_tb(self, row: dict) -> None:
        if self._tb is None:
            return
        step = int(row["step"])
        for k, v in row.items():
            if k != "step" and v is not None and math.isfinite(float(v)):
                self._tb.add_scalar(k, float(v), step)
        self._tb.flush()

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, int):
        return str(v)
    return repr(float(v))  # shortest exact round-trip of the float

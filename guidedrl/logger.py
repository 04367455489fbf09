"""Run logging: ``progress.csv`` (one row per evaluation) and TensorBoard event files."""

from __future__ import annotations

import csv
import math
from pathlib import Path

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
)
# Columns that measure wall time: the only ones that differ between identical runs.
TIMING_COLUMNS = ("steps_per_second", "time_elapsed")


class ProgressLogger:
    """Appends rows with a fixed header; every row is flushed when written."""

    def __init__(self, run_dir: Path, metric_names: tuple[str, ...], tensorboard: bool):
        self.columns = BASE_COLUMNS + tuple(metric_names)
        self.path = run_dir / "progress.csv"
        self._file = open(self.path, "w", newline="")  # noqa: SIM115
        self._csv = csv.DictWriter(self._file, fieldnames=self.columns)
        self._csv.writeheader()
        self._file.flush()
        self._tb = None
        if tensorboard:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(str(run_dir / "tb"))

    def write(self, row: dict[str, float]) -> None:
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"unknown progress columns {sorted(unknown)}")
        self._csv.writerow({k: _fmt(row.get(k)) for k in self.columns})
        self._file.flush()
        if self._tb is not None:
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

"""Training one run in this process, as the runner's workers do: :func:`train_one`.

The local pool of :mod:`guidedrl.experiments.runner` calls it in a fresh process per run,
the Ray task of :mod:`guidedrl.experiments.cluster` on a node; both get its
:class:`~guidedrl.experiments.status.RunStatus`. :func:`config_differences` says whether
a run directory holds the run a config asks for (resumed when it does).
"""

from __future__ import annotations

import dataclasses
import json
import time
import traceback
from pathlib import Path

from guidedrl.config import TrainConfig, current_names, results_of, without_provenance
from guidedrl.errors import GuidedRLError
from guidedrl.experiments.status import DONE, FINISHED, RunStatus, failed, in_use
from guidedrl.lock import RunFinished, RunInUse

MAX_STATUS = 4000  # characters of a failure's status (with its traceback) kept


def config_differences(cfg: TrainConfig) -> list[str] | None:
    """Keys (affecting results) where the run dir's saved config.json differs from
    ``cfg``, as ``"key saved -> wanted"``; None when there is no readable config.json."""
    try:
        saved = json.loads((Path(cfg.run_dir) / "config.json").read_text())
    except (OSError, ValueError):
        return None
    want = json.loads(json.dumps(cfg.results_dict()))  # tuples -> lists, as saved
    try:  # fields added since (absent from an older config.json) take their defaults
        known = TrainConfig.from_dict({**without_provenance(saved), "out": cfg.out})
        saved = json.loads(json.dumps(known.results_dict()))
    except (GuidedRLError, TypeError, ValueError):
        saved = results_of(current_names(saved))
    keys = sorted(set(saved) | set(want))
    return [f"{k} {saved.get(k)!r} -> {want.get(k)!r}" for k in keys if saved.get(k) != want.get(k)]


def portable(cfg: TrainConfig) -> dict:
    """A run's config as its JSON dict, what a worker receives: a worker that imports
    newer code than the driver (the tree changed under a long study) rebuilds it with
    :func:`from_portable`, every field added since at its declared default, where a
    pickle of the driver's class would not load."""
    return json.loads(json.dumps(cfg.to_dict()))


def from_portable(data: dict | TrainConfig) -> TrainConfig | RunStatus:
    """The config :func:`portable` sent, or a failed status naming why it does not load;
    a driver older than :func:`portable` sends the config itself, taken as it is."""
    if isinstance(data, TrainConfig):
        return data
    try:
        return TrainConfig.from_dict(data)
    except (GuidedRLError, TypeError, ValueError) as e:
        return failed(f"this worker's guidedrl cannot rebuild the run's config: {e}")


def train_one(cfg: TrainConfig, lock_wait: float = 0.0) -> RunStatus:
    """Train one run in this process; its status. A run another process holds is
    skipped, after waiting up to ``lock_wait`` seconds for it to be let go (a retry on a
    new node waits for the lost node's worker, which can outlive its node briefly)."""
    import warnings

    from guidedrl.training import train

    # -v4 tasks are deliberate (cli.py filters the same notice).
    warnings.filterwarnings("ignore", message=r".*is out of date", category=DeprecationWarning)
    deadline = time.monotonic() + lock_wait
    run = dataclasses.replace(cfg, overwrite=True, progress=False, threads=1)
    try:
        while True:
            # An interrupted run of this very config continues from its last checkpoint
            # (train starts it over when it has none); anything else starts over. Asked
            # again after a wait: the process that held it may have written config.json.
            resume = config_differences(cfg) == []
            try:
                train(run, resume=resume)
                return DONE
            except RunInUse as e:  # another study process took it first
                if time.monotonic() >= deadline:
                    return in_use(e.holder)
                time.sleep(0.5)
    except RunFinished:  # ... and finished it
        return FINISHED
    except Exception as e:  # reported per run; the study goes on
        reason = f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}"
        return failed(reason[: MAX_STATUS - len("failed: ")])


__all__ = ["MAX_STATUS", "config_differences", "from_portable", "portable", "train_one"]

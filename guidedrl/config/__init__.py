"""Configuration as data: frozen dataclasses, one docstring per field.

The CLI (:mod:`guidedrl.cli`) and study files (:mod:`guidedrl.experiments.study`) read
their flags, help texts and types from these classes through one reflector
(:mod:`guidedrl.config.reflect`); ``config.json`` in every run directory is
``dataclasses.asdict`` of a resolved :class:`TrainConfig`; every value is validated here,
in ``__post_init__``, so the CLI, study files and the Python API reject the same bad
values with the same messages. Task presets (a task's discount and episode budget) are
in :mod:`guidedrl.config.tasks`.

One module per job: the algorithm table (:mod:`.algorithms`), provenance
(:mod:`.provenance`), a run's identity and checkpoint matching (:mod:`.fingerprints`),
the validators (:mod:`.validate`), the sections (:mod:`.sections`), :class:`TrainConfig`
and its builder (:mod:`.train`), the reflector (:mod:`.reflect`); this module re-exports
what users import from ``guidedrl.config``.

This package must not import JAX: the CLI sets XLA's thread flags after parsing.
"""

from __future__ import annotations

from guidedrl.config.algorithms import (  # the algorithm table
    ALGORITHMS,
    ALGOS,
    ALWAYS_TUNED,
    DEFAULT_ALGO,
    PRIVILEGED_ALGOS,
    RECURRENT_ALGOS,
    SECTIONS,
    AlgoName,
)
from guidedrl.config.fingerprints import NOT_RESULTS, results_of
from guidedrl.config.provenance import (
    PROVENANCE,
    PROVENANCE_PACKAGES,
    cpu,
    current_names,
    provenance,
    without_provenance,
)
from guidedrl.config.sections import (
    DistillConfig,
    GuidedSACConfig,
    RecurrentConfig,
    SACConfig,
    TD3Config,
)
from guidedrl.config.train import TrainConfig, budget_notes, config_from_flags
from guidedrl.config.validate import check_env_id, flag, misplaced_section
from guidedrl.errors import ConfigError, check_count

__all__ = [
    "ALGORITHMS",
    "ALGOS",
    "ALWAYS_TUNED",
    "DEFAULT_ALGO",
    "NOT_RESULTS",
    "PRIVILEGED_ALGOS",
    "PROVENANCE",
    "PROVENANCE_PACKAGES",
    "RECURRENT_ALGOS",
    "SECTIONS",
    "AlgoName",
    "ConfigError",
    "DistillConfig",
    "GuidedSACConfig",
    "RecurrentConfig",
    "SACConfig",
    "TD3Config",
    "TrainConfig",
    "budget_notes",
    "check_count",
    "check_env_id",
    "config_from_flags",
    "cpu",
    "current_names",
    "flag",
    "misplaced_section",
    "provenance",
    "results_of",
    "without_provenance",
]

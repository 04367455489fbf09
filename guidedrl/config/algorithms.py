"""The algorithm table: one row per algorithm, read by everything that needs to know one.

The CLI's ``--algo`` choices and default, the config sections a run may set (and
``TrainConfig.from_dict`` reads), which algorithms read the privileged state, take no
``--history`` or always tune their temperature, the default history, the reference
rate of the planning estimates, the report's role of each row (its baseline sets, the
guided row, the original's histories) and its row order all come from
:data:`ALGORITHMS`. Adding an algorithm is one module under :mod:`guidedrl.algos`
(a class with ``from_config``) plus one row here. This module must not import JAX: the
row names its class as ``"module:Class"``, imported only when a run builds it.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class AlgorithmRow:
    """What the rest of guidedrl knows of one algorithm."""

    name: str
    """The ``--algo`` value (a public contract: users' scripts and study files name it)."""
    cls: str
    """``"module:Class"`` of the implementation; its ``from_config(cfg, act_dim)`` builds it."""
    sections: tuple[str, ...]
    """The nested config sections it reads; the CLI and study files refuse the others."""
    summary: str
    """One line for ``--help`` and the docs."""
    reference_rate: float
    """End-to-end env steps/s of one single-threaded run at the default sizes on the
    2-core machine of benchmarks/README.md (HalfCheetah-v4), for the start-of-run time
    estimate only (recurrent SAC: 12-22 on a shared machine; recurrent TD3 was not timed
    end to end and is given recurrent SAC's)."""
    report_order: int
    """Its row's place in the report's tables and legends (baselines first, ours last)."""
    role: Literal["baseline", "privileged", "guided"] = "baseline"
    """Its part in the report: a ``baseline`` trains on observations alone; a
    ``privileged`` row's training also reads the state ``info["state"]`` (the deployed
    actor does not); ``guided`` is guided SAC, the row the report compares with the
    baselines."""
    reference_history: int | None = None
    """The history of its row in the original work's tables (the report's reference
    numbers, ``experiments/report/reference.py``); None where the original has no row."""
    recurrent: bool = False
    """Its memory is a recurrent encoder: it takes no ``--history`` (it takes --seq-len)."""
    always_tuned: bool = False
    """Its temperature is always tuned (no ``--tune-alpha``; a ``sac`` section algorithm)."""
    default_history: int = 0
    """``--history`` when not given."""

    @property
    def privileged(self) -> bool:
        """Training reads the privileged state ``info["state"]`` (the deployed actor does
        not)."""
        return self.role != "baseline"

    def load(self) -> type:
        """The implementing class (imports JAX)."""
        module, _, name = self.cls.partition(":")
        return getattr(importlib.import_module(module), name)


ALGORITHMS: dict[str, AlgorithmRow] = {
    row.name: row
    for row in (
        AlgorithmRow(
            "sac", "guidedrl.algos.sac:SAC", ("sac",),
            "soft actor-critic (Haarnoja et al. 2018) on the observation history",
            reference_rate=420, report_order=0, reference_history=0,
        ),
        AlgorithmRow(
            "td3", "guidedrl.algos.td3:TD3", ("td3",),
            "twin delayed DDPG (Fujimoto et al. 2018) on the observation history",
            reference_rate=480, report_order=1, reference_history=0,
        ),
        AlgorithmRow(
            "guided-sac", "guidedrl.algos.guided_sac:GuidedSAC", ("sac", "guided"),
            "a guide on history + state and a control actor on history, one twin critic",
            reference_rate=250, report_order=6, role="guided", always_tuned=True,
            default_history=4, reference_history=4,
        ),
        AlgorithmRow(
            "asym-sac", "guidedrl.algos.sac:AsymmetricSAC", ("sac",),
            "asymmetric actor-critic (Pinto et al. 2018): critic on history + state",
            reference_rate=250, report_order=2, role="privileged", default_history=4,
        ),
        AlgorithmRow(
            "distilled-sac", "guidedrl.algos.distill:DistilledSAC", ("sac", "distill"),
            "a history-only student distilled from a teacher on the state by DAgger, then "
            "SAC on its (history, state) critic",
            reference_rate=250, report_order=5, role="privileged", default_history=4,
        ),
        AlgorithmRow(
            "recurrent-sac", "guidedrl.algos.recurrent_sac:RecurrentSAC", ("sac", "recurrent"),
            "SAC with recurrent encoders (Ni et al. 2022)",
            reference_rate=17, report_order=3, recurrent=True, always_tuned=True,
        ),
        AlgorithmRow(
            "recurrent-td3", "guidedrl.algos.recurrent_td3:RecurrentTD3", ("td3", "recurrent"),
            "TD3 with recurrent encoders (Ni et al. 2022)",
            reference_rate=17, report_order=4, recurrent=True,
        ),
    )
}  # fmt: skip

ALGOS = tuple(ALGORITHMS)
# The algorithm a run trains when none is named (TrainConfig's default, the CLI's).
DEFAULT_ALGO = "sac"
# The type of TrainConfig.algo: the reflector (and so the CLI) reads its choices.
AlgoName = Literal[ALGOS]  # type: ignore[valid-type]
# Algorithms whose training reads the privileged state info["state"].
PRIVILEGED_ALGOS = tuple(n for n, r in ALGORITHMS.items() if r.privileged)
# Nested config sections that each algorithm reads (the CLI rejects flags of others).
SECTIONS = {n: r.sections for n, r in ALGORITHMS.items()}
# Algorithms with a sac section whose temperature is always tuned (no --tune-alpha).
ALWAYS_TUNED = tuple(n for n, r in ALGORITHMS.items() if r.always_tuned)
# Algorithms whose memory is a recurrent encoder (they take no --history).
RECURRENT_ALGOS = tuple(n for n, r in ALGORITHMS.items() if r.recurrent)
# The report's sets. The original's baselines (the "Δ vs best baseline" column compares
# against them), its guided row, and the baselines whose temperature can be set to the
# guided row's (a sac section, not always tuned: its "same temperature" column).
BASELINE_ALGOS = tuple(
    n for n, r in ALGORITHMS.items() if r.role == "baseline" and r.reference_history is not None
)
(GUIDED_ALGO,) = (n for n, r in ALGORITHMS.items() if r.role == "guided")
SAME_TEMPERATURE_ALGOS = tuple(
    n for n in BASELINE_ALGOS if "sac" in SECTIONS[n] and n not in ALWAYS_TUNED
)
# The history of each row of the original work's tables.
REFERENCE_HISTORY = {
    n: r.reference_history for n, r in ALGORITHMS.items() if r.reference_history is not None
}


def report_order(algo: str) -> int:
    """The row's place of ``algo`` in the report (an unknown one last)."""
    row = ALGORITHMS.get(algo)
    return row.report_order if row is not None else len(ALGORITHMS)

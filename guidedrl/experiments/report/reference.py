"""The original work's reference numbers and the protocol a cell must follow to be
shown beside them (:func:`off_protocol`)."""

from __future__ import annotations

import functools
import json
from collections.abc import Sequence
from typing import Protocol


class _Run(Protocol):
    @property
    def config(self) -> dict: ...


class ComparedCell(Protocol):
    """What :func:`off_protocol` reads of a report's cell
    (:class:`~guidedrl.experiments.report.cells.Cell`, which imports this module)."""

    @property
    def algo(self) -> str: ...

    @property
    def version(self) -> str: ...

    @property
    def runs(self) -> Sequence[_Run]: ...


REFERENCE_BUDGET = 1_000_000
REFERENCE_VERSION = "v4"  # ours that keeps the original -v2 observation layout


# The original work's maximum average return, mean ± std over 10 seeds at 1M steps
# (pomdp-tasks.md): baselines on the raw masked observation (H = 0), guided SAC with
# H = 4. (observability, task) -> {algo: (mean, std or None)}.
REFERENCE: dict[tuple[str, str], dict[str, tuple[float, float | None]]] = {
    ("partial", "HalfCheetah"): {
        "sac": (2508.82, 148.46),
        "td3": (3431.44, 193.51),
        "guided-sac": (3658.26, 123.59),
    },
    ("partial", "Hopper"): {
        "sac": (1444.73, 21.0),
        "td3": (1586.35, 460.0),
        "guided-sac": (1784.8, 11.45),
    },
    ("partial", "InvertedDoublePendulum"): {
        "sac": (6313.95, 3763.0),
        "td3": (9306.0, 1.16),
        "guided-sac": (9120.46, 688.6),
    },
    ("partial", "Walker2d"): {
        "sac": (2269.17, 431.78),
        "td3": (897.0, 172.52),
        "guided-sac": (2616.89, 434.68),
    },
    ("partial", "Swimmer"): {
        "sac": (32.19, 5.3),
        "td3": (34.42, 2.15),
        "guided-sac": (41.46, 1.83),
    },
    ("full", "HalfCheetah"): {"sac": (12610.32, 120.89), "td3": (10050.08, 127.51)},
    ("full", "Hopper"): {"sac": (3650.64, 3.4), "td3": (3786.79, 4.95)},
    ("full", "InvertedDoublePendulum"): {"sac": (9359.85, None), "td3": (9359.66, None)},
    ("full", "Walker2d"): {"sac": (4470.69, 78.31), "td3": (5857.5, 34.78)},
    ("full", "Swimmer"): {"sac": (45.95, 1.69), "td3": (55.16, 9.36)},
}


# The seeds of every cell (each row's history is the algorithm table's reference_history).
REFERENCE_SEEDS = 10


# Keys of config.json that differ between the seeds of one cell, or are not results.
def _not_compared() -> frozenset[str]:
    from guidedrl.config import NOT_RESULTS, PROVENANCE

    return NOT_RESULTS | PROVENANCE | {"seed", "env"}


def flat(config: dict) -> dict:
    """``config.json`` as ``{"sac.alpha": 0.2, ...}``, without :func:`_not_compared` keys."""
    from guidedrl.config import current_names

    out = {}
    for k, v in current_names(config).items():
        if k in _not_compared():
            continue
        if isinstance(v, dict):
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


@functools.cache
def _protocol(algo: str) -> dict:
    """The config of a run of the original protocol (the spec's settings, which are the
    defaults, at 1M steps with the original's history), as :func:`flat` gives it."""
    from guidedrl.config import TrainConfig
    from guidedrl.config.algorithms import REFERENCE_HISTORY

    cfg = TrainConfig(algo=algo, steps=REFERENCE_BUDGET, history=REFERENCE_HISTORY[algo])
    return flat(json.loads(json.dumps(cfg.to_dict())))


def given_text(value) -> str:
    return f"{value:,}" if isinstance(value, int) and not isinstance(value, bool) else str(value)


def seeds_reason(n: int) -> str:
    """The protocol difference of a cell of ``n`` seeds (``n`` != the original's 10)."""
    return f"{n} seeds (the original: {REFERENCE_SEEDS})"


def added_since(key: str) -> bool:
    """Whether a :func:`flat` key (``"sac.alpha"``, ``"history"``) names a field added
    after 0.5.0: a config.json older than it lacks it and trained with its declared
    default (the behaviour from before it existed), so it is on protocol for that field."""
    from guidedrl.config.fingerprints import FIELDS_0_5

    section, _, name = key.rpartition(".")
    return name not in FIELDS_0_5.get(section, frozenset())


def off_protocol(cell: ComparedCell) -> list[str]:
    """How ``cell`` departs from the original's protocol (empty: it follows it)."""
    why = []
    if cell.version != REFERENCE_VERSION:
        why.append(f"task version {cell.version or 'none'} (the original's layout: v4)")
    if len(cell.runs) != REFERENCE_SEEDS:
        why.append(seeds_reason(len(cell.runs)))
    config = flat(cell.runs[0].config)
    for key, want in _protocol(cell.algo).items():
        if key not in config:
            if not added_since(key):  # one added since holds its default: the protocol's
                why.append(f"config.json has no {key}")
        elif config[key] != want:
            why.append(f"{key} {given_text(config[key])} (the original: {given_text(want)})")
    return why

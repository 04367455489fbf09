"""A run's identity: which fields shape its results (:func:`results_of`), and whether a
checkpoint was written by the same run (:func:`differences`).

A checkpoint records its run's results dict (``config_results`` in its manifest). A
field absent from that record (added to guidedrl since) matches when the config holds
the field's declared default, the behaviour from before it existed; every other field
must be equal. Checkpoints before 0.6 recorded a hash only; :func:`legacy_match` checks
those against the frozen schemes of 0.2-0.5, so their runs still resume.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any

from guidedrl.config.algorithms import SECTIONS
from guidedrl.config.provenance import PROVENANCE

# TrainConfig fields that do not change a run's results: where and how they are shown,
# how often a resumable checkpoint is written, the thread count (runs are exact with 1;
# config.json also records the package version). The fingerprint and the study's
# "same run?" check both leave exactly these out.
NOT_RESULTS = frozenset(
    {
        "out",
        "overwrite",
        "progress",
        "tensorboard",
        "threads",
        "checkpoint_every",
        "keep_checkpoints",
    }
)

# Every field of 0.5.0, by section ("" = TrainConfig's own). History, frozen: a field
# added since is left out of a legacy hash while it holds its declared default.
FIELDS_0_5 = {
    "": frozenset(
        "algo env steps episodes seed out overwrite history history_actions policy_input "
        "gamma tau actor_lr critic_lr hidden_sizes batch_size buffer_size start_steps "
        "update_after update_every max_episode_steps eval_every eval_episodes "
        "checkpoint_every keep_checkpoints threads progress tensorboard sac td3 guided "
        "recurrent".split()
    ),
    "sac": frozenset(
        "alpha tune_alpha alpha_lr target_entropy target_entropy_scale tune_alpha_from".split()
    ),
    "td3": frozenset("act_noise target_noise noise_clip policy_delay".split()),
    "guided": frozenset(
        "critic_input schedule guide_prob imitation imitation_weight imitation_normalize "
        "alpha_mode target_actor guide_prob_final guide_prob_decay imitation_weighting "
        "advisor_kappa advisor_floor advisor_rl imitation_target imitation_weight_lr "
        "imitation_weight_max guide_trust_region guide_trust_weight tgrl "
        "tgrl_weight_step".split()
    ),
    "recurrent": frozenset("rnn rnn_hidden embed_dim seq_len seq_batch rnn_reward_input".split()),
}

# Fields added since 0.2 whose defaults are 0.2's behaviour ("" = TrainConfig's own): a
# saved config without them means those defaults, and 0.2's fingerprints left them out.
ADDED_IN_0_3 = {"": ("recurrent",), "sac": ("tune_alpha_from",)}

# Fields added between 0.4.0 and 0.5.0, by section: 0.4.1-0.5.0's fingerprint left each
# out while it held its default. History, frozen: checkpoints since 0.6 record their
# results dict, compared field by field with each field's declared default
# (:func:`differences`), so a new field is never listed anywhere.
ADDED_SINCE_0_4 = {
    "sac": ("target_entropy_scale",),
    "guided": (
        "guide_prob_final",
        "guide_prob_decay",
        "imitation_weighting",
        "advisor_kappa",
        "advisor_floor",
        "advisor_rl",
        "imitation_target",
        "imitation_weight_lr",
        "imitation_weight_max",
        "guide_trust_region",
        "guide_trust_weight",
        "tgrl",
        "tgrl_weight_step",
    ),
}


def results_of(saved: dict[str, Any]) -> dict[str, Any]:
    """The result-shaping part of a config dict (a ``config.json`` or ``to_dict()``):
    without :data:`NOT_RESULTS`, the :data:`PROVENANCE` keys, and the sections that its
    algorithm does not read (the CLI and study files refuse their flags)."""
    unread = {s for names in SECTIONS.values() for s in names} - set(
        SECTIONS.get(saved.get("algo"), ())
    )
    drop = NOT_RESULTS | unread | PROVENANCE
    return {k: v for k, v in saved.items() if k not in drop}


def digest(d: dict[str, Any]) -> str:
    import json

    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def defaults(cfg: Any) -> dict[str, Any]:
    """Every field's declared default, sections nested: what a field absent from an older
    record is taken to have been."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = defaults(value)
        elif f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        else:
            out[f.name] = f.default_factory()
    return json.loads(json.dumps(out))  # tuples -> lists, as recorded


def differences(recorded: dict[str, Any], current: dict[str, Any], declared: dict[str, Any]):
    """``"key recorded -> current"`` for each field of the results dict ``current`` that
    differs from ``recorded``; a field ``recorded`` lacks counts as its ``declared``
    default (sections compared field by field)."""
    out = []
    for key in sorted(set(recorded) | set(current)):
        mine, theirs = current.get(key), recorded.get(key, declared.get(key))
        if isinstance(mine, dict) and isinstance(theirs, dict):
            sub = differences(theirs, mine, declared.get(key) or {})
            out += [f"{key}.{d}" for d in sub]
        elif key not in current and key in recorded:
            out.append(f"{key} {theirs!r} -> (not a field)")
        elif mine != theirs:
            out.append(f"{key} {theirs!r} -> {mine!r}")
    return out


def _as_of_0_5(d: dict[str, Any], declared: dict[str, Any]) -> dict[str, Any] | None:
    """``d`` without the fields added since 0.5.0 (None if one of them is not at its
    declared default: such a run cannot have been written then)."""
    out = {}
    for key, value in d.items():
        if key not in FIELDS_0_5[""]:  # a field or section added since
            if value != declared.get(key):
                return None
            continue
        if key in SECTIONS_OF and isinstance(value, dict):
            known = FIELDS_0_5.get(key, frozenset())
            extra = {k: v for k, v in value.items() if k not in known}
            if any(v != declared[key].get(k) for k, v in extra.items()):
                return None
            out[key] = {k: v for k, v in value.items() if k in known}
        else:
            out[key] = value
    return out


SECTIONS_OF = frozenset(s for names in SECTIONS.values() for s in names)


def _without_added(d: dict[str, Any], declared: dict[str, Any]) -> dict[str, Any]:
    """0.4.1-0.5.0's rule: the :data:`ADDED_SINCE_0_4` fields dropped where at default."""
    d = dict(d)
    for section, added in ADDED_SINCE_0_4.items():
        if section in d:
            d[section] = {
                k: v
                for k, v in d[section].items()
                if not (k in added and v == declared[section][k])
            }
    return d


def legacy_match(fingerprint: str, every: dict[str, Any], declared: dict[str, Any]) -> bool:
    """Whether a hash-only checkpoint (before 0.6) with ``fingerprint`` was written by the
    run whose whole config dict is ``every``: 0.4.1-0.5.0 hashed the results dict less
    :data:`ADDED_SINCE_0_4` at defaults; 0.3-0.4.0 the results dict; 0.2 every field but
    out, overwrite, progress, tensorboard and keep_checkpoints (no recurrent section)."""
    every = json.loads(json.dumps(every))
    if every.get("policy_input") == "history":  # saved as "observation" before 0.6
        every["policy_input"] = "observation"
    declared = {**declared, "policy_input": "observation"}
    every = _as_of_0_5(every, declared)
    if every is None:
        return False
    current = _without_added(results_of(every), declared)
    old = NOT_RESULTS - {"checkpoint_every", "threads"} | set(ADDED_IN_0_3[""])
    legacy = {k: v for k, v in _without_added(every, declared).items() if k not in old}
    for section, added in ADDED_IN_0_3.items():
        if section:
            legacy[section] = {k: v for k, v in legacy[section].items() if k not in added}
    return fingerprint in (digest(current), digest(legacy))

"""Configuration as data: frozen dataclasses, one docstring per field.

The CLI (:mod:`guidedrl.cli`) and study files (:mod:`guidedrl.experiments.study`) read
their flags, help texts and types from these classes through one reflector
(:mod:`guidedrl.config.reflect`); ``config.json`` in every run directory is
``dataclasses.asdict`` of a resolved :class:`TrainConfig`; every value is validated here,
in ``__post_init__``, so the CLI, study files and the Python API reject the same bad
values with the same messages. Task presets (a task's discount and episode budget) are
in :mod:`guidedrl.config.tasks`.

This package must not import JAX: the CLI sets XLA's thread flags after parsing.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from guidedrl.config.algorithms import (  # the algorithm table
    ALGORITHMS,
    ALGOS,
    ALWAYS_TUNED,
    PRIVILEGED_ALGOS,
    RECURRENT_ALGOS,
    SECTIONS,
    AlgoName,
)
from guidedrl.config.tasks import task_episodes, task_gamma
from guidedrl.errors import ConfigError, check_count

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

# Keys of config.json that say where a run ran, not what it is: the package version, the
# versions of the libraries that decide its numbers (PROVENANCE_PACKAGES) and the CPU's
# vector instruction set (XLA compiles for the host's: the same run gives other last bits
# on an AVX-512 CPU than on an AVX2-only one), and for a user's ``module:id`` the module's
# file and hash (guidedrl.envs.making.module_record). Every reader of config.json leaves
# them out of the run's identity.
PROVENANCE = frozenset({"guidedrl_version", "versions", "cpu", "env_module"})
# The libraries whose release can move a run's numbers on the same CPU: MuJoCo's physics
# (4.1.0 changes Hopper's returns in the last bits), XLA's kernels, NumPy's reductions.
# constraints.txt pins them for the committed goldens and results.
PROVENANCE_PACKAGES = ("jax", "jaxlib", "numpy", "mujoco", "gymnasium", "flax", "optax")


def provenance() -> dict[str, Any]:
    """What a new run's ``config.json`` records of where it ran (:data:`PROVENANCE`)."""
    from importlib.metadata import PackageNotFoundError, version

    import guidedrl

    versions = {}
    for name in PROVENANCE_PACKAGES:
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            versions[name] = None
    return {"guidedrl_version": guidedrl.__version__, "versions": versions, "cpu": cpu()}


def cpu() -> dict[str, str]:
    """The CPU a run's numbers depend on: its model and the widest vector instruction set
    XLA can compile for (``avx512``, ``avx2``, ``avx``, ``sse``; off x86 the machine, e.g.
    ``arm64``; ``unknown`` where the CPU's flags cannot be read)."""
    import platform

    model, flags = platform.processor() or platform.machine(), set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
                break
    except OSError:  # not Linux
        pass
    if platform.machine().lower() not in ("x86_64", "amd64", "i386", "i686"):
        isa = platform.machine()
    elif not flags:
        isa = "unknown"
    else:
        isa = next((i for i in ("avx512f", "avx2", "avx") if i in flags), "sse")
    return {"model": model, "isa": isa.removesuffix("f")}


def without_provenance(saved: dict[str, Any]) -> dict[str, Any]:
    """A saved config.json less its :data:`PROVENANCE` keys: what TrainConfig reads."""
    return {k: v for k, v in saved.items() if k not in PROVENANCE}


# Fields added since 0.2 whose defaults are 0.2's behaviour ("" = TrainConfig's own): a
# saved config without them means those defaults, and 0.2's fingerprints left them out.
ADDED_IN_0_3 = {"": ("recurrent",), "sac": ("tune_alpha_from",)}

# Fields added since 0.4.0, by section: the fingerprint leaves each out while it holds its
# default (the behaviour from before it existed), so that older checkpoints still resume
# and only a run that sets it differently is a different run. Add every new field here.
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


def _hash(d: dict[str, Any]) -> str:
    import hashlib
    import json

    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def misplaced_section(algo: str, section: str) -> str | None:
    """Why a flag of config ``section`` may not be given to ``algo`` (``"applies to --algo
    guided-sac, not --algo sac"``), or None if ``algo`` reads that section. The CLI and
    study files both ask this, so that the rule is stated once."""
    if section in SECTIONS.get(algo, ()):
        return None
    users = [a for a in ALGOS if section in SECTIONS[a]]
    return f"applies to --algo {' or '.join(users)}, not --algo {algo}"


def flag(name: str) -> str:
    """The CLI flag of a config field: ``start_steps`` -> ``--start-steps``."""
    return "--" + name.replace("_", "-")


def _positive(name: str, value: float) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and value > 0)
    ):
        raise ConfigError(f"{flag(name)} must be a positive number, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and value >= 0)
    ):
        raise ConfigError(f"{flag(name)} must be >= 0, got {value!r}")


def _unit_interval(name: str, value: float, *, open_low: bool = False) -> None:
    ok = isinstance(value, int | float) and math.isfinite(value) and 0.0 <= value <= 1.0
    if not ok or (open_low and value == 0.0):
        side = "(0, 1]" if open_low else "[0, 1]"
        raise ConfigError(f"{flag(name)} must be in {side}, got {value!r}")


def _choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(f"{flag(name)} must be one of {', '.join(choices)}, got {value!r}")


def budget_notes(cfg: TrainConfig) -> list[str]:
    """One line for a budget that the warm-up defaults leave nothing of (``--steps 3000``
    with ``--start-steps 10000``): nothing learned, or learned and never acted on, naming
    the flags to lower. Not an error: a run of a few hundred steps that only checks a
    task or the pipeline is a fair use."""
    steps = cfg.steps
    evals = f" (and --eval-every {cfg.eval_every:,}: one evaluation, at the end)"
    evals = evals if cfg.eval_every >= steps else ""
    if steps <= cfg.update_after:
        return [
            f"--steps {steps:,} <= --update-after {cfg.update_after:,}: no gradient step "
            f"runs, nothing is learned; lower --update-after and --start-steps{evals}"
        ]
    if steps <= cfg.start_steps:
        return [
            f"--steps {steps:,} <= --start-steps {cfg.start_steps:,}: every action is "
            f"uniformly random, the learned actor never acts; lower --start-steps{evals}"
        ]
    return []


def check_env_id(env_id: str) -> None:
    """Raise :class:`ConfigError` for an id that is unknown or cannot be made here (e.g.
    the mujoco-py ``-v3`` tasks), suggesting close ids that can: see
    :func:`guidedrl.envs.check_id`."""
    from guidedrl.envs import check_id

    check_id(env_id)


@dataclass(frozen=True)
class SACConfig:
    """Soft actor-critic (Haarnoja et al. 2018, twin-Q form without a value network)."""

    alpha: float = 0.2
    """Entropy temperature; fixed as published, or the initial value with --tune-alpha."""
    tune_alpha: bool = False
    """Tune the temperature by gradient descent toward --target-entropy."""
    alpha_lr: float = 1e-3
    """Adam learning rate of log(alpha) when tuning."""
    target_entropy: float | None = None
    """Target entropy for tuning, in nats; default -dim(A) x --target-entropy-scale."""
    target_entropy_scale: float = 1.0
    """The default target entropy per action dimension, in units of -1 nat: 1.0 is
    Haarnoja et al.'s -dim(A), 0.5 is -dim(A)/2, whatever the task's action size."""
    tune_alpha_from: Literal["update-after", "start-steps"] = "update-after"
    """When a tuned temperature starts to move: with the first update (as published), or
    once --start-steps' uniform-random actions end (their entropy is not the policy's)."""

    def __post_init__(self) -> None:
        _positive("alpha", self.alpha)
        _positive("alpha_lr", self.alpha_lr)
        _choice("tune_alpha_from", self.tune_alpha_from, ("update-after", "start-steps"))
        if self.target_entropy is not None and not math.isfinite(self.target_entropy):
            raise ConfigError(f"--target-entropy must be finite, got {self.target_entropy!r}")
        _positive("target_entropy_scale", self.target_entropy_scale)
        if self.target_entropy is not None and self.target_entropy_scale != 1.0:
            raise ConfigError(
                f"give --target-entropy ({self.target_entropy}) or --target-entropy-scale "
                f"({self.target_entropy_scale}), not both"
            )

    def target_entropy_for(self, act_dim: int) -> float:
        """The target entropy in nats for an action of ``act_dim`` dimensions."""
        if self.target_entropy is not None:
            return float(self.target_entropy)
        return -self.target_entropy_scale * act_dim


@dataclass(frozen=True)
class TD3Config:
    """Twin delayed DDPG (Fujimoto et al. 2018), Spinning Up's defaults."""

    act_noise: float = 0.1
    """Std of the Gaussian exploration noise, in [-1, 1] action units."""
    target_noise: float = 0.2
    """Std of the target-policy smoothing noise (Fujimoto et al. eq. 14)."""
    noise_clip: float = 0.5
    """Clip of the target-policy smoothing noise."""
    policy_delay: int = 2
    """Actor and target networks are updated once per this many critic updates."""

    def __post_init__(self) -> None:
        _non_negative("act_noise", self.act_noise)
        _non_negative("target_noise", self.target_noise)
        _non_negative("noise_clip", self.noise_clip)
        if not isinstance(self.policy_delay, int) or self.policy_delay < 1:
            raise ConfigError(f"--policy-delay must be an integer >= 1, got {self.policy_delay!r}")


@dataclass(frozen=True)
class GuidedSACConfig:
    """Guided SAC: a guide on (h_t, s_t) and a control actor on h_t share one twin critic.

    Both temperatures are always tuned; their initial value, learning rate and target
    entropy are the SAC section's --alpha, --alpha-lr and --target-entropy (or
    --target-entropy-scale).
    """

    critic_input: Literal["history+state", "state", "history"] = "history+state"
    """What the critic sees besides the action."""
    schedule: Literal["alternate-step", "alternate-episode", "guide-prob"] = "alternate-step"
    """Which actor acts: the guide on even episode steps (or episodes), or at random."""
    guide_prob: float | None = None
    """Probability that the guide acts at a step; only with --schedule guide-prob (default 0.5)."""
    imitation: Literal["mse", "kl", "none"] = "mse"
    """Imitation term of the control actor: MSE of mean actions, KL of pre-squash Gaussians."""
    imitation_weight: float | None = None
    """Weight beta of the imitation term; default 1.0, and 0.4 with --imitation-normalize
    (TD3+BC's alpha = 2.5 on the Q term is weight 1 / 2.5 on the imitation term)."""
    imitation_normalize: bool = False
    """Scale beta by the batch's mean |Q| (stop-gradient), so that imitation keeps its
    share of the control actor's gradient whatever the scale of the returns (TD3+BC)."""
    alpha_mode: Literal["per-actor", "shared"] = "per-actor"
    """One tuned temperature per actor, or one shared by both."""
    target_actor: Literal["control", "guide"] = "control"
    """Actor whose next action and entropy enter the critic target."""
    guide_prob_final: float | None = None
    """With --schedule guide-prob: the guide's share falls linearly from --guide-prob to
    this over the first --guide-prob-decay of the training budget (default: no decay)."""
    guide_prob_decay: float | None = None
    """Fraction of the budget (steps, or episodes when --episodes ends the run sooner) over
    which the guide's share decays to --guide-prob-final (default 0.5)."""
    imitation_weighting: Literal["none", "advisor"] = "none"
    """Per-sample imitation weight: none, or ADVISOR's (Weihs et al. 2021) from a
    history-only auxiliary imitator, w = exp(-kappa mean_d (tanh mu_aux - tanh mu_g)^2)."""
    advisor_kappa: float = 20.0
    """kappa of the ADVISOR weight (20: COSIL's continuous ADVISOR baseline, Nguyen et al.
    2022, whose weight this is)."""
    advisor_floor: float = 0.0
    """ADVISOR weights below this are cut to 0 (the paper's bound; 0 in its configs)."""
    advisor_rl: Literal["whole", "complement"] = "whole"
    """The control actor's SAC loss with ADVISOR: kept whole, or weighted by 1 - w per
    sample as in the paper (imitation where it is possible, RL where it is not)."""
    imitation_target: float | None = None
    """Tune beta toward this batch divergence, as alpha is tuned toward a target entropy
    (COSIL, Nguyen et al. 2022): beta rises while D is above it; --imitation-weight is the
    start (default: beta fixed). 0.1 is the pilot's value for --imitation mse."""
    imitation_weight_lr: float = 1e-3
    """Adam learning rate of log beta with --imitation-target (COSIL's CarFlag: 1e-3)."""
    imitation_weight_max: float = 100.0
    """With --imitation-target: beta is held at or below this. Where the target is out of
    reach (a guide that sees what the control actor cannot keeps D above it) the dual
    variable would otherwise grow without bound, as COSIL's does, until it overflows
    (on the driving task: beta 1e9 after 50,000 steps, inf after 109,900); at 100 times
    the published weight, imitation already dominates the control actor's loss."""
    guide_trust_region: float | None = None
    """GPO's trust region (Li et al. 2025): on samples whose log-ratio log pi_g(a) - log
    pi_f(a) of the guide's action leaves [log(1 - eps), log(1 + eps)], the guide also
    minimises KL(pi_g || stop-grad pi_f). eps; 0.2 in GPO's code (default: off)."""
    guide_trust_weight: float = 1.0
    """Weight of the guide's trust-region KL (1 in GPO's code)."""
    tgrl: bool = False
    """TGRL (Shenfeld et al. 2023): beta is the multiplier of the constraint "the control
    actor does at least as well as a reward-only actor on the same history". A third,
    history-only actor, trained by SAC alone on the shared critic, drives every other
    episode; at each evaluation beta moves up by --tgrl-weight-step per 1,000 steps when
    the control actor's deterministic return beats the reference's on the same seeds, and
    down when it does not (never below 0). --imitation-weight is the start."""
    tgrl_weight_step: float | None = None
    """With --tgrl: beta's step per 1,000 environment steps (TGRL's code: 0.01 every
    1,000 steps; the default)."""

    def __post_init__(self) -> None:
        _choice("critic_input", self.critic_input, ("history+state", "state", "history"))
        if self.imitation_weight is None:
            object.__setattr__(self, "imitation_weight", 0.4 if self.imitation_normalize else 1.0)
        _non_negative("imitation_weight", self.imitation_weight)
        _choice("imitation_weighting", self.imitation_weighting, ("none", "advisor"))
        _choice("advisor_rl", self.advisor_rl, ("whole", "complement"))
        _positive("advisor_kappa", self.advisor_kappa)
        _unit_interval("advisor_floor", self.advisor_floor)
        _positive("imitation_weight_lr", self.imitation_weight_lr)
        _positive("imitation_weight_max", self.imitation_weight_max)
        _positive("guide_trust_weight", self.guide_trust_weight)
        if self.guide_trust_region is not None:
            ok = isinstance(self.guide_trust_region, int | float) and not isinstance(
                self.guide_trust_region, bool
            )
            if not (ok and 0.0 < self.guide_trust_region < 1.0):
                raise ConfigError(
                    f"--guide-trust-region must be in (0, 1), got {self.guide_trust_region!r}"
                )
        if self.imitation == "none":
            for name, on in (
                ("imitation_weighting", self.imitation_weighting != "none"),
                ("imitation_target", self.imitation_target is not None),
            ):
                if on:
                    raise ConfigError(
                        f"{flag(name)} {getattr(self, name)} weights an imitation term; "
                        "--imitation is none"
                    )
        if self.imitation_target is not None:
            _positive("imitation_target", self.imitation_target)
            _positive("imitation_weight", self.imitation_weight)  # beta starts here; log beta
            if self.imitation_weight > self.imitation_weight_max:
                raise ConfigError(
                    f"--imitation-weight {self.imitation_weight} (where beta starts) exceeds "
                    f"--imitation-weight-max {self.imitation_weight_max}"
                )
            if self.imitation_normalize:
                raise ConfigError(
                    f"--imitation-target {self.imitation_target} tunes beta and "
                    "--imitation-normalize scales it: choose one"
                )
        self._check_tgrl()
        _choice("schedule", self.schedule, ("alternate-step", "alternate-episode", "guide-prob"))
        _choice("imitation", self.imitation, ("mse", "kl", "none"))
        _choice("alpha_mode", self.alpha_mode, ("per-actor", "shared"))
        _choice("target_actor", self.target_actor, ("control", "guide"))
        if self.schedule == "guide-prob":
            if self.guide_prob is None:
                object.__setattr__(self, "guide_prob", 0.5)
            _unit_interval("guide_prob", self.guide_prob)
        else:
            for name in ("guide_prob", "guide_prob_final", "guide_prob_decay"):
                if getattr(self, name) is not None:
                    raise ConfigError(
                        f"{flag(name)} {getattr(self, name)} needs --schedule guide-prob "
                        f"(the schedule is {self.schedule})"
                    )
        if self.guide_prob_final is not None:
            _unit_interval("guide_prob_final", self.guide_prob_final)
            if self.guide_prob_decay is None:
                object.__setattr__(self, "guide_prob_decay", 0.5)
        elif self.guide_prob_decay is not None:
            raise ConfigError(
                f"--guide-prob-decay {self.guide_prob_decay} needs --guide-prob-final"
            )
        if self.guide_prob_decay is not None:
            _unit_interval("guide_prob_decay", self.guide_prob_decay, open_low=True)

    def _check_tgrl(self) -> None:
        if not self.tgrl:
            if self.tgrl_weight_step is not None:
                raise ConfigError(f"--tgrl-weight-step {self.tgrl_weight_step} needs --tgrl")
            return
        if self.imitation == "none":
            raise ConfigError("--tgrl weights an imitation term; --imitation is none")
        if self.imitation_target is not None:
            raise ConfigError(
                f"--tgrl and --imitation-target {self.imitation_target} both tune beta: choose one"
            )
        if self.imitation_normalize:
            raise ConfigError("--tgrl tunes beta and --imitation-normalize scales it: choose one")
        if self.tgrl_weight_step is None:
            object.__setattr__(self, "tgrl_weight_step", 0.01)
        _positive("tgrl_weight_step", self.tgrl_weight_step)


@dataclass(frozen=True)
class RecurrentConfig:
    """Recurrent encoders (Ni et al. 2022): o_t, a_{t-1}, r_{t-1} embedded, one GRU/LSTM.

    Defaults are Ni et al.'s MuJoCo POMDP settings (pomdp-baselines,
    configs/pomdp/hopper_blt/p/rnn.yml: gru, 128 units, embeddings 32/16/16) except the
    windows: 16 of 32 steps instead of 64 of 64, which cost 14.6 GFLOP per gradient step
    and ran at 2.9 gradient steps/s here (benchmarks/recurrent_cost.py; README). Recurrent
    SAC always tunes its temperature; recurrent TD3 uses the td3 section's noise and delay.
    """

    rnn: Literal["gru", "lstm"] = "gru"
    """Recurrent cell of the actor's and the critic's encoder."""
    rnn_hidden: int = 128
    """Units of the recurrent cell."""
    embed_dim: int = 32
    """Width of the observation embedding; the action and reward embeddings are half."""
    seq_len: int = 32
    """Length L of the training windows (context length), in steps (Ni et al.: 64)."""
    seq_batch: int = 16
    """Windows per gradient step (Ni et al.: 64)."""
    rnn_reward_input: bool = True
    """Feed the previous reward r_{t-1} to the encoders."""

    def __post_init__(self) -> None:
        _choice("rnn", self.rnn, ("gru", "lstm"))
        for name in ("rnn_hidden", "embed_dim", "seq_len", "seq_batch"):
            check_count(flag(name), getattr(self, name))
        if self.embed_dim < 2:
            raise ConfigError(
                f"--embed-dim must be >= 2 (the others are half), got {self.embed_dim}"
            )


@dataclass(frozen=True)
class TrainConfig:
    """One training run: environment, algorithm, budget, schedule and evaluation."""

    algo: AlgoName = "sac"
    """Algorithm to train (a row of :data:`~guidedrl.config.algorithms.ALGORITHMS`)."""
    env: str = "guidedrl/POMDP-Hopper-v4"
    """Gymnasium environment id (guidedrl/POMDP-*-v4|v5, or a plain id such as Hopper-v4)."""
    steps: int = 1_000_000
    """Total environment steps."""
    episodes: int | None = None
    """Stop at the end of this many training episodes if that comes before --steps;
    default none, and 10,000 (the original's budget) for the pedestrian-crossing task."""
    seed: int = 0
    """Seed of everything random in the run (networks, exploration, environments)."""
    out: str | None = None
    """Run directory; default runs/<algo>-<env>-seed<seed>."""
    overwrite: bool = False
    """Replace an existing run directory at --out."""

    history: int | None = None
    """History length H (last H observation-action pairs and o_t); default 0 for sac/td3,
    4 for guided-sac/asym-sac."""
    history_actions: bool = True
    """Include the previous actions in the history."""
    policy_input: Literal["history", "observation", "state"] = "observation"
    """What the actor and critic see: the history of observations (history; its earlier
    spelling observation is kept and is what config.json records), or the full state."""

    gamma: float | None = None
    """Discount factor; default 0.99, and 0.98 for the pedestrian-crossing task (its spec)."""
    tau: float = 0.005
    """Polyak rate of the target networks: targ <- (1 - tau) targ + tau net."""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critics."""
    hidden_sizes: tuple[int, ...] = (256, 256)
    """Hidden layer widths of every actor and critic (ReLU)."""
    batch_size: int = 100
    """Minibatch size of each gradient step."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity in transitions."""
    start_steps: int = 10_000
    """Uniform-random actions for this many initial steps."""
    update_after: int = 1_000
    """No gradient step before this many environment steps."""
    update_every: int = 50
    """Every this many steps, run this many gradient steps (one per step on average)."""
    max_episode_steps: int | None = None
    """Time limit of training and evaluation episodes; default the environment's own."""

    eval_every: int = 10_000
    """Evaluate the deterministic policy every this many environment steps."""
    eval_episodes: int = 10
    """Episodes per evaluation, on a separate, separately seeded environment."""

    checkpoint_every: int = 50_000
    """Write a resumable checkpoint (agent, buffer, RNG states) at the first episode end
    after every this many steps, and at the end; 0 disables it."""
    keep_checkpoints: bool = False
    """Keep checkpoints/ (with the replay buffer) after the run finishes; the final agent
    is always kept in agent.safetensors."""
    threads: int = 1
    """XLA CPU threads; 1 makes runs bit-reproducible (set before JAX is imported)."""
    progress: bool = True
    """Show a progress bar."""
    tensorboard: bool = True
    """Write TensorBoard event files to <out>/tb."""

    sac: SACConfig = field(default_factory=SACConfig)
    td3: TD3Config = field(default_factory=TD3Config)
    guided: GuidedSACConfig = field(default_factory=GuidedSACConfig)
    recurrent: RecurrentConfig = field(default_factory=RecurrentConfig)

    def __post_init__(self) -> None:
        _choice("algo", self.algo, ALGOS)
        if self.history is None:
            object.__setattr__(self, "history", ALGORITHMS[self.algo].default_history)
        if self.policy_input == "history":  # the name that says what it is; saved as before
            object.__setattr__(self, "policy_input", "observation")
        if self.algo in PRIVILEGED_ALGOS and self.policy_input != "observation":
            raise ConfigError(
                f"--algo {self.algo} trains a control actor on observations; "
                f"--policy-input {self.policy_input} is not allowed"
            )
        _choice("policy_input", self.policy_input, ("observation", "state"))
        for name in (
            "steps",
            "batch_size",
            "buffer_size",
            "update_every",
            "eval_every",
            "eval_episodes",
            "threads",
        ):
            check_count(flag(name), getattr(self, name))
        for name in ("start_steps", "update_after", "checkpoint_every"):
            check_count(flag(name), getattr(self, name), minimum=0)
        if not isinstance(self.seed, int) or not 0 <= self.seed < 2**31:
            raise ConfigError(f"--seed must be an integer in [0, 2^31), got {self.seed!r}")
        check_count("--history", self.history, minimum=0)
        if self.algo in RECURRENT_ALGOS and self.history > 0:
            raise ConfigError(
                f"--algo {self.algo} remembers through its recurrent encoder; "
                f"--history {self.history} is not allowed (it takes --seq-len)"
            )
        if self.algo in RECURRENT_ALGOS and self.policy_input != "observation":
            raise ConfigError(
                f"--algo {self.algo} reads observations; --policy-input state is not allowed"
            )
        sac = self.sac
        if (
            (sac.target_entropy is not None or sac.target_entropy_scale != 1.0)
            and "sac" in SECTIONS[self.algo]
            and self.algo not in ALWAYS_TUNED
            and not sac.tune_alpha
        ):
            raise ConfigError(
                f"--algo {self.algo} keeps alpha fixed at {sac.alpha}; --target-entropy and "
                "--target-entropy-scale need --tune-alpha"
            )
        if self.policy_input == "state" and self.history > 0:
            raise ConfigError(
                f"--history {self.history} needs --policy-input observation "
                "(the full state is Markov; it needs no history)"
            )
        if self.episodes is None:  # the task's preset (the driving task: 10,000)
            object.__setattr__(self, "episodes", task_episodes(self.env))
        if self.episodes is not None:
            check_count("--episodes", self.episodes)
        if self.gamma is None:
            object.__setattr__(self, "gamma", task_gamma(self.env))
        _unit_interval("gamma", self.gamma)
        _unit_interval("tau", self.tau, open_low=True)
        _positive("actor_lr", self.actor_lr)
        _positive("critic_lr", self.critic_lr)
        if not self.hidden_sizes or any(
            isinstance(h, bool) or not isinstance(h, int) or h <= 0 for h in self.hidden_sizes
        ):
            raise ConfigError(
                f"--hidden-sizes must be one or more positive integers, got {self.hidden_sizes!r}"
            )
        if self.max_episode_steps is not None:
            check_count("--max-episode-steps", self.max_episode_steps)
        if self.batch_size > self.buffer_size:
            raise ConfigError(
                f"--batch-size {self.batch_size} exceeds --buffer-size {self.buffer_size}"
            )
        if not isinstance(self.env, str) or not self.env:
            raise ConfigError(f"--env must be a Gymnasium id, got {self.env!r}")
        check_env_id(self.env)

    @property
    def run_dir(self) -> str:
        if self.out is not None:
            return self.out
        return f"runs/{self.algo}-{self.env.replace('/', '_')}-seed{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def results_dict(self) -> dict[str, Any]:
        """The fields that shape this run's results: all but :data:`NOT_RESULTS` and the
        sections that its algorithm does not read (:func:`results_of` for a saved dict)."""
        return results_of(self.to_dict())

    def fingerprint(self) -> str:
        """Hash of :meth:`results_dict`, less the :data:`ADDED_SINCE_0_4` fields at their
        defaults."""
        return _hash(self._without_later_defaults(self.results_dict()))

    def _without_later_defaults(self, d: dict[str, Any]) -> dict[str, Any]:
        """``d`` without the :data:`ADDED_SINCE_0_4` fields that hold their defaults."""
        d = dict(d)
        for section, added in ADDED_SINCE_0_4.items():
            if section in d:
                default = type(getattr(self, section))()
                d[section] = {
                    k: v
                    for k, v in d[section].items()
                    if not (k in added and v == getattr(default, k))
                }
        return d

    def same_results_as(self, fingerprint: str) -> bool:
        """Whether a checkpoint with ``fingerprint`` was written by a config with this one's
        results. Checkpoints before 0.3 hashed every field but out, overwrite, progress,
        tensorboard and keep_checkpoints (there was no recurrent section)."""
        old = NOT_RESULTS - {"checkpoint_every", "threads"} | set(ADDED_IN_0_3[""])
        every = self._without_later_defaults(self.to_dict())
        legacy = {k: v for k, v in every.items() if k not in old}
        for section, added in ADDED_IN_0_3.items():
            if section:
                legacy[section] = {k: v for k, v in legacy[section].items() if k not in added}
        return fingerprint in (self.fingerprint(), _hash(legacy))

    @classmethod
    def from_flags(cls, **flags: Any) -> TrainConfig:
        """A config from the command line's flag names, flat: any field of TrainConfig or
        of the section its algorithm reads, so that nobody needs to know which section a
        field lives in (``TrainConfig.from_flags(algo="guided-sac", tune_alpha=True,
        imitation="none", steps=50_000)``; dashes as underscores). An unknown name, or one
        of a section the algorithm does not read, is one :class:`ConfigError`."""
        import difflib

        from guidedrl.config.reflect import build
        from guidedrl.config.reflect import flags as known

        fields = known()
        algo = flags.get("algo", "sac")
        top: dict[str, Any] = {}
        by_section: dict[str, dict[str, Any]] = {}
        for key, value in flags.items():
            name = key.replace("-", "_")
            if name not in fields:
                close = difflib.get_close_matches(name, list(fields), n=3, cutoff=0.6)
                hint = f"; did you mean {', '.join(close)}?" if close else ""
                raise ConfigError(f"unknown flag {name!r}{hint}")
            section = fields[name].section
            if section is None:
                top[name] = tuple(value) if name == "hidden_sizes" else value
                continue
            why = misplaced_section(algo, section)
            if why:
                raise ConfigError(f"{name} ({flag(name)}) {why}")
            by_section.setdefault(section, {})[name] = value
        return build(top, by_section)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Rebuild a config saved by :meth:`to_dict` (validating it again)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown config keys: {', '.join(unknown)}")
        data = dict(data)
        sections = (
            ("sac", SACConfig),
            ("td3", TD3Config),
            ("guided", GuidedSACConfig),
            ("recurrent", RecurrentConfig),
        )
        for name, sub in sections:
            if name in data and isinstance(data[name], dict):
                data[name] = sub(**data[name])
        if "hidden_sizes" in data:
            data["hidden_sizes"] = tuple(data["hidden_sizes"])
        return cls(**data)

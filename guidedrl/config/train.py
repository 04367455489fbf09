"""One training run as data: :class:`TrainConfig` (every flag, validated once in
``__post_init__``), built from the CLI's flat names by :func:`config_from_flags` (the
one builder of the CLI, study files and the Python API) or from a saved ``config.json``
by :meth:`TrainConfig.from_dict`."""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

from guidedrl.config.algorithms import (
    ALGORITHMS,
    ALGOS,
    ALWAYS_TUNED,
    DEFAULT_ALGO,
    PRIVILEGED_ALGOS,
    RECURRENT_ALGOS,
    SECTIONS,
    AlgoName,
)
from guidedrl.config.fingerprints import defaults, differences, digest, legacy_match, results_of
from guidedrl.config.sections import (
    DistillConfig,
    GuidedSACConfig,
    RecurrentConfig,
    SACConfig,
    TD3Config,
)
from guidedrl.config.tasks import task_episodes, task_gamma
from guidedrl.config.validate import (
    check_env_id,
    choice,
    flag,
    misplaced_section,
    positive,
    unit_interval,
)
from guidedrl.errors import ConfigError, check_count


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


@dataclass(frozen=True)
class TrainConfig:
    """One training run: environment, algorithm, budget, schedule and evaluation."""

    algo: AlgoName = DEFAULT_ALGO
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
    policy_input: Literal["history", "observation", "state"] = "history"
    """What the actor and critic see: the history of observations (history, what
    config.json records since 0.6; the earlier spelling observation is still read), or
    the full state."""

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
    distill: DistillConfig = field(default_factory=DistillConfig)

    def __post_init__(self) -> None:
        choice("algo", self.algo, ALGOS)
        if self.history is None:
            object.__setattr__(self, "history", ALGORITHMS[self.algo].default_history)
        if self.policy_input == "observation":  # the saved value until 0.6, read as ever
            object.__setattr__(self, "policy_input", "history")
        if self.algo in PRIVILEGED_ALGOS and self.policy_input != "history":
            raise ConfigError(
                f"--algo {self.algo} trains a control actor on observations; "
                f"--policy-input {self.policy_input} is not allowed"
            )
        choice("policy_input", self.policy_input, ("history", "state"))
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
        if self.algo in RECURRENT_ALGOS and self.policy_input != "history":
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
        self._check_learning_targets()
        if self.policy_input == "state" and self.history > 0:
            raise ConfigError(
                f"--history {self.history} needs --policy-input history "
                "(the full state is Markov; it needs no history)"
            )
        if self.episodes is None:  # the task's preset (the driving task: 10,000)
            object.__setattr__(self, "episodes", task_episodes(self.env))
        if self.episodes is not None:
            check_count("--episodes", self.episodes)
        if self.gamma is None:
            object.__setattr__(self, "gamma", task_gamma(self.env))
        unit_interval("gamma", self.gamma)
        unit_interval("tau", self.tau, open_low=True)
        positive("actor_lr", self.actor_lr)
        positive("critic_lr", self.critic_lr)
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

    def _check_learning_targets(self) -> None:
        """The state as a learning target: distilled-sac needs its teacher; --belief-weight
        needs a history-reading actor with a trunk or an encoder (not --policy-input
        state)."""
        if "distill" in SECTIONS[self.algo] and not self.distill.teacher:
            raise ConfigError(
                f"--algo {self.algo} needs --teacher RUN_DIR (a finished run whose policy "
                "reads the state, --policy-input state, on the same environment)"
            )
        if self.sac.belief_weight == 0:
            return
        # the API refuses what the CLI and study files refuse: a head nothing would train
        if (where := misplaced_section(self.algo, "sac")) is not None:
            raise ConfigError(f"--belief-weight {where}")
        if "distill" in SECTIONS[self.algo]:  # reads the sac section, carries no head
            carriers = [a for a in ALGOS if "sac" in SECTIONS[a] and "distill" not in SECTIONS[a]]
            raise ConfigError(
                f"--belief-weight: --algo {self.algo}'s student carries no belief head "
                "(the state is its teacher's and its critic's input); use it with --algo "
                + ", ".join(carriers[:-1])
                + f" or {carriers[-1]}"
            )
        if self.policy_input == "state":
            raise ConfigError(
                "--belief-weight predicts the state from the history: it needs "
                "--policy-input history, not state"
            )
        if self.sac.belief_trunk == "critic" and self.algo != "sac":
            raise ConfigError(
                "--belief-trunk critic needs a critic that reads the history alone "
                f"(--algo sac), not --algo {self.algo}"
            )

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
        """Hash of :meth:`results_dict` (a checkpoint also records the dict itself)."""
        return digest(self.results_dict())

    def differences_from(self, recorded: dict[str, Any]) -> list[str]:
        """Where this run's results dict differs from a checkpoint's ``recorded`` one; a
        field the record lacks (added since) counts as its declared default."""
        current = json.loads(json.dumps(self.results_dict()))
        if recorded.get("policy_input") == "observation":  # recorded before 0.6
            recorded = {**recorded, "policy_input": "history"}
        return differences(recorded, current, defaults(self))

    def same_results_as(self, fingerprint: str) -> bool:
        """Whether a checkpoint that recorded only ``fingerprint`` (every checkpoint before
        0.6) was written by a config with this one's results (:func:`legacy_match`)."""
        every = self.to_dict()
        return fingerprint == self.fingerprint() or legacy_match(fingerprint, every, defaults(self))

    @classmethod
    def from_flags(cls, **flags: Any) -> TrainConfig:
        """A config from the command line's flag names, flat: any field of TrainConfig or
        of the section its algorithm reads, so that nobody needs to know which section a
        field lives in (``TrainConfig.from_flags(algo="guided-sac", tune_alpha=True,
        imitation="none", steps=50_000)``; dashes as underscores). An unknown name, or one
        of a section the algorithm does not read, is one :class:`ConfigError`. The CLI
        and study files build their configs here too."""
        return config_from_flags(flags)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Rebuild a config saved by :meth:`to_dict` (validating it again)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown config keys: {', '.join(unknown)}")
        data = dict(data)
        for name, sub in section_classes().items():
            if name in data and isinstance(data[name], dict):
                data[name] = sub(**data[name])
        if "hidden_sizes" in data:
            data["hidden_sizes"] = tuple(data["hidden_sizes"])
        return cls(**data)


def section_classes() -> dict[str, type]:
    """``{field name: section class}`` of TrainConfig's nested sections."""
    hints = typing.get_type_hints(TrainConfig)
    return {
        f.name: hints[f.name]
        for f in dataclasses.fields(TrainConfig)
        if dataclasses.is_dataclass(hints[f.name])
    }


def field_sections() -> dict[str, str | None]:
    """``{field name: its section, or None for TrainConfig's own}``, sections flattened."""
    subs = section_classes()
    out: dict[str, str | None] = {f.name: None for f in dataclasses.fields(TrainConfig)}
    for name in subs:
        del out[name]
    for name, sub in subs.items():
        out |= {f.name: name for f in dataclasses.fields(sub)}
    return out


def config_from_flags(flags: dict[str, Any], *, spell=None) -> TrainConfig:
    """:meth:`TrainConfig.from_flags` of a dict; ``spell(name)`` names a field in an error
    (default ``"name (--name)"``; the CLI names the flag alone)."""
    import difflib

    spell = spell or (lambda name: f"{name} ({flag(name)})")
    where = field_sections()
    algo = flags.get("algo", DEFAULT_ALGO)
    top: dict[str, Any] = {}
    by_section: dict[str, dict[str, Any]] = {}
    for key, value in flags.items():
        name = key.replace("-", "_")
        if name not in where:
            close = difflib.get_close_matches(name, list(where), n=3, cutoff=0.6)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise ConfigError(f"unknown flag {name!r}{hint}")
        value = tuple(value) if isinstance(value, list) else value
        section = where[name]
        if section is None:
            top[name] = value
            continue
        why = misplaced_section(algo, section) if algo in ALGOS else None
        if why:
            raise ConfigError(f"{spell(name)} {why}")
        by_section.setdefault(section, {})[name] = value
    nested = {name: sub(**by_section.get(name, {})) for name, sub in section_classes().items()}
    return TrainConfig(**top, **nested)

"""The configuration sections an algorithm reads besides :class:`~guidedrl.config.TrainConfig`'s
own fields (the algorithm table's ``sections``): SAC's, TD3's, guided SAC's (with the
flags its training signals own: :mod:`guidedrl.algos.signals`) and the recurrent
encoders'. Each field has its docstring (the CLI's help) and is validated in
``__post_init__``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from guidedrl.config.validate import choice, flag, non_negative, positive, unit_interval
from guidedrl.errors import ConfigError, check_count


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
    belief_weight: float = 0.0
    """Weight of a belief head on the actor's trunk (recurrent-sac: its encoder's output)
    that predicts the normalised privileged state from the history (Gaussian NLL;
    guidedrl.algos.belief): the state as a learning target, never an input; 0 (default):
    no head. sac, asym-sac, guided-sac, recurrent-sac."""
    belief_trunk: Literal["actor", "critic"] = "actor"
    """Where the belief head sits: on the actor's trunk (default), or on each twin critic's
    trunk (critic: its last hidden layer), trained with the critic's loss at its learning
    rate. Only where the critic reads the history alone (--algo sac); the deployed actor
    then learns from the state only through the critic it follows."""

    def __post_init__(self) -> None:
        positive("alpha", self.alpha)
        positive("alpha_lr", self.alpha_lr)
        non_negative("belief_weight", self.belief_weight)
        choice("tune_alpha_from", self.tune_alpha_from, ("update-after", "start-steps"))
        choice("belief_trunk", self.belief_trunk, ("actor", "critic"))
        if self.belief_trunk != "actor" and self.belief_weight == 0:
            raise ConfigError(
                f"--belief-trunk {self.belief_trunk} places a belief head: it needs "
                "--belief-weight > 0"
            )
        if self.target_entropy is not None and not math.isfinite(self.target_entropy):
            raise ConfigError(f"--target-entropy must be finite, got {self.target_entropy!r}")
        positive("target_entropy_scale", self.target_entropy_scale)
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
        non_negative("act_noise", self.act_noise)
        non_negative("target_noise", self.target_noise)
        non_negative("noise_clip", self.noise_clip)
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
        choice("critic_input", self.critic_input, ("history+state", "state", "history"))
        if self.imitation_weight is None:
            object.__setattr__(self, "imitation_weight", 0.4 if self.imitation_normalize else 1.0)
        non_negative("imitation_weight", self.imitation_weight)
        choice("imitation_weighting", self.imitation_weighting, ("none", "advisor"))
        choice("advisor_rl", self.advisor_rl, ("whole", "complement"))
        positive("advisor_kappa", self.advisor_kappa)
        unit_interval("advisor_floor", self.advisor_floor)
        positive("imitation_weight_lr", self.imitation_weight_lr)
        positive("imitation_weight_max", self.imitation_weight_max)
        positive("guide_trust_weight", self.guide_trust_weight)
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
            positive("imitation_target", self.imitation_target)
            positive("imitation_weight", self.imitation_weight)  # beta starts here; log beta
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
        choice("schedule", self.schedule, ("alternate-step", "alternate-episode", "guide-prob"))
        choice("imitation", self.imitation, ("mse", "kl", "none"))
        choice("alpha_mode", self.alpha_mode, ("per-actor", "shared"))
        choice("target_actor", self.target_actor, ("control", "guide"))
        if self.schedule == "guide-prob":
            if self.guide_prob is None:
                object.__setattr__(self, "guide_prob", 0.5)
            unit_interval("guide_prob", self.guide_prob)
        else:
            for name in ("guide_prob", "guide_prob_final", "guide_prob_decay"):
                if getattr(self, name) is not None:
                    raise ConfigError(
                        f"{flag(name)} {getattr(self, name)} needs --schedule guide-prob "
                        f"(the schedule is {self.schedule})"
                    )
        if self.guide_prob_final is not None:
            unit_interval("guide_prob_final", self.guide_prob_final)
            if self.guide_prob_decay is None:
                object.__setattr__(self, "guide_prob_decay", 0.5)
        elif self.guide_prob_decay is not None:
            raise ConfigError(
                f"--guide-prob-decay {self.guide_prob_decay} needs --guide-prob-final"
            )
        if self.guide_prob_decay is not None:
            unit_interval("guide_prob_decay", self.guide_prob_decay, open_low=True)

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
        positive("tgrl_weight_step", self.tgrl_weight_step)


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
        choice("rnn", self.rnn, ("gru", "lstm"))
        for name in ("rnn_hidden", "embed_dim", "seq_len", "seq_batch"):
            check_count(flag(name), getattr(self, name))
        if self.embed_dim < 2:
            raise ConfigError(
                f"--embed-dim must be >= 2 (the others are half), got {self.embed_dim}"
            )


@dataclass(frozen=True)
class DistillConfig:
    """A distilled student (guidedrl.algos.distill): a teacher that reads the state, a
    student on the history trained by DAgger, then fine-tuned by SAC on its own
    (history, state) critic."""

    teacher: str = ""
    """Run directory of the teacher: a finished run on the same environment whose policy
    reads the privileged state (--policy-input state); required by distilled-sac. Its own
    environment steps are part of the method's cost (its progress.csv has them)."""
    dagger_steps: int = 100_000
    """Environment steps of the DAgger phase: the teacher's share of acting falls from 1
    to 0 over them, and the student regresses the teacher's action on every state the
    buffer holds (its own included); then SAC fine-tunes the student."""

    def __post_init__(self) -> None:
        check_count(flag("dagger_steps"), self.dagger_steps)
        if not isinstance(self.teacher, str):
            raise ConfigError(f"--teacher must be a run directory, got {self.teacher!r}")

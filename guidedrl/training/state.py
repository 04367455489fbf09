"""The loop's state: everything beyond the agent and the replay buffer that a checkpoint
carries, as one dataclass written to and read from a checkpoint manifest in one place."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

# Random streams of a run besides the agent's PRNG key: exploration noise and random
# actions, replay sampling, and guided SAC's guide-prob schedule.
STREAMS = ("act", "sample", "schedule")


@dataclass
class LoopState:
    """Where a run is: its step and episode counters, what the next progress row averages,
    and its NumPy random streams.

    ``step`` is the last environment step taken; ``time_elapsed`` the training time of
    earlier sittings (a resumed run adds its own).
    """

    rng: dict[str, np.random.Generator]
    step: int = 0
    episode: int = 0
    returns_since_eval: list[float] = field(default_factory=list)
    phase_metrics: list[dict[str, float]] = field(default_factory=list)
    time_elapsed: float = 0.0

    @classmethod
    def fresh(cls, seeds: list[np.random.SeedSequence]) -> LoopState:
        """Streams from ``seeds`` (``SeedSequence(seed).spawn(4)``: 0 act, 1 sample,
        3 schedule; 2 seeds the agent's key)."""
        act, sample, _, schedule = seeds
        rng = {"act": act, "sample": sample, "schedule": schedule}
        return cls({k: np.random.default_rng(v) for k, v in rng.items()})

    # The manifest keys below are those of every checkpoint since 0.1: old runs resume.
    def to_manifest(self) -> dict[str, Any]:
        return {
            "episode": self.episode,
            "rng": {k: self.rng[k].bit_generator.state for k in STREAMS},
            "returns_since_eval": self.returns_since_eval,
            "phase_metrics": self.phase_metrics,
            "time_elapsed": self.time_elapsed,
        }

    def restore(self, manifest: dict[str, Any]) -> None:
        """Continue from a checkpoint's manifest (its ``step`` is that of the checkpoint)."""
        for k in STREAMS:
            self.rng[k].bit_generator.state = manifest["rng"][k]
        self.step, self.episode = manifest["step"], manifest["episode"]
        self.returns_since_eval = manifest["returns_since_eval"]
        self.phase_metrics = manifest["phase_metrics"]
        self.time_elapsed = manifest["time_elapsed"]

    def next_row_done(self) -> None:
        """A progress row was written: start averaging afresh."""
        self.returns_since_eval, self.phase_metrics = [], []

"""Replay buffer that stores each environment step once and builds histories at sample time.

Per step it keeps the observation, the privileged state, the action, the reward, the
``terminated`` flag (time-limit truncation is *not* stored as terminal: it bootstraps),
the next observation and next state, the step's index within its episode and a global
step counter. The history ``h_t`` of a sampled step is gathered by index from the
previous entries of the same episode; the per-episode index stops the gather at the
episode start, and the global counter stops it where the ring has overwritten the
past. Storing stacked histories instead would multiply the observation memory by H+1.
"""

from __future__ import annotations

import numpy as np

from guidedrl.batches import Batch, SequenceBatch
from guidedrl.history import HistorySpec


class ReplayBuffer:
    """A preallocated ring of transitions, float32 throughout."""

    def __init__(
        self, capacity: int, obs_dim: int, state_dim: int, act_dim: int, history: HistorySpec
    ):
        if capacity <= 0:
            raise ValueError(f"buffer capacity must be positive, got {capacity}")
        self.capacity = capacity
        self.history = history
        n = capacity
        self.obs = np.zeros((n, obs_dim), np.float32)
        self.next_obs = np.zeros((n, obs_dim), np.float32)
        self.state = np.zeros((n, state_dim), np.float32)
        self.next_state = np.zeros((n, state_dim), np.float32)
        self.action = np.zeros((n, act_dim), np.float32)
        self.reward = np.zeros(n, np.float32)
        self.terminated = np.zeros(n, np.float32)
        self.episode_step = np.zeros(n, np.int32)  # position of the step in its episode
        self.time = np.full(n, -1, np.int64)  # global index of the step; -1 = empty
        self.actor = np.zeros(n, np.int8)  # which acting policy chose the action (guided SAC)
        self.ptr = 0
        self.size = 0
        self.total = 0

    @property
    def nbytes(self) -> int:
        arrays = (
            self.obs,
            self.next_obs,
            self.state,
            self.next_state,
            self.action,
            self.reward,
            self.terminated,
            self.episode_step,
            self.time,
            self.actor,
        )
        return sum(a.nbytes for a in arrays)

    def add(
        self,
        obs,
        state,
        action,
        reward,
        terminated,
        next_obs,
        next_state,
        episode_step: int,
        actor: int = 0,
    ) -> None:
        i = self.ptr
        self.obs[i] = obs
        self.state[i] = state
        self.action[i] = action
        self.reward[i] = reward
        self.terminated[i] = float(terminated)
        self.next_obs[i] = next_obs
        self.next_state[i] = next_state
        self.episode_step[i] = episode_step
        self.actor[i] = actor
        self.time[i] = self.total
        self.total += 1
        self.ptr = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def _past(self, idx: np.ndarray, offsets: np.ndarray):
        """Observations and actions ``offsets`` steps before ``idx``, with validity."""
        j = (idx[..., None] - offsets) % self.capacity
        valid = (self.episode_step[idx][..., None] >= offsets) & (
            self.time[j] == self.time[idx][..., None] - offsets
        )
        return self.obs[j], self.action[j], valid

    def histories(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(h_t, h_{t+1})`` for the stored steps ``idx``, in :class:`HistorySpec` layout."""
        spec = self.history
        if spec.length == 0:
            return self.obs[idx], self.next_obs[idx]
        offsets = np.arange(spec.length, 0, -1)  # H, ..., 1: oldest first
        h = spec.assemble(*self._past(idx, offsets), self.obs[idx])
        # h_{t+1} ends in o_{t+1} and looks back over steps t, t-1, ..., t-H+1.
        h_next = spec.assemble(*self._past(idx, offsets - 1), self.next_obs[idx])
        return h, h_next

    def gather(self, idx: np.ndarray) -> Batch:
        """The transitions at ``idx`` (any shape), as fresh arrays (never views)."""
        h, h_next = self.histories(idx)
        return Batch(
            history=h,
            action=self.action[idx],
            reward=self.reward[idx],
            next_history=h_next,
            terminated=self.terminated[idx],
            state=self.state[idx],
            next_state=self.next_state[idx],
        )

    def sample(self, rng: np.random.Generator, batch_size: int, num_batches: int = 1) -> Batch:
        """``num_batches`` independent uniform minibatches, shaped ``(num_batches, batch_size)``."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=(num_batches, batch_size))
        return self.gather(idx)

    def windows(self, idx: np.ndarray, length: int, with_state: bool = False) -> SequenceBatch:
        """Windows of ``length`` steps ending at the stored steps ``idx`` (any shape):
        arrays ``(*idx.shape, length, ·)``, masked where a step belongs to an earlier
        episode (or has been overwritten), with each step's state where ``with_state``.
        Each step is still stored once; a window is gathered by index, like a history."""
        offsets = np.arange(length - 1, -1, -1)  # L-1, ..., 0: oldest first
        j = (idx[..., None] - offsets) % self.capacity
        mask = (self.episode_step[idx][..., None] >= offsets) & (
            self.time[j] == self.time[idx][..., None] - offsets
        )
        # a_{t-1}, r_{t-1}: zero at an episode's start (and where the ring overwrote them).
        prev = (j - 1) % self.capacity
        keep = mask & (self.episode_step[j] > 0) & (self.time[prev] == self.time[j] - 1)
        keep = keep.astype(np.float32)
        m = mask.astype(np.float32)
        return SequenceBatch(
            obs=self.obs[j] * m[..., None],
            prev_action=self.action[prev] * keep[..., None],
            prev_reward=self.reward[prev] * keep,
            action=self.action[j] * m[..., None],
            reward=self.reward[j] * m,
            next_obs=self.next_obs[j] * m[..., None],
            terminated=self.terminated[j] * m,
            mask=m,
            state=self.state[j] * m[..., None] if with_state else None,
        )

    def sample_windows(
        self,
        rng: np.random.Generator,
        batch_size: int,
        length: int,
        num_batches: int = 1,
        with_state: bool = False,
    ) -> SequenceBatch:
        """``num_batches`` minibatches of ``batch_size`` windows of ``length`` steps, each
        ending at a uniformly drawn stored step: ``(num_batches, batch_size, length, ·)``;
        ``with_state``: with each step's privileged state (the same draw either way)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=(num_batches, batch_size))
        return self.windows(idx, length, with_state)

    # --- checkpoints -------------------------------------------------------------------

    FIELDS = (
        "obs",
        "next_obs",
        "state",
        "next_state",
        "action",
        "reward",
        "terminated",
        "episode_step",
        "time",
        "actor",
    )

    def rows(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Copies of the rows with global step indices ``[start, stop)`` (still stored)."""
        if not (max(0, self.total - self.capacity) <= start <= stop <= self.total):
            raise ValueError(
                f"rows [{start}, {stop}) are not in the buffer "
                f"(it holds [{max(0, self.total - self.capacity)}, {self.total}))"
            )
        slots = np.arange(start, stop) % self.capacity
        return {f: getattr(self, f)[slots] for f in self.FIELDS}

    def restore_rows(self, start: int, arrays: dict[str, np.ndarray]) -> None:
        """Write rows saved by :meth:`rows` back to their slots (checkpoint restore)."""
        n = len(arrays["time"])
        slots = np.arange(start, start + n) % self.capacity
        for f in self.FIELDS:
            dst, src = getattr(self, f), arrays[f]
            if src.shape[1:] != dst.shape[1:] or src.dtype != dst.dtype or len(src) != n:
                raise ValueError(
                    f"buffer field {f}: {src.dtype}{list(src.shape)} does not fit "
                    f"{dst.dtype}{list(dst.shape[1:])}"
                )
            dst[slots] = src

    def set_counters(self, total: int) -> None:
        self.total = int(total)
        self.size = min(self.total, self.capacity)
        self.ptr = self.total % self.capacity

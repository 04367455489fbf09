"""The history input ``h_t`` shared by acting (online) and learning (replay buffer).

Layout of the flat vector, oldest first (``H`` = history length)::

    [o_{t-H}, a_{t-H}, m_{t-H},  ...,  o_{t-1}, a_{t-1}, m_{t-1},  o_t]

``a_{t-k}`` is the action taken after ``o_{t-k}`` in the policy's [-1, 1] scale
(omitted when ``actions=False``) and ``m_{t-k}`` is 1.0 for a real step and 0.0 for
zero padding before the episode start. ``H = 0`` gives ``o_t`` alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HistorySpec:
    """Shape of the history input."""

    obs_dim: int
    act_dim: int
    length: int
    actions: bool = True

    def __post_init__(self) -> None:
        if self.length < 0:
            raise ValueError(f"history length must be >= 0, got {self.length}")

    @property
    def slot_dim(self) -> int:
        """Width of one past step: observation, action (optional) and validity flag."""
        return self.obs_dim + (self.act_dim if self.actions else 0) + 1

    @property
    def dim(self) -> int:
        return self.length * self.slot_dim + self.obs_dim

    def assemble(
        self, past_obs: np.ndarray, past_act: np.ndarray, valid: np.ndarray, obs: np.ndarray
    ) -> np.ndarray:
        """Flatten ``(..., H, ·)`` past steps and the current ``(..., obs_dim)`` observation.

        Padding is zeroed here, whatever ``past_obs``/``past_act`` hold where ``valid`` is 0.
        """
        if self.length == 0:
            return np.asarray(obs, dtype=np.float32)
        m = valid.astype(np.float32)[..., None]
        parts = [past_obs * m]
        if self.actions:
            parts.append(past_act * m)
        parts.append(m)
        slots = np.concatenate(parts, axis=-1)
        flat = slots.reshape(*slots.shape[:-2], self.length * self.slot_dim)
        return np.concatenate([flat, obs], axis=-1).astype(np.float32, copy=False)


class HistoryTracker:
    """Keeps the last ``H`` (observation, action) pairs of the running episode."""

    def __init__(self, spec: HistorySpec):
        self.spec = spec
        h = spec.length
        self._obs = np.zeros((h, spec.obs_dim), np.float32)
        self._act = np.zeros((h, spec.act_dim), np.float32)
        self._valid = np.zeros(h, bool)

    def reset(self) -> None:
        self._obs[:] = 0.0
        self._act[:] = 0.0
        self._valid[:] = False

    def push(self, obs: np.ndarray, action: np.ndarray) -> None:
        """Record that ``action`` was taken after observing ``obs``."""
        if self.spec.length == 0:
            return
        self._obs[:-1] = self._obs[1:]
        self._act[:-1] = self._act[1:]
        self._valid[:-1] = self._valid[1:]
        self._obs[-1] = obs
        self._act[-1] = action
        self._valid[-1] = True

    def input(self, obs: np.ndarray) -> np.ndarray:
        """The flat history ending in the current observation ``obs``."""
        return self.spec.assemble(self._obs, self._act, self._valid, np.asarray(obs, np.float32))

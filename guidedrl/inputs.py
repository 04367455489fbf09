"""What a network reads: one :class:`Source` type for every actor, critic and policy.

- ``history``: the flat history ``h_t`` of the last H observation-action pairs and
  ``o_t`` (:mod:`guidedrl.history`); with H = 0 it is the observation ``o_t`` alone.
- ``state``: the privileged full state ``s_t = info["state"]`` (the environment's state,
  never the agent's training state, which is called the *agent*).
- ``history+state``: ``h_t`` then ``s_t``, concatenated (guided SAC's guide; the critic
  of guided and asymmetric SAC).

The configuration's spelling is the same: ``--policy-input history`` (the history of
observations; ``o_t`` when H = 0), saved as ``history`` since 0.6 (``observation`` before,
still read); policy files written before 0.3 say ``observation`` / ``observation+state``;
:meth:`Source.parse` reads both.
Selecting an input is written once for NumPy (acting, evaluation) and once for JAX
(:meth:`Source.select`, on a :class:`~guidedrl.batches.Batch`).
"""

from __future__ import annotations

import enum
from typing import Any

import numpy as np

from guidedrl.errors import GuidedRLError

# Earlier spellings of the same sources (config values, pre-0.3 policy files).
_ALIASES = {"observation": "history", "observation+state": "history+state"}


class Source(enum.StrEnum):
    HISTORY = "history"
    STATE = "state"
    HISTORY_STATE = "history+state"

    @classmethod
    def parse(cls, name: str | Source) -> Source:
        """The source named ``name`` in the current or an earlier spelling."""
        try:
            return cls(_ALIASES.get(name, name))
        except ValueError:
            known = ", ".join(s.value for s in cls)
            raise ValueError(f"unknown input source {name!r} (known: {known})") from None

    @property
    def reads_history(self) -> bool:
        return self is not Source.STATE

    @property
    def reads_state(self) -> bool:
        return self is not Source.HISTORY

    def width(self, history_dim: int, state_dim: int) -> int:
        """Input width for a history ``history_dim`` wide and a state ``state_dim`` wide."""
        return history_dim * self.reads_history + state_dim * self.reads_state

    def select(self, batch: Any, *, next_: bool = False):
        """The input of every transition of ``batch`` (a :class:`Batch` of JAX arrays), at
        ``t`` or, with ``next_``, at ``t + 1``."""
        import jax.numpy as jnp

        h = batch.next_history if next_ else batch.history
        s = batch.next_state if next_ else batch.state
        if self is Source.HISTORY:
            return h
        if self is Source.STATE:
            return s
        return jnp.concatenate([h, s], axis=-1)

    def select_np(self, history: np.ndarray | None, info: dict[str, Any]) -> np.ndarray:
        """The input now, in NumPy: ``info["state"]`` is read only by a source that needs it."""
        if not self.reads_state:
            return history
        if "state" not in info:
            raise GuidedRLError(
                f"this policy reads the full state ({self.value}), but the environment does "
                "not report info['state']"
            )
        state = np.asarray(info["state"], np.float32)
        if self is Source.STATE:
            return state
        return np.concatenate([history, state])

"""What learning reads from the replay buffer: transitions (:class:`Batch`) and windows of
consecutive steps (:class:`SequenceBatch`), and what an algorithm draws them from
(:class:`Replay`).

They sit below both the algorithms (:mod:`guidedrl.algos`), which learn from them, and the
buffer (:mod:`guidedrl.training.buffer`), which builds them, so neither imports the other.
Plain named tuples of arrays: no JAX here.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import numpy as np


class Batch(NamedTuple):
    """Transitions as arrays with leading ``(G, B)`` (or ``(B,)``) axes.

    ``history``/``next_history`` are the flat histories ``h_t``/``h_{t+1}`` (``o_t`` and
    ``o_{t+1}`` when H = 0). ``state``/``next_state`` are the privileged full states.
    ``action`` is in [-1, 1]; ``terminated`` is 1.0 only for a true terminal state
    (never for time-limit truncation, which bootstraps). :meth:`Source.select
    <guidedrl.inputs.Source.select>` picks a network's input from it.
    """

    history: Any
    action: Any
    reward: Any
    next_history: Any
    terminated: Any
    state: Any
    next_state: Any


class SequenceBatch(NamedTuple):
    """Windows of ``L`` consecutive steps, arrays with leading ``(G, B, L)`` (or
    ``(B, L)``) axes, for recurrent algorithms.

    Step ``t`` of a window holds ``obs`` ``o_t``, ``prev_action``/``prev_reward``
    ``a_{t-1}``/``r_{t-1}`` (zero at an episode's first step), ``action`` ``a_t``,
    ``reward`` ``r_t``, ``next_obs`` ``o_{t+1}`` and ``terminated`` (1.0 only for a true
    terminal state; truncation bootstraps). ``mask`` is 1.0 for the steps of the window's
    own episode and 0.0 for earlier steps of another episode (zero padding). ``state``
    (the privileged state ``s_t``, zero-padded) only for an algorithm that asks for it
    (a belief head's target); None, no leaf, otherwise.
    """

    obs: Any
    prev_action: Any
    prev_reward: Any
    action: Any
    reward: Any
    next_obs: Any
    terminated: Any
    mask: Any
    state: Any = None


class Replay(Protocol):
    """What an algorithm samples from (:meth:`guidedrl.algos.base.Algorithm.sample`): the
    replay buffer, :class:`guidedrl.training.buffer.ReplayBuffer`."""

    def sample(self, rng: np.random.Generator, batch_size: int, num_batches: int = 1) -> Batch:
        """``num_batches`` stacked minibatches of uniform transitions."""
        ...

    def sample_windows(
        self,
        rng: np.random.Generator,
        batch_size: int,
        length: int,
        num_batches: int = 1,
        with_state: bool = False,
    ) -> SequenceBatch:
        """``num_batches`` stacked minibatches of windows of ``length`` steps (with the
        privileged state of each step where ``with_state``)."""
        ...


__all__ = ["Batch", "Replay", "SequenceBatch"]

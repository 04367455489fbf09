"""What recurrent SAC and recurrent TD3 share: the encoders, the windows they learn
from, and the masked losses (Ni, Eysenbach & Salakhutdinov 2022, "Recurrent Model-Free
RL Can Be a Strong Baseline for Many POMDPs", ICML).

Per step the encoder reads the current observation ``o_t``, the previous action
``a_{t-1}`` and (optionally) the previous reward ``r_{t-1}``, each through its own
linear + ReLU embedding (Ni et al.'s feature extractors), concatenates them and feeds
one GRU or LSTM layer; its output ``z_t`` is what the actor's or critic's MLP head reads.
Actor and critic each own an encoder (Ni et al.'s main finding: sharing one hurts).

The cells are written out here (one fused input matmul and one fused hidden matmul per
step) rather than taken from Flax, so that the deployable NumPy policy
(:mod:`guidedrl.policy`) mirrors them line for line. A carry is one array: ``h`` for the
GRU, ``[c, h]`` for the LSTM; the output is ``h``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from guidedrl.algos.base import Algorithm, adam_step
from guidedrl.batches import SequenceBatch
from guidedrl.config import RecurrentConfig
from guidedrl.policy import EncoderSpec, PolicyInput, RecurrentPolicy

CELLS = ("gru", "lstm")


class Steps(NamedTuple):
    """Per-step inputs of an encoder, arrays shaped ``(..., L, ·)`` (or ``(..., ·)``)."""

    obs: Any
    prev_action: Any
    prev_reward: Any


def gru(x_gates: jax.Array, h_gates: jax.Array, h: jax.Array) -> jax.Array:
    """GRU update (Cho et al. 2014, as in PyTorch/Flax: the reset gate scales the
    hidden part of the candidate) from the fused gate pre-activations ``[r, z, n]``."""
    xr, xz, xn = jnp.split(x_gates, 3, axis=-1)
    hr, hz, hn = jnp.split(h_gates, 3, axis=-1)
    r = jax.nn.sigmoid(xr + hr)
    z = jax.nn.sigmoid(xz + hz)
    n = jnp.tanh(xn + r * hn)
    return (1.0 - z) * n + z * h


def lstm(x_gates: jax.Array, h_gates: jax.Array, carry: jax.Array) -> jax.Array:
    """LSTM update (Hochreiter & Schmidhuber 1997) from the fused gates ``[i, f, g, o]``;
    the carry is ``[c, h]``."""
    c, _ = jnp.split(carry, 2, axis=-1)
    i, f, g, o = jnp.split(x_gates + h_gates, 4, axis=-1)
    c = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(g)
    return jnp.concatenate([c, jax.nn.sigmoid(o) * jnp.tanh(c)], axis=-1)


class Encoder(nn.Module):
    """Embeddings and one recurrent cell; :meth:`embed` works on any leading shape,
    :meth:`cell` advances the carry one step."""

    spec: EncoderSpec

    def setup(self) -> None:
        s = self.spec
        gates = 3 * s.hidden if s.cell == "gru" else 4 * s.hidden
        self.embed_obs = nn.Dense(s.obs_embed)
        self.embed_act = nn.Dense(s.act_embed)
        self.embed_rew = nn.Dense(s.rew_embed) if s.rew_embed else None
        self.input_gates = nn.Dense(gates)
        self.hidden_gates = nn.Dense(gates, use_bias=False)

    def embed(self, steps: Steps) -> jax.Array:
        parts = [nn.relu(self.embed_obs(steps.obs)), nn.relu(self.embed_act(steps.prev_action))]
        if self.embed_rew is not None:
            parts.append(nn.relu(self.embed_rew(steps.prev_reward[..., None])))
        return jnp.concatenate(parts, axis=-1)

    def cell(self, carry: jax.Array, x: jax.Array) -> jax.Array:
        """The next carry from the current one and an embedded input ``x``."""
        s = self.spec
        h = carry[..., -s.hidden :]
        update = gru if s.cell == "gru" else lstm
        return update(self.input_gates(x), self.hidden_gates(h), carry)

    def __call__(self, carry: jax.Array, steps: Steps) -> jax.Array:  # for init
        return self.cell(carry, self.embed(steps))


def output(spec: EncoderSpec, carry: jax.Array) -> jax.Array:
    """The encoder's output ``z`` (the hidden state ``h``) from a carry."""
    return carry[..., -spec.hidden :]


def init_encoder(spec: EncoderSpec, key: jax.Array, obs_dim: int, act_dim: int):
    enc = Encoder(spec)
    one = Steps(jnp.zeros((1, obs_dim)), jnp.zeros((1, act_dim)), jnp.zeros((1,)))
    return enc.init(key, jnp.zeros((1, spec.carry_dim)), one)


def encode(spec: EncoderSpec, params, steps: Steps, next_steps: Steps, mask: jax.Array):
    """Run the encoder over windows ``(B, L, ·)``: returns the outputs ``z_t`` and
    ``z_{t+1}``, both ``(B, L, hidden)``.

    The carry starts at zero and is multiplied by ``mask`` (1 for a step of the window's
    episode, 0 before its start) after each step, so a window that begins in the previous
    episode starts afresh at its episode's first step and no gradient crosses the
    boundary. ``z_{t+1}`` advances each carry ``c_t`` by one step on ``next_steps``
    (``o_{t+1}, a_t, r_t``): inside an episode that is the carry of step t+1, at the last
    step of an episode it is the carry after its final observation.
    """
    enc = Encoder(spec)
    x = enc.apply(params, steps, method=Encoder.embed)  # one batched matmul per layer
    x_next = enc.apply(params, next_steps, method=Encoder.embed)
    b = mask.shape[0]

    def step(carry, inputs):
        x_t, m_t = inputs
        carry = enc.apply(params, carry, x_t, method=Encoder.cell) * m_t[:, None]
        return carry, carry

    carry0 = jnp.zeros((b, spec.carry_dim), x.dtype)
    _, carries = jax.lax.scan(step, carry0, (jnp.swapaxes(x, 0, 1), jnp.swapaxes(mask, 0, 1)))
    carries = jnp.swapaxes(carries, 0, 1)  # (B, L, carry)
    next_carries = enc.apply(params, carries, x_next, method=Encoder.cell)
    return output(spec, carries), output(spec, next_carries)


def encoder_spec(rc: RecurrentConfig) -> EncoderSpec:
    return EncoderSpec(
        rc.rnn,
        rc.rnn_hidden,
        rc.embed_dim,
        rc.embed_dim // 2,
        rc.embed_dim // 2 * rc.rnn_reward_input,
    )


def init_networks(spec: EncoderSpec, key, obs_dim: int, act_dim: int, actor_head, critic_head):
    """``(actor, critic, key)``: each ``{"encoder", "head"}``, the heads made by
    ``actor_head(key, width)`` / ``critic_head(key, width)`` on the encoder's output."""
    ka, kb, kc, kd, key = jax.random.split(key, 5)
    actor = {
        "encoder": init_encoder(spec, ka, obs_dim, act_dim),
        "head": actor_head(kb, spec.hidden),
    }
    critic = {
        "encoder": init_encoder(spec, kc, obs_dim, act_dim),
        "head": critic_head(kd, spec.hidden),
    }
    return actor, critic, key


# --- windows (guidedrl.batches.SequenceBatch): what a recurrent algorithm learns from --


def masked_mean(x: jax.Array, mask: jax.Array) -> jax.Array:
    """Mean of ``x`` over the entries where ``mask`` is 1 (0 if there are none)."""
    return jnp.sum(x * mask) / jnp.maximum(jnp.sum(mask), 1.0)


def window_steps(seq: SequenceBatch) -> tuple[Steps, Steps]:
    """The encoder inputs at ``t`` (``o_t, a_{t-1}, r_{t-1}``) and ``t + 1``."""
    return (
        Steps(seq.obs, seq.prev_action, seq.prev_reward),
        Steps(seq.next_obs, seq.action, seq.reward),
    )


def masked_critic_mse(q: jax.Array, y: jax.Array, mask: jax.Array) -> jax.Array:
    """Sum over the twin critics of the masked mean squared TD error."""
    return jnp.sum(jax.vmap(lambda qi: masked_mean((qi - jax.lax.stop_gradient(y)) ** 2, mask))(q))


def window_critic_step(critic_net, spec, tx, critic, critic_opt, seq: SequenceBatch, y):
    """One Adam step of a recurrent twin critic (``{"encoder", "head"}``) toward ``y`` on
    the valid steps of the windows; returns the critic, its optimiser state, the loss
    and the mean Q."""
    steps, next_steps = window_steps(seq)

    def loss_fn(params):
        zq, _ = encode(spec, params["encoder"], steps, next_steps, seq.mask)
        q = critic_net.apply(params["head"], zq, seq.action)
        return masked_critic_mse(q, y, seq.mask), masked_mean(jnp.mean(q, axis=0), seq.mask)

    (loss, q_mean), g = jax.value_and_grad(loss_fn, has_aux=True)(critic)
    critic, critic_opt = adam_step(tx, critic, critic_opt, g)
    return critic, critic_opt, loss, q_mean


class RecurrentAlgorithm(Algorithm):
    """What a recurrent algorithm does differently in the loop: it learns from windows of
    :attr:`window` consecutive steps (:attr:`window_batch` per gradient step), and its
    deployable policy carries the encoder (:class:`~guidedrl.policy.RecurrentPolicy`)."""

    spec: EncoderSpec
    window: int
    window_batch: int
    act_noise: float = 0.0  # TD3's exploration noise; unused by a Gaussian policy
    needs_state: bool = False  # windows with each step's privileged state (a belief head)

    def sample(self, buffer, rng: np.random.Generator, batch_size: int, count: int):
        """``count`` minibatches of :attr:`window_batch` windows (``batch_size`` unused)."""
        return buffer.sample_windows(
            rng, self.window_batch, self.window, count, with_state=self.needs_state
        )

    def policy(self, params, input: PolicyInput, low, high, meta: dict) -> RecurrentPolicy:
        return RecurrentPolicy(
            self.policy_kind, params, input, low, high, act_noise=self.act_noise, meta=meta,
            spec=self.spec,
        )  # fmt: skip

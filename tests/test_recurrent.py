"""Recurrent SAC: the encoder over a window is the cell stepped one input at a time (in JAX
and in the NumPy policy), no gradient crosses an episode boundary, windows come from the
one-copy buffer, resume is exact, and it solves a memory task that SAC cannot."""

import csv
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from guidedrl.algos.recurrent import Encoder, Steps, encode, init_encoder, output
from guidedrl.history import HistorySpec
from guidedrl.inputs import Source
from guidedrl.policy import EncoderSpec, Policy, PolicyInput, RecurrentActor, RecurrentPolicy
from guidedrl.training.buffer import ReplayBuffer
from guidedrl.training.logger import MACHINE_COLUMNS

OBS, ACT, B, L = 3, 2, 4, 6


def random_steps(rng, shape):
    f = lambda *s: rng.standard_normal(shape + s).astype(np.float32)  # noqa: E731
    return Steps(f(OBS), np.tanh(f(ACT)), f()), Steps(f(OBS), np.tanh(f(ACT)), f())


@pytest.mark.parametrize("cell", ["gru", "lstm"])
def test_window_equals_the_cell_stepped_one_input_at_a_time(cell):
    spec = EncoderSpec(cell, hidden=8, obs_embed=6, act_embed=4, rew_embed=4)
    params = init_encoder(spec, jax.random.key(0), OBS, ACT)
    steps, next_steps = random_steps(np.random.default_rng(0), (B, L))
    z, z_next = encode(spec, params, steps, next_steps, jnp.ones((B, L)))
    enc = Encoder(spec)
    carry = jnp.zeros((B, spec.carry_dim))
    for t in range(L):
        one = Steps(*(x[:, t] for x in steps))
        carry_t = enc.apply(params, carry, one)
        np.testing.assert_allclose(z[:, t], output(spec, carry_t), rtol=1e-5, atol=1e-6)
        after = enc.apply(params, carry_t, Steps(*(x[:, t] for x in next_steps)))
        np.testing.assert_allclose(z_next[:, t], output(spec, after), rtol=1e-5, atol=1e-6)
        carry = carry_t
    # The NumPy policy's cell is the same function.
    policy = RecurrentPolicy(
        "gaussian",
        {"encoder": params, "head": _head_params(spec.hidden)},
        PolicyInput(Source.HISTORY, OBS, ACT),
        -np.ones(ACT),
        np.ones(ACT),
        spec=spec,
    )
    c = np.zeros(spec.carry_dim, np.float32)
    for t in range(L):
        o, pa, pr = (np.asarray(x[0, t]) for x in steps)
        c = policy.step(c, o, pa, float(pr))
        np.testing.assert_allclose(c[-spec.hidden :], z[0, t], rtol=1e-4, atol=1e-5)


def _head_params(width):
    from guidedrl.networks import GaussianActor

    return GaussianActor((8,), ACT).init(jax.random.key(1), jnp.zeros((1, width)))


def test_no_gradient_crosses_an_episode_boundary_inside_a_window():
    spec = EncoderSpec("gru", hidden=8, obs_embed=6, act_embed=4, rew_embed=4)
    params = init_encoder(spec, jax.random.key(0), OBS, ACT)
    steps, next_steps = random_steps(np.random.default_rng(1), (1, L))
    mask = jnp.asarray([[0.0, 0.0, 1.0, 1.0, 1.0, 1.0]])  # steps 0, 1: the previous episode

    def valid_outputs(obs):
        z, z_next = encode(spec, params, steps._replace(obs=obs), next_steps, mask)
        return jnp.sum(z * mask[..., None]) + jnp.sum(z_next * mask[..., None])

    g = np.asarray(jax.grad(valid_outputs)(jnp.asarray(steps.obs)))
    assert np.all(g[0, :2] == 0.0)
    assert np.all(np.abs(g[0, 2:]).sum(-1) > 0)


def test_windows_are_gathered_by_index_and_masked_at_episode_starts():
    buf = ReplayBuffer(50, 1, 1, 1, HistorySpec(1, 1, 0))
    t = 0
    for length in (3, 4):  # episodes of 3 and 4 steps, global steps 0..6
        for k in range(length):
            buf.add([t], [t], [t / 10], t, k == length - 1, [t + 1], [t + 1], k)
            t += 1
    w = buf.windows(np.array([1, 5]), 4)
    np.testing.assert_array_equal(w.mask, [[0, 0, 1, 1], [0, 1, 1, 1]])
    np.testing.assert_array_equal(w.obs[..., 0], [[0, 0, 0, 1], [0, 3, 4, 5]])
    np.testing.assert_array_equal(w.next_obs[..., 0], [[0, 0, 1, 2], [0, 4, 5, 6]])
    # a_{t-1}, r_{t-1}: zero at an episode's first step (step 0 and step 3).
    np.testing.assert_allclose(w.prev_action[..., 0], [[0, 0, 0, 0], [0, 0, 0.3, 0.4]])
    np.testing.assert_array_equal(w.prev_reward, [[0, 0, 0, 0], [0, 0, 3, 4]])
    np.testing.assert_array_equal(w.terminated, [[0, 0, 0, 0], [0, 0, 0, 0]])
    assert buf.windows(np.array([2]), 4).terminated[0, -1] == 1.0
    b = buf.sample_windows(np.random.default_rng(0), 5, 4, num_batches=3)
    assert b.obs.shape == (3, 5, 4, 1) and b.mask.shape == (3, 5, 4)


def rows(run):
    with open(run / "progress.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in MACHINE_COLUMNS} for r in csv.DictReader(f)]


def recurrent_config(small, name, algo="recurrent-sac", **fields):
    from guidedrl.config import RecurrentConfig

    rc = RecurrentConfig(
        rnn="lstm" if algo == "recurrent-td3" else "gru",
        rnn_hidden=16,
        embed_dim=8,
        seq_len=8,
        seq_batch=8,
    )
    base = dict(algo=algo, hidden_sizes=(32,), recurrent=rc)
    return small(name, **{**base, **fields})


@pytest.mark.parametrize("algo", ["recurrent-sac", "recurrent-td3"])
def test_run_deploys_a_numpy_rnn_and_resumes_exactly(tmp_path, small, algo):
    """The saved policy is a RecurrentPolicy that ``guidedrl eval`` runs; a run resumed
    from an earlier checkpoint reproduces the uninterrupted one digit for digit."""
    from guidedrl.cli import main
    from guidedrl.training import resume, train

    cfg = recurrent_config(
        small, "a", algo, steps=900, eval_every=300, buffer_size=500, checkpoint_every=300,
        keep_checkpoints=True,
    )  # fmt: skip
    run = train(cfg)
    policy = Policy.load(run / "policy.safetensors")
    assert isinstance(policy, RecurrentPolicy) and policy.spec.hidden == 16
    assert policy.spec.cell == ("lstm" if algo == "recurrent-td3" else "gru")
    assert isinstance(policy.actor(), RecurrentActor)
    assert main(["eval", str(run), "--episodes", "1"]) == 0
    # Interrupt a copy after its second-newest checkpoint and resume it.
    copy = tmp_path / "b"
    shutil.copytree(run, copy)
    (copy / "policy.safetensors").unlink()
    ckpts = sorted((copy / "checkpoints").glob("step-*"))
    shutil.rmtree(ckpts[-1])
    assert rows(resume(copy)) == rows(run)


@pytest.mark.slow
def test_recurrent_agents_remember_the_cue_and_sac_cannot(small):
    """CueMemory-v0: the cue is seen at step 0, paid for at step 4. A reactive policy earns
    0 in expectation; measured at 3,000 steps: recurrent SAC 0.985, recurrent TD3 1.000,
    SAC (H = 0) -0.04."""
    from guidedrl.config import RecurrentConfig, SACConfig
    from guidedrl.training import train

    common = dict(
        env="guidedrl/CueMemory-v0", steps=3000, start_steps=500, update_after=500,
        eval_every=3000, eval_episodes=20, hidden_sizes=(64, 64), checkpoint_every=0,
    )  # fmt: skip
    rc = RecurrentConfig(rnn_hidden=32, seq_len=8, seq_batch=16)

    def final(cfg):
        return float(rows(train(cfg))[-1]["eval_return_mean"])

    recurrent = final(small("r", algo="recurrent-sac", recurrent=rc, **common))
    recurrent_td3 = final(small("t", algo="recurrent-td3", recurrent=rc, **common))
    reactive = final(small("s", algo="sac", sac=SACConfig(tune_alpha=True), **common))
    assert recurrent > 0.8 and recurrent_td3 > 0.8, (recurrent, recurrent_td3)
    assert reactive < 0.3, reactive

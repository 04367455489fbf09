"""The belief head (``--belief-weight``, guidedrl.algos.belief): its NLL and statistics by
value; learned on a task whose hidden bit the history cannot reveal, its variance there
stays wide while a revealable dimension's narrows and its R² rises; the state reaches
nothing the deployed policy uses except through the head's loss on the trunk (for
recurrent SAC: on the actor's encoder, and never from a window's padding); the policy
file holds no head; a run resumes exactly mid-way; bad settings are one line."""

import csv
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import random_batch, small_rnn

from guidedrl.algos import Batch, Settings
from guidedrl.algos.belief import (
    BeliefHead,
    fresh_stats,
    gaussian_nll,
    normalise,
    r2_per_dim,
    update_stats,
)
from guidedrl.algos.guided_sac import GuidedSAC
from guidedrl.algos.recurrent_sac import RecurrentSAC
from guidedrl.algos.sac import SAC
from guidedrl.batches import SequenceBatch
from guidedrl.config import (
    ConfigError,
    DistillConfig,
    GuidedSACConfig,
    SACConfig,
    TrainConfig,
)
from guidedrl.networks import TwinCritic
from guidedrl.training.logger import MACHINE_COLUMNS

SMALL = Settings(hidden_sizes=(32, 32))


def test_gaussian_nll_by_hand():
    half_log_2pi = 0.5 * math.log(2 * math.pi)
    assert float(gaussian_nll(0.0, 0.0, 0.0)) == pytest.approx(half_log_2pi)
    # N(1, 4) at 3: 0.5 (log 4 + (3 - 1)^2 / 4) + 0.5 log 2 pi
    want = 0.5 * (math.log(4.0) + 1.0) + half_log_2pi
    assert float(gaussian_nll(1.0, math.log(4.0), 3.0)) == pytest.approx(want, rel=1e-6)
    # a wider prediction costs less where the miss is large, more where it is small
    assert float(gaussian_nll(0.0, 2.0, 3.0)) < float(gaussian_nll(0.0, 0.0, 3.0))
    assert float(gaussian_nll(0.0, 2.0, 0.1)) > float(gaussian_nll(0.0, 0.0, 0.1))


def test_running_statistics_are_the_pooled_mean_and_variance():
    rng = np.random.default_rng(0)
    parts = [rng.normal(3.0, 2.0, (n, 3)).astype(np.float32) for n in (5, 17, 40)]
    stats = fresh_stats(3)
    for x in parts:
        stats = update_stats(stats, jnp.asarray(x))
    every = np.concatenate(parts)
    np.testing.assert_allclose(stats["mean"], every.mean(0), rtol=1e-5)
    np.testing.assert_allclose(stats["m2"] / stats["count"], every.var(0), rtol=1e-4)
    z = normalise(stats, jnp.asarray(every))
    np.testing.assert_allclose(np.mean(z, 0), 0.0, atol=1e-5)
    np.testing.assert_allclose(np.std(z, 0), 1.0, rtol=1e-4)


def test_r2_of_a_perfect_and_of_a_mean_prediction():
    y = jnp.asarray([[1.0, 2.0], [3.0, 2.0], [5.0, 2.0]])
    np.testing.assert_allclose(r2_per_dim(y, y), [1.0, 0.0])  # a constant column: 0
    mean = jnp.broadcast_to(jnp.mean(y, 0), y.shape)
    np.testing.assert_allclose(r2_per_dim(mean, y), [0.0, 0.0], atol=1e-6)


def test_weighted_statistics_loss_and_metrics_are_those_of_the_kept_rows():
    """A recurrent window's padding (weight 0) is left out of everything the head
    computes: the statistics, the NLL, R² and the seen split equal those of the valid
    rows alone; weight 1 everywhere is the unweighted computation."""
    from guidedrl.algos.base import split_means
    from guidedrl.algos.belief import Belief

    rng = np.random.default_rng(4)
    x = jnp.asarray(rng.normal(2.0, 3.0, (40, 3)).astype(np.float32))
    w = jnp.asarray((rng.random(40) > 0.3).astype(np.float32))
    kept = x[np.asarray(w) > 0]
    a, b = update_stats(fresh_stats(3), x, w), update_stats(fresh_stats(3), kept)
    for k in ("count", "mean", "m2"):
        np.testing.assert_allclose(a[k], b[k], rtol=1e-5)
    mean = x + jnp.asarray(rng.standard_normal((40, 3)).astype(np.float32))
    np.testing.assert_allclose(r2_per_dim(mean, x, w), r2_per_dim(mean[np.asarray(w) > 0], kept),
                               rtol=1e-5)  # fmt: skip
    values, h = jnp.asarray(rng.standard_normal(40).astype(np.float32)), (x > 2.0) * 1.0
    weighted = split_means(values, h, 1, "nll_seen", w)
    alone = split_means(values[np.asarray(w) > 0], h[np.asarray(w) > 0], 1, "nll_seen")
    for k in alone:
        np.testing.assert_allclose(weighted[k], alone[k], rtol=1e-5)
    belief = Belief(0.5)
    head = belief.init_head(jax.random.key(0), 3, 3)
    term, out = belief.loss(head, x, x, w)  # the target: the features themselves
    alone_term, alone_out = belief.loss(head, kept, kept)
    np.testing.assert_allclose(term, alone_term, rtol=1e-5)
    np.testing.assert_allclose(belief.loss(head, x, x, jnp.ones(40))[0], belief.loss(head, x, x)[0],
                               rtol=1e-6)  # fmt: skip
    belief.split_by("seen", 1)
    m, m_alone = belief.metrics(out, h), belief.metrics(alone_out, h[np.asarray(w) > 0])
    for k in m_alone:
        np.testing.assert_allclose(m[k], m_alone[k], rtol=1e-5, err_msg=k)


def hidden_bit_batch(rng, n=64):
    """History h ~ N(0, 1)^4; state = [h0 + h1 (revealed by h), a coin the history never
    sees]."""
    h = rng.standard_normal((n, 4)).astype(np.float32)
    coin = rng.choice([-1.0, 1.0], n).astype(np.float32)
    state = np.stack([h[:, 0] + h[:, 1], coin], axis=1)
    z = lambda *s: np.zeros((n, *s), np.float32)  # noqa: E731
    return Batch(h, np.tanh(rng.standard_normal((n, 2))).astype(np.float32), z(), h, z(),
                 state, state)  # fmt: skip


def stack(batches):
    return Batch(*(np.stack(parts) for parts in zip(*batches, strict=True)))


def head_logvar(algo, agent, probe):
    """The first head's log-variance on ``probe``, from the trunk it sits on."""
    if algo.belief_on_critic:
        critic = TwinCritic(SMALL.hidden_sizes, features=True)
        _, features = critic.apply(agent.critic, probe.history, probe.action)
        return BeliefHead(2).apply(jax.tree.map(lambda p: p[0], agent.belief), features[0])[1]
    _, _, features = algo.core.actor_net.apply(agent.actor, probe.history, features=True)
    return BeliefHead(2).apply(agent.belief, features)[1]


@pytest.mark.parametrize("trunk", ["actor", "critic"])
def test_the_head_learns_what_the_history_reveals_and_stays_wide_where_it_cannot(trunk):
    algo = SAC(SMALL, SACConfig(belief_weight=1.0, belief_trunk=trunk), act_dim=2)
    agent = algo.init(jax.random.key(0), 4, 2)
    rng = np.random.default_rng(1)
    first = None
    for _ in range(16):  # 16 x 50 gradient steps
        agent, metrics = algo.update(agent, stack([hidden_bit_batch(rng) for _ in range(50)]))
        first = first or {k: float(v) for k, v in metrics.items()}
    last = {k: float(v) for k, v in metrics.items()}
    assert last["belief_r2_0"] > 0.9 > first["belief_r2_0"]  # the sum: learned
    assert abs(last["belief_r2_1"]) < 0.1  # the coin: nothing to learn
    probe = hidden_bit_batch(np.random.default_rng(2), 256)
    var = np.exp(np.asarray(head_logvar(algo, agent, probe))).mean(0)
    assert var[1] > 0.7  # the coin's normalised variance is 1: the head says it cannot tell
    assert var[0] < 0.1  # the sum is told by the history
    assert last["belief_nll"] < first["belief_nll"]


def test_the_state_reaches_the_deployed_actor_only_through_the_head_on_its_trunk():
    """Two batches that differ only in the state: after one gradient step, the actor's
    output layers (mean, log-std) and the critic are the same; the trunk differs, and
    only with the head on."""
    rng = np.random.default_rng(3)
    b = random_batch(rng, 32, 10, 5, 2)
    other = b._replace(state=b.state + 3.0 * rng.standard_normal(b.state.shape).astype(np.float32))
    for weight in (0.0, 1.0):
        algo = SAC(SMALL, SACConfig(belief_weight=weight), act_dim=2)
        agent = algo.init(jax.random.key(0), 10, 5)
        one, _ = algo._gradient_step(agent, b)
        two, _ = algo._gradient_step(agent, other)
        p1, p2 = one.actor["params"], two.actor["params"]
        for layer in ("mean", "log_std"):
            for x, y in zip(jax.tree.leaves(p1[layer]), jax.tree.leaves(p2[layer]), strict=True):
                np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(jax.tree.leaves(one.critic), jax.tree.leaves(two.critic), strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        same_trunk = all(
            np.array_equal(np.asarray(x), np.asarray(y))
            for x, y in zip(
                jax.tree.leaves(p1["hidden_0"]), jax.tree.leaves(p2["hidden_0"]), strict=True
            )  # fmt: skip
        )
        assert same_trunk == (weight == 0.0)


def test_on_the_critic_the_state_reaches_only_its_trunks_and_the_actor_only_through_them():
    """--belief-trunk critic: two batches that differ only in the state give, after one
    gradient step, the same Q output layers and different trunks; the actor's step is the
    published one on the critic it has just stepped (the state reaches it only there)."""
    rng = np.random.default_rng(3)
    b = random_batch(rng, 32, 10, 5, 2)
    other = b._replace(state=b.state + 3.0 * rng.standard_normal(b.state.shape).astype(np.float32))
    algo = SAC(SMALL, SACConfig(belief_weight=1.0, belief_trunk="critic"), act_dim=2)
    agent = algo.init(jax.random.key(0), 10, 5)
    assert jax.tree.leaves(agent.belief)[0].shape[0] == 2  # one head per twin critic
    one, _ = algo._gradient_step(agent, b)
    two, _ = algo._gradient_step(agent, other)
    q1, q2 = one.critic["params"]["q"], two.critic["params"]["q"]
    for x, y in zip(jax.tree.leaves(q1["out"]), jax.tree.leaves(q2["out"]), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert not np.array_equal(q1["hidden_1"]["kernel"], q2["hidden_1"]["kernel"])
    # the actor's step is the published one on the critic just stepped: the state
    # reaches it through that critic alone
    from guidedrl.algos.base import adam_step

    core, k_actor = algo.core, jax.random.split(agent.key, 3)[2]
    x = algo.actor_input.select(b)
    alpha = jnp.exp(agent.log_alpha)
    grad_fn = jax.value_and_grad(core.actor_objective, has_aux=True)
    _, grads = grad_fn(agent.actor, one.critic, alpha, x, x, k_actor)
    actor, _ = adam_step(core.actor_tx, agent.actor, agent.actor_opt, grads)
    for x, y in zip(jax.tree.leaves(actor), jax.tree.leaves(one.actor), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # and the deployed actor's published parameters never carry a head
    assert "belief" not in one.actor["params"]


def test_guided_sac_carries_the_head_on_its_control_actor_beside_tgrl():
    algo = GuidedSAC(SMALL, SACConfig(belief_weight=0.5), GuidedSACConfig(tgrl=True), 2)
    agent = algo.init(jax.random.key(0), 6, 4)
    assert algo.trained == ("control", "guide", "ref", "belief")
    assert agent.belief is not None and agent.belief_stats["mean"].shape == (4,)
    # the head's own key: the published networks start where they started
    plain = GuidedSAC(SMALL, SACConfig(), GuidedSACConfig(tgrl=True), 2).init(
        jax.random.key(0), 6, 4
    )
    for name in ("control", "guide", "ref", "critic"):
        for x, y in zip(jax.tree.leaves(getattr(plain, name)),
                        jax.tree.leaves(getattr(agent, name)), strict=True):  # fmt: skip
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    rng = np.random.default_rng(0)
    new, metrics = algo.update(agent, random_batch(rng, 16, 6, 4, 2, lead=(3,)))
    assert {"belief_nll", "belief_r2", "belief_r2_3", "ref_actor_loss", "beta"} <= set(metrics)
    assert float(new.belief_stats["count"]) == 48.0
    assert algo.actor_names == ("control", "guide", "ref")  # the head does not act


SMALL_RNN = small_rnn(seq_len=6)


def hidden_bit_windows(rng, b=8, length=6, padded=0):
    """Windows of ``length`` steps: observations o ~ N(0, 1)^3; state = [o0 + o1 of the
    step (revealed by it), a coin per step that no observation shows]; the first
    ``padded`` steps of each window belong to an earlier episode (mask 0, zeroed)."""
    obs = rng.standard_normal((b, length, 3)).astype(np.float32)
    coin = rng.choice([-1.0, 1.0], (b, length)).astype(np.float32)
    state = np.stack([obs[..., 0] + obs[..., 1], coin], axis=-1)
    mask = np.ones((b, length), np.float32)
    mask[:, :padded] = 0.0
    act = np.tanh(rng.standard_normal((b, length, 2))).astype(np.float32)
    z = lambda *s: np.zeros((b, length, *s), np.float32)  # noqa: E731
    m = mask[..., None]
    return SequenceBatch(obs * m, z(2), z(), act * m, z(), obs * m, z(), mask, state * m)


def test_recurrent_sac_learns_the_state_from_its_encoder_and_stays_wide_on_the_coin():
    algo = RecurrentSAC(SMALL, SACConfig(belief_weight=1.0), SMALL_RNN, act_dim=2)
    assert algo.needs_state  # its windows carry the state
    agent = algo.init(jax.random.key(0), 3, 2)
    rng = np.random.default_rng(1)
    first = None
    for _ in range(12):  # 12 x 50 gradient steps
        windows = [hidden_bit_windows(rng, padded=2) for _ in range(50)]
        stacked = SequenceBatch(*map(np.stack, zip(*windows, strict=True)))
        agent, metrics = algo.update(agent, stacked)
        first = first or {k: float(v) for k, v in metrics.items()}
    last = {k: float(v) for k, v in metrics.items()}
    assert last["belief_r2_0"] > 0.8 > first["belief_r2_0"]  # the sum: learned
    assert abs(last["belief_r2_1"]) < 0.1  # the coin: nothing to learn
    assert last["belief_nll"] < first["belief_nll"]
    # the statistics count the valid steps only: 12 x 50 steps x 8 windows x 4 valid steps
    assert float(agent.belief_stats["count"]) == 12 * 50 * 8 * 4
    probe = hidden_bit_windows(np.random.default_rng(2), b=64)
    from guidedrl.algos.recurrent import encode, window_steps

    z, _ = encode(algo.spec, agent.actor["encoder"], *window_steps(probe), probe.mask)
    _, logvar = BeliefHead(2).apply(agent.belief, z.reshape(-1, z.shape[-1]))
    var = np.exp(np.asarray(logvar)).mean(0)
    assert var[1] > 0.7 and var[0] < 0.2  # wide on the coin, narrow on the sum


def test_the_state_reaches_recurrent_sac_only_through_the_head_on_its_encoder():
    """Two window batches that differ only in the state: after one gradient step the
    actor's MLP head and the critic are the same; the actor's encoder differs, and only
    with the head on. A state that differs only at a window's padding changes nothing."""
    rng = np.random.default_rng(3)
    b = hidden_bit_windows(rng, padded=2)
    other = b._replace(state=b.state + 3.0 * rng.standard_normal(b.state.shape).astype(np.float32))
    padding = b._replace(state=np.where(b.mask[..., None] > 0, b.state, 7.0).astype(np.float32))

    def same(t, u) -> bool:
        pairs = zip(jax.tree.leaves(t), jax.tree.leaves(u), strict=True)
        return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in pairs)

    for weight in (0.0, 1.0):
        algo = RecurrentSAC(SMALL, SACConfig(belief_weight=weight), SMALL_RNN, act_dim=2)
        agent = algo.init(jax.random.key(0), 3, 2)
        step = jax.jit(algo._gradient_step)
        one, _ = step(agent, b)
        two, _ = step(agent, other)
        assert same(one.actor["head"], two.actor["head"]) and same(one.critic, two.critic)
        assert same(one.actor["encoder"], two.actor["encoder"]) == (weight == 0.0)
        if weight:
            three, m3 = step(agent, padding)  # the padding is no target, nor a metric
            fields = ("actor", "critic", "belief", "belief_stats")
            assert same([getattr(one, f) for f in fields], [getattr(three, f) for f in fields])
            m1 = step(agent, b)[1]
            assert {k for k in m1 if not np.array_equal(m1[k], m3[k], equal_nan=True)} == set()


def rows(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in MACHINE_COLUMNS} for r in csv.DictReader(f)]


@pytest.mark.parametrize(
    "algo,env,extra",
    [
        ("sac", "guidedrl/POMDP-Hopper-v4", {"history": 4}),
        ("guided-sac", "guidedrl/PedestrianCrossing-PO-v2", {"guided": GuidedSACConfig(tgrl=True)}),
        ("recurrent-sac", "guidedrl/POMDP-Hopper-v4", {"recurrent": SMALL_RNN}),
        ("sac", "guidedrl/PedestrianCrossing-PO-v2", {"history": 4, "trunk": "critic"}),
    ],
)
def test_a_run_with_the_head_resumes_exactly_mid_way(small, tmp_path, algo, env, extra):
    from conftest import resumed_from_first_checkpoint

    from guidedrl.training import train

    sac = SACConfig(belief_weight=1.0, tune_alpha=True, belief_trunk=extra.pop("trunk", "actor"))
    cfg = small("whole", algo=algo, env=env, steps=800, eval_every=400, checkpoint_every=300,
                keep_checkpoints=True, sac=sac, **extra)  # fmt: skip
    whole = train(cfg)
    assert "belief_nll" in rows(whole / "progress.csv")[-1]
    cut = resumed_from_first_checkpoint(whole, tmp_path / "cut")
    assert rows(cut / "progress.csv") == rows(whole / "progress.csv")
    from safetensors import safe_open

    with safe_open(str(whole / "policy.safetensors"), "numpy") as f:
        assert not [k for k in f.keys() if "belief" in k]  # noqa: SIM118


@pytest.mark.parametrize(
    "algo,extra",
    [("asym-sac", {}), ("guided-sac", {"guided": GuidedSACConfig(tgrl=True)})],
)
def test_on_the_fully_observable_task_the_hidden_side_is_empty_not_a_divergence(small, algo, extra):
    """On PedestrianCrossing-v2 the sensor always sees the pedestrian (``seen`` is 1), so
    every batch's NLL where ``seen`` is 0 is NaN: a sparse metric whose column stays
    empty, not a NaN loss that stops the run (issue 44's FO result runs stopped at their
    first update on it)."""
    from guidedrl.training import train

    sac = SACConfig(belief_weight=1.0, tune_alpha=True)
    run = train(small("fo", algo=algo, env="guidedrl/PedestrianCrossing-v2", steps=400,
                      eval_every=400, sac=sac, **extra))  # fmt: skip
    last = rows(run / "progress.csv")[-1]
    assert last["belief_nll_seen0"] == "" and math.isfinite(float(last["belief_nll_seen1"]))
    assert (run / "policy.safetensors").exists()


def test_bad_belief_settings_are_one_line():
    with pytest.raises(ConfigError, match=r"--belief-weight must be >= 0, got -1"):
        SACConfig(belief_weight=-1)
    with pytest.raises(ConfigError, match="needs --policy-input history"):
        TrainConfig(policy_input="state", sac=SACConfig(belief_weight=1.0))
    # an algorithm without a sac section (TD3) would ignore it: refused by the API as
    # by the CLI and study files, naming the algorithms that read it
    for algo in ("td3", "recurrent-td3"):
        with pytest.raises(ConfigError, match=rf"--belief-weight applies to .*not --algo {algo}"):
            TrainConfig(algo=algo, sac=SACConfig(belief_weight=1.0))
    assert TrainConfig(algo="td3").sac.belief_weight == 0  # a default section is no flag
    # distilled-sac reads the sac section for its fine-tune but has no head to train
    with pytest.raises(ConfigError, match="distilled-sac's student carries no belief head"):
        TrainConfig(
            algo="distilled-sac",
            distill=DistillConfig(teacher="t"),
            sac=SACConfig(belief_weight=1.0),
        )
    with pytest.raises(ConfigError, match="--belief-trunk critic places a belief head: it needs"):
        SACConfig(belief_trunk="critic")
    with pytest.raises(ConfigError, match=r"--belief-trunk must be one of .*got 'trunk'"):
        SACConfig(belief_weight=1.0, belief_trunk="trunk")
    for algo in ("asym-sac", "guided-sac", "recurrent-sac"):  # the state, or an encoder
        with pytest.raises(ConfigError, match=rf"history alone \(--algo sac\), not --algo {algo}"):
            TrainConfig(algo=algo, sac=SACConfig(belief_weight=1.0, belief_trunk="critic"))

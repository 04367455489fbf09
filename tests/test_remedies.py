"""The imitation-gap remedies of guided SAC (issue 26), specified by value.

Each loss on small hand-computed arrays; ADVISOR's weight learned against a guide whose
action depends on a bit the history does not hold; COSIL's beta moving toward its target
from both sides; GPO's trust region only where the log-ratio leaves its interval; the
decaying guide share; TGRL's multiplier step, its reference actor's episodes and its
reward-only loss; the privileged state never reaching the control actor, the auxiliary
imitator or the reference; flags and their errors; diagnostics in progress.csv; exact
resume.
"""

import csv
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from conftest import random_batch

from guidedrl.algos import Settings
from guidedrl.algos.guided_sac import GuidedSAC
from guidedrl.algos.imitation import (
    advisor_weight,
    gaussian_kl_mean,
    gaussian_log_ratio,
    imitation_weight_loss,
    kl_imitation,
    kl_per_sample,
    mse_imitation,
    mse_per_sample,
    tgrl_weight_update,
    trust_region_loss,
)
from guidedrl.config import ConfigError, GuidedSACConfig, SACConfig, TrainConfig
from guidedrl.inputs import Source
from guidedrl.training.schedule import CONTROL, GUIDE, REFERENCE, Schedule, WithReference

OBS, STATE, ACT = 6, 4, 2
SMALL = Settings(hidden_sizes=(32, 32))


def algo_for(sac=SACConfig(), **guided) -> GuidedSAC:  # noqa: B008
    return GuidedSAC(SMALL, sac, GuidedSACConfig(**guided), ACT)


def batch(seed, lead=(5,), n=16):
    return random_batch(np.random.default_rng(seed), n, OBS, STATE, ACT, lead)


# --- the losses, by value -----------------------------------------------------------------


def test_advisor_weight_by_hand():
    """w = exp(-kappa mean_d (tanh mu_aux - tanh mu_g)^2), cut to 0 below the floor."""
    mean_aux = jnp.array([[0.0, 0.0], [0.0, 0.0]])
    mean_g = jnp.array([[math.atanh(0.5), 0.0], [0.0, 0.0]])
    w = np.asarray(advisor_weight(mean_aux, mean_g, kappa=20.0))
    np.testing.assert_allclose(w, [math.exp(-20 * 0.125), 1.0], rtol=1e-6)
    cut = np.asarray(advisor_weight(mean_aux, mean_g, kappa=20.0, floor=0.1))
    np.testing.assert_array_equal(cut, [0.0, 1.0])  # exp(-2.5) = 0.082 < 0.1


def test_per_sample_divergences_average_to_the_published_ones():
    rng = np.random.default_rng(0)
    m_f, s_f, m_g, s_g = (jnp.asarray(rng.standard_normal((7, 3)) * 0.5) for _ in range(4))
    np.testing.assert_allclose(
        np.mean(mse_per_sample(m_f, s_f, m_g, s_g)), mse_imitation(m_f, s_f, m_g, s_g), rtol=1e-6
    )
    np.testing.assert_allclose(
        np.mean(kl_per_sample(m_f, s_f, m_g, s_g)), kl_imitation(m_f, s_f, m_g, s_g), rtol=1e-6
    )


def test_gaussian_kl_and_log_ratio_by_hand():
    zero, one = jnp.zeros((1, 2)), jnp.ones((1, 2))
    # KL(N(0, 1) || N(1, 1)) = 1/2 in each dimension; the mean over dimensions is 1/2.
    np.testing.assert_allclose(gaussian_kl_mean(zero, zero, one, zero), [0.5], rtol=1e-6)
    # KL(N(0, 1) || N(0, e^2)) = 1 + 1 / (2 e^2) - 1/2
    np.testing.assert_allclose(
        gaussian_kl_mean(zero, zero, zero, one), [0.5 + 0.5 * math.exp(-2)], rtol=1e-6
    )
    # log N(u; 0, 1) - log N(u; 1, 1) at u = (1, 1): sum over dims of (-1/2 + 0) = -1
    np.testing.assert_allclose(gaussian_log_ratio(one, zero, zero, one, zero), [-1.0], rtol=1e-6)


def test_trust_region_acts_only_outside_the_interval():
    """Equal policies: log-ratio 0, inside, no loss. A guide far from the control actor:
    outside, the loss is the KL itself; only the guide's side carries a gradient."""
    m_g, s_g = jnp.array([[0.3, -0.2], [2.0, 2.0]]), jnp.zeros((2, 2))
    m_f = jnp.array([[0.3, -0.2], [0.0, 0.0]])
    u = m_g  # the guide's sample at its mean
    loss, outside = trust_region_loss(u, m_g, s_g, m_f, s_g, eps=0.2)
    kl_far = float(gaussian_kl_mean(m_g[1:], s_g[1:], m_f[1:], s_g[1:])[0])  # = 2.0
    np.testing.assert_allclose(float(outside), 0.5)
    np.testing.assert_allclose(float(loss), kl_far / 2, rtol=1e-6)
    g_f = jax.grad(lambda mf: trust_region_loss(u, m_g, s_g, mf, s_g, 0.2)[0])(m_f)
    assert float(jnp.abs(g_f).max()) == 0.0
    g_g = jax.grad(lambda mg: trust_region_loss(u, mg, s_g, m_f, s_g, 0.2)[0])(m_g)
    np.testing.assert_array_equal(np.asarray(g_g[0]), [0.0, 0.0])  # inside: no pull
    # d/dm of the batch mean (over 2) of the mean over 2 dims of (m - 0)^2 / 2, at m = 2
    np.testing.assert_allclose(np.asarray(g_g[1]), [0.5, 0.5], rtol=1e-6)


def test_imitation_weight_loss_raises_beta_above_its_target_and_lowers_it_below():
    grad = jax.grad(imitation_weight_loss)
    assert float(grad(jnp.zeros(()), 0.3, 0.1)) < 0  # descent raises log beta
    assert float(grad(jnp.zeros(()), 0.05, 0.1)) > 0
    np.testing.assert_allclose(float(imitation_weight_loss(2.0, 0.3, 0.1)), -0.4, rtol=1e-6)


@pytest.mark.parametrize("target,direction", [(1e-6, 1), (10.0, -1)])
def test_tuned_beta_moves_toward_its_target(target, direction):
    """--imitation-target: beta rises while the batch divergence is above the target (a
    target no divergence reaches) and falls while it is below (one every divergence is
    under), from --imitation-weight."""
    algo = algo_for(imitation_target=target, imitation_weight=1.0, imitation_weight_lr=0.01)
    st = algo.init(jax.random.key(0), OBS, STATE)
    assert float(jnp.exp(st.log_beta)) == pytest.approx(1.0)
    st, m = algo.update(st, batch(3, lead=(20,)))
    beta = float(jnp.exp(st.log_beta))
    assert np.sign(beta - 1.0) == direction, beta
    assert m["beta"] == pytest.approx(np.mean(np.exp(0.0 + direction * 0.01 * np.arange(20))), 0.1)


def test_tuned_beta_stops_at_its_cap_when_the_target_is_out_of_reach():
    """A target below every divergence (the imitation gap makes it infeasible) would grow
    beta without bound until it overflowed (the driving pilot's cosil arm: inf after
    109,900 steps); it stops at --imitation-weight-max, and a resumed value never
    exceeds it."""
    algo = algo_for(
        imitation_target=1e-6, imitation_weight=1.0, imitation_weight_lr=0.5,
        imitation_weight_max=2.0,
    )  # fmt: skip
    st = algo.init(jax.random.key(0), OBS, STATE)
    st, m = algo.update(st, batch(3, lead=(20,)))
    assert float(jnp.exp(st.log_beta)) == pytest.approx(2.0, rel=1e-6)
    assert np.isfinite(m["beta"]) and m["beta"] <= 2.0 + 1e-5
    with pytest.raises(ConfigError, match="exceeds --imitation-weight-max 2.0"):
        GuidedSACConfig(imitation_target=0.1, imitation_weight=3.0, imitation_weight_max=2.0)


def test_tgrl_weight_moves_up_when_the_control_actor_wins_and_down_to_zero_otherwise():
    assert tgrl_weight_update(1.0, 10.0, 9.0, 0.1) == pytest.approx(1.1)
    assert tgrl_weight_update(1.0, 9.0, 10.0, 0.1) == pytest.approx(0.9)
    assert tgrl_weight_update(1.0, 9.0, 9.0, 0.1) == pytest.approx(0.9)  # a tie: not better
    assert tgrl_weight_update(0.05, 0.0, 1.0, 0.1) == 0.0


def test_tgrl_weight_waits_for_the_first_gradient_step():
    """Before any update both actors are their initial weights: an evaluation then moves
    no beta; after one, it moves by --tgrl-weight-step per 1,000 steps."""
    algo = algo_for(tgrl=True, tgrl_weight_step=0.1)
    st = algo.init(jax.random.key(0), OBS, STATE)
    row = {"eval_return_mean": 2.0, "eval_ref_return_mean": 1.0}
    assert float(algo.after_evaluation(st, row, 1000).tgrl_beta) == pytest.approx(1.0)
    moved = algo.after_evaluation(st.replace(step=st.step + 1), row, 2000)
    assert float(moved.tgrl_beta) == pytest.approx(1.2)
    assert float(algo_for().after_evaluation(st, row, 1000).tgrl_beta) == 1.0  # no TGRL


def test_tgrl_reference_learns_by_reward_alone_and_leaves_the_other_actors_as_they_were():
    """The reference's gradient is that of its own SAC loss at the control actor's
    temperature; the control actor's and the guide's are those of the published update
    at the same beta (the reference adds a third block to the critic's batch only)."""
    b = batch(6, lead=())
    algo = algo_for(tgrl=True)
    st = algo.init(jax.random.key(0), OBS, STATE)
    # Two temperatures apart, and a beta away from --imitation-weight: a mix-up shows.
    st = st.replace(log_alpha=jnp.log(jnp.array([0.1, 0.5])), tgrl_beta=jnp.float32(0.3))
    published = algo_for(imitation_weight=0.3)
    core = algo.core
    h, cx = Source.HISTORY.select(b), core.critic_input.select(b)
    alpha = jnp.exp(st.log_alpha)

    def ref_only(ref):
        a, logp, _, _ = core.sample_with_stats(ref, h, jax.random.fold_in(jax.random.key(1), 1))
        q = core.critic_net.apply(st.critic, cx, a)
        return jnp.mean(alpha[0] * logp - jnp.min(q, axis=0))

    g_all = jax.grad(lambda actors: objective_parts(algo, st, b, actors=actors)[0])(
        (st.control, st.guide, st.ref)
    )
    g_pub = jax.grad(lambda actors: objective_parts(published, st, b, actors=actors)[0])(
        (st.control, st.guide)
    )
    for got, want in ((g_all[2], jax.grad(ref_only)(st.ref)), (g_all[:2], g_pub)):
        for x, y in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=2e-4, atol=1e-6)
    stats = objective_parts(algo, st, b)[1][5]
    np.testing.assert_allclose(stats["ref_actor_loss"], ref_only(st.ref), rtol=1e-5)
    assert float(stats["beta"]) == pytest.approx(0.3)  # the agent's, not the flag's
    assert float(algo.init(jax.random.key(0), OBS, STATE).tgrl_beta) == 1.0  # where it starts


def test_a_gradient_step_moves_the_reference_by_its_own_gradient_beside_advisors_imitator():
    """With ADVISOR's imitator and TGRL's reference both on, the reference after one
    gradient step is one Adam step on its own SAC loss (at the new critic), not on the
    imitator's gradient."""
    algo = algo_for(tgrl=True, imitation_weighting="advisor")
    st = algo.init(jax.random.key(0), OBS, STATE)
    b = batch(7, lead=())
    new, _ = algo._gradient_step(st, b)
    core = algo.core
    key, k_target, k_f, k_g = jax.random.split(st.key, 4)
    y = algo.critic_target(st, b, k_target)
    critic = core.critic_step(st.critic, st.critic_opt, b, y)[0]
    h, hs = Source.HISTORY.select(b), Source.HISTORY_STATE.select(b)
    cx = core.critic_input.select(b)
    actors = (st.control, st.guide, st.aux, st.ref)
    alpha = jnp.exp(st.log_alpha)
    grads = jax.grad(lambda a: algo.actors_objective(a, critic, alpha, st.tgrl_beta, h, hs, cx,
                                                      k_f, k_g)[0])(actors)  # fmt: skip
    for k, (params, opt) in {3: (st.ref, st.ref_opt), 2: (st.aux, st.aux_opt)}.items():
        want = optax.apply_updates(params, core.actor_tx.update(grads[k], opt, params)[0])
        got = new.ref if k == 3 else new.aux
        for x, y_ in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y_), rtol=1e-5, atol=1e-7)
    assert not all(
        np.allclose(np.asarray(x), np.asarray(y_))
        for x, y_ in zip(jax.tree.leaves(grads[2]), jax.tree.leaves(grads[3]), strict=True)
    )


def test_the_reference_drives_every_other_episode_whole():
    """Odd episodes are the reference's; the even ones keep the base schedule, under
    alternate-episode as guided episodes of their own count."""
    step = WithReference(Schedule("alternate-step", None, np.random.default_rng(0)))
    assert [step.actor(1, k) for k in range(5)] == [REFERENCE] * 5
    assert [step.actor(2, k) for k in range(4)] == [GUIDE, CONTROL, GUIDE, CONTROL]
    ep = WithReference(Schedule("alternate-episode", None, np.random.default_rng(0)))
    assert [ep.actor(e, 0) for e in range(6)] == [GUIDE, REFERENCE, CONTROL, REFERENCE,
                                                   GUIDE, REFERENCE]  # fmt: skip


def objective_parts(algo, st, b, control=None, actors=None):
    h, hs = Source.HISTORY.select(b), Source.HISTORY_STATE.select(b)
    cx = algo.core.critic_input.select(b)
    if actors is None:
        actors = (control or st.control, st.guide) + ((st.aux,) if algo.advisor else ())
        actors += (st.ref,) if algo.tgrl else ()
    beta = jnp.exp(st.log_beta) if algo.tuned_beta else st.tgrl_beta
    alpha = jnp.exp(st.log_alpha)
    k_f, k_g = jax.random.key(1), jax.random.key(2)
    return algo.actors_objective(actors, st.critic, alpha, beta, h, hs, cx, k_f, k_g)


def test_advisor_weights_imitation_per_sample_and_rl_by_its_complement():
    """kappa -> 0 gives w = 1 (the published imitation term; with --advisor-rl complement
    no SAC term is left); a huge kappa gives w = 0 (no imitation; SAC whole)."""
    b = batch(4, lead=())
    for kappa, w in ((1e-9, 1.0), (1e9, 0.0)):
        for rl in ("whole", "complement"):
            algo = algo_for(imitation_weighting="advisor", advisor_kappa=kappa, advisor_rl=rl)
            st = algo.init(jax.random.key(0), OBS, STATE)
            total, (logp_f, logp_g, control_loss, imitation, guide_loss, stats) = objective_parts(
                algo, st, b
            )
            np.testing.assert_allclose(np.asarray(stats["w"]), w, atol=1e-6)
            published = algo_for()
            p_total, (_, _, p_control, p_imitation, p_guide, _) = objective_parts(
                published, st.replace(aux=None, aux_opt=None), b
            )
            np.testing.assert_allclose(imitation, p_imitation, rtol=1e-5)
            np.testing.assert_allclose(guide_loss, p_guide, rtol=1e-6)
            if rl == "complement" and w == 1.0:
                assert abs(float(control_loss)) < 1e-6
            else:
                np.testing.assert_allclose(control_loss, p_control, rtol=1e-5)
            aux = stats["aux_imitation_loss"]
            np.testing.assert_allclose(
                total, guide_loss + control_loss + w * imitation + aux, rtol=1e-5
            )


def test_the_advisor_weight_learns_where_imitation_is_impossible():
    """An auxiliary imitator of the history, trained a few hundred steps against a guide
    whose action where h[0] > 0 is the sign of a bit it cannot see (and elsewhere a
    function of h): the weight ends low exactly where the bit decides, high elsewhere."""
    rng = np.random.default_rng(0)
    n = 512
    h = jnp.asarray(rng.standard_normal((n, OBS)), jnp.float32)
    bit = rng.integers(0, 2, n)
    decides = np.asarray(h[:, 0]) > 0
    a_guide = np.where(decides, 0.8 * (2 * bit - 1), 0.6 * np.tanh(np.asarray(h[:, 1])))
    mean_g = jnp.asarray(np.arctanh(np.stack([a_guide, -0.5 * a_guide], -1)), jnp.float32)
    algo = algo_for(imitation_weighting="advisor")
    net, tx = algo.core.actor_net, optax.adam(1e-3)
    aux = algo.core.init_actor(jax.random.key(0), OBS)
    opt = tx.init(aux)

    @jax.jit
    def step(aux, opt, idx):
        def loss(p):
            mean, log_std = net.apply(p, h[idx])
            return mse_imitation(mean, log_std, mean_g[idx], None)

        g = jax.grad(loss)(aux)
        updates, opt = tx.update(g, opt, aux)
        return optax.apply_updates(aux, updates), opt

    for _ in range(600):
        aux, opt = step(aux, opt, rng.integers(0, n, 128))
    w = np.asarray(advisor_weight(net.apply(aux, h)[0], mean_g, kappa=20.0))
    assert w[decides].mean() < 0.2 and np.median(w[decides]) < 0.02, w[decides].mean()
    assert w[~decides].mean() > 0.8, w[~decides].mean()


# --- the privileged-state barrier ------------------------------------------------------


def test_the_state_reaches_neither_the_control_actor_nor_the_auxiliary_imitator():
    """With every remedy on, the gradient of the control actor's, the auxiliary
    imitator's and TGRL's reference's outputs with respect to the state is exactly zero:
    they read h alone."""
    algo = algo_for(imitation_weighting="advisor", imitation_target=0.1, guide_trust_region=0.2)
    st = algo.init(jax.random.key(0), OBS, STATE)
    b = batch(5, lead=())
    net = algo.core.actor_net
    ref = algo_for(tgrl=True).init(jax.random.key(0), OBS, STATE).ref
    for params in (st.control, st.aux, ref):
        g = jax.grad(
            lambda s, p=params: net.apply(p, Source.HISTORY.select(b._replace(state=s)))[0].sum()
        )(jnp.asarray(b.state))
        assert float(jnp.abs(g).max()) == 0.0
    # The guide's trust term pulls the guide only: the control actor's gradient of the
    # whole objective is the same with and without it.
    plain = algo_for(imitation_weighting="advisor", imitation_target=0.1)
    g_trust = jax.grad(lambda c: objective_parts(algo, st, b, c)[0])(st.control)
    g_plain = jax.grad(lambda c: objective_parts(plain, st, b, c)[0])(st.control)
    for a, p in zip(jax.tree.leaves(g_trust), jax.tree.leaves(g_plain), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(p))


# --- the schedule ------------------------------------------------------------------------


def test_the_guide_share_decays_linearly_to_its_floor():
    s = Schedule(
        "guide-prob", 0.5, np.random.default_rng(0), final=0.1, decay=0.5, steps=1000,
        episodes=None,
    )  # fmt: skip
    assert s.prob(0, 0) == 0.5
    assert s.prob(250, 3) == pytest.approx(0.3)
    assert s.prob(500, 7) == pytest.approx(0.1) and s.prob(1000, 9) == pytest.approx(0.1)
    # An episode budget that ends the run sooner sets the pace.
    e = Schedule("guide-prob", 0.5, np.random.default_rng(0), final=0.1, decay=0.5, steps=10**6,
                 episodes=100)  # fmt: skip
    assert e.prob(10, 25) == pytest.approx(0.3)
    early = [s.actor(0, k, k) for k in range(200)]
    late = [s.actor(0, k, 600 + k) for k in range(2000)]
    assert 0.35 < np.mean(np.equal(early, GUIDE)) < 0.6
    assert 0.07 < np.mean(np.equal(late, GUIDE)) < 0.13


# --- flags, defaults and errors ----------------------------------------------------------


def test_every_remedy_defaults_to_the_published_update():
    g = GuidedSACConfig()
    assert (g.imitation_weighting, g.imitation_target, g.guide_trust_region) == ("none", None, None)
    assert (g.tgrl, g.tgrl_weight_step) == (False, None)
    assert g.guide_prob_final is None and g.guide_prob_decay is None
    algo = algo_for()
    assert algo.metric_names == GuidedSAC.base_metrics
    st = algo.init(jax.random.key(0), OBS, STATE)
    assert st.aux is None and st.log_beta is None and st.ref is None and st.tgrl_beta is None
    assert algo.actor_names == ("control", "guide")
    assert (
        TrainConfig(algo="guided-sac").fingerprint()
        == TrainConfig(algo="guided-sac", guided=GuidedSACConfig(advisor_kappa=20.0)).fingerprint()
    )
    assert GuidedSACConfig(schedule="guide-prob", guide_prob_final=0.1).guide_prob_decay == 0.5


@pytest.mark.parametrize(
    "fields,message",
    [
        ({"imitation": "none", "imitation_weighting": "advisor"}, "--imitation-weighting advisor"),
        ({"imitation": "none", "imitation_target": 0.1}, "--imitation-target 0.1"),
        ({"imitation_target": -0.1}, "--imitation-target must be a positive number"),
        ({"imitation_target": 0.1, "imitation_normalize": True}, "choose one"),
        ({"imitation_target": 0.1, "imitation_weight": 0.0}, "--imitation-weight"),
        ({"advisor_kappa": -1.0}, "--advisor-kappa must be a positive number, got -1.0"),
        ({"advisor_floor": 1.5}, "--advisor-floor must be in [0, 1], got 1.5"),
        ({"advisor_rl": "half"}, "--advisor-rl must be one of whole, complement"),
        ({"guide_trust_region": 1.0}, "--guide-trust-region must be in (0, 1), got 1.0"),
        ({"guide_trust_weight": 0.0}, "--guide-trust-weight must be a positive number"),
        ({"guide_prob_final": 0.1}, "--guide-prob-final 0.1 needs --schedule guide-prob"),
        ({"schedule": "guide-prob", "guide_prob_decay": 0.5}, "needs --guide-prob-final"),
        ({"schedule": "guide-prob", "guide_prob_final": 1.2}, "--guide-prob-final must be in"),
        (
            {"schedule": "guide-prob", "guide_prob_final": 0.1, "guide_prob_decay": 0.0},
            "--guide-prob-decay must be in (0, 1], got 0.0",
        ),
        ({"tgrl": True, "imitation": "none"}, "--tgrl weights an imitation term"),
        ({"tgrl": True, "imitation_target": 0.1}, "both tune beta: choose one"),
        ({"tgrl": True, "imitation_normalize": True}, "--imitation-normalize scales it"),
        ({"tgrl": True, "tgrl_weight_step": -0.01}, "--tgrl-weight-step must be a positive"),
        ({"tgrl_weight_step": 0.01}, "--tgrl-weight-step 0.01 needs --tgrl"),
    ],
)
def test_bad_remedy_flags_are_one_line_errors(fields, message):
    with pytest.raises(ConfigError) as e:
        GuidedSACConfig(**fields)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_a_bad_remedy_flag_exits_2_naming_it(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "guidedrl", "train", "--algo", "guided-sac", "--env",
         "guidedrl/POMDP-Hopper-v4", "--guide-trust-region", "1.5", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2
    assert "--guide-trust-region must be in (0, 1), got 1.5" in r.stderr


# --- a run with every remedy on ----------------------------------------------------------


def test_diagnostics_are_logged_and_split_by_what_the_driving_car_sees(small):
    """On the driving task, ADVISOR's mean weight is logged where the pedestrian is seen
    and where it is not, beside beta and the trust region's share; the control actor is
    what deploys."""
    from guidedrl.training import train

    cfg = small(
        "d",
        algo="guided-sac",
        env="guidedrl/PedestrianCrossing-PO-v2",
        steps=900,
        start_steps=300,
        update_after=300,
        eval_every=900,
        guided=GuidedSACConfig(
            imitation_weighting="advisor", imitation_target=0.1, guide_trust_region=0.2
        ),
    )
    run = train(cfg)
    last = list(csv.DictReader(open(run / "progress.csv")))[-1]
    for col in ("beta", "imitation_weight", "aux_imitation_loss", "imitation_weight_seen0",
                "guide_trust_loss", "guide_trust_fraction"):  # fmt: skip
        assert last[col] != "" and math.isfinite(float(last[col])), col
    assert 0.0 < float(last["imitation_weight"]) <= 1.0
    assert 0.0 <= float(last["guide_trust_fraction"]) <= 1.0
    assert float(last["beta"]) > 0.0


REMEDIES = [
    "--imitation-weighting", "advisor", "--advisor-rl", "complement",
    "--imitation-target", "0.05", "--guide-trust-region", "0.2",
    "--schedule", "guide-prob", "--guide-prob-final", "0.1",
]  # fmt: skip


def small_hopper(episodes: int, *flags: str) -> list[str]:
    """``guidedrl train`` argv of a 1,600-step guided Hopper run, a checkpoint every 400."""
    return ["train", "--algo", "guided-sac", "--env", "guidedrl/POMDP-Hopper-v4", "--steps",
            "1600", "--checkpoint-every", "400", "--eval-every", "400", "--eval-episodes",
            str(episodes), "--start-steps", "300", "--update-after", "300", "--hidden-sizes",
            "16", "--no-progress", "--no-tensorboard", "--seed", "2", *flags]  # fmt: skip


def assert_kill_and_resume_reproduce(args: list[str], ref, out) -> None:
    """Run ``args`` into ``out``, SIGKILL it after its first checkpoint, resume it: its
    progress.csv is the uninterrupted run's (``ref``), digit for digit."""
    import test_resume as tr

    proc = subprocess.Popen(
        [sys.executable, "-m", "guidedrl", *args, "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    tr.wait_for(lambda: tr.newest_step(out) >= 400, proc)
    proc.kill()
    proc.wait()
    assert not (out / "policy.safetensors").exists()
    r = tr.cli("train", "--resume", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert tr.rows(out) == tr.rows(ref)


def test_sigkill_then_resume_reproduces_a_run_with_every_remedy_on(tmp_path):
    """The auxiliary imitator, the tuned beta and its optimiser, and the decaying guide
    share are all in the checkpoint: killed after its first checkpoint and resumed, the
    run writes the uninterrupted run's progress.csv digit for digit."""
    import test_resume as tr

    args = small_hopper(1, *REMEDIES)
    ref = tmp_path / "ref"
    r = tr.cli(*args, "--out", str(ref))
    assert r.returncode == 0, r.stderr
    assert_kill_and_resume_reproduce(args, ref, tmp_path / "killed")


TGRL = ["--tgrl", "--imitation-weighting", "advisor", "--guide-trust-region", "0.2",
        "--schedule", "guide-prob", "--guide-prob-final", "0.1"]  # fmt: skip


def test_tgrl_moves_beta_by_each_evaluation_and_resumes_exactly(tmp_path):
    """A TGRL run (with the other remedies it combines with): the reference is evaluated
    beside the control actor, beta in each row is the previous row's moved by
    --tgrl-weight-step per 1,000 steps toward the verdict of that row's evaluation; killed
    after its first checkpoint and resumed, the run writes the uninterrupted run's
    progress.csv."""
    import test_resume as tr

    args = small_hopper(2, "--tgrl-weight-step", "0.5", *TGRL)
    ref = tmp_path / "ref"
    r = tr.cli(*args, "--out", str(ref))
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(open(ref / "progress.csv")))
    assert float(rows[0]["beta"]) == pytest.approx(1.0)
    for prev, row in zip(rows[:-1], rows[1:], strict=True):
        control, reference = float(prev["eval_return_mean"]), float(prev["eval_ref_return_mean"])
        want = tgrl_weight_update(float(prev["beta"]), control, reference, 0.5 * 400 / 1000)
        assert float(row["beta"]) == pytest.approx(want, abs=1e-6)
    assert all(row["ref_actor_loss"] != "" for row in rows)
    assert_kill_and_resume_reproduce(args, ref, tmp_path / "killed")


def test_every_flag_of_the_guided_section_is_the_cores_or_one_signals():
    """A signal owns its flags (``Signal.fields``): each field of GuidedSACConfig is read
    by the guided core or declared by exactly one signal, and every declared flag exists."""
    import dataclasses

    from guidedrl.algos.signals import GUIDED_SIGNALS, SAC_SIGNALS

    core = {"critic_input", "schedule", "guide_prob", "imitation", "imitation_weight",
            "alpha_mode", "target_actor", "guide_prob_final", "guide_prob_decay"}  # fmt: skip
    owned = [f for s in GUIDED_SIGNALS for f in s.fields]
    assert len(owned) == len(set(owned)) and not core & set(owned)
    assert {f.name for f in dataclasses.fields(GuidedSACConfig)} == core | set(owned)
    sac = {f.name for f in dataclasses.fields(SACConfig)}
    assert all(f in sac for s in SAC_SIGNALS for f in s.fields)

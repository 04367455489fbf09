"""The algorithm table is the one place an algorithm is written down: every reader of an
algorithm's properties reads its row, and every row's class agrees with what the row
says of it."""

import typing

import pytest

from guidedrl.algos import make_algorithm
from guidedrl.algos.base import Algorithm
from guidedrl.algos.recurrent import RecurrentAlgorithm
from guidedrl.config import ALGOS, ConfigError, TrainConfig, misplaced_section
from guidedrl.config.algorithms import ALGORITHMS, report_order
from guidedrl.config.reflect import flags
from guidedrl.policy import Policy, PolicyInput, RecurrentPolicy


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    """A finished state-reading run on Pendulum-v1: what distilled-sac distils from."""
    from guidedrl.training import train

    out = tmp_path_factory.mktemp("teacher") / "run"
    return train(TrainConfig(env="Pendulum-v1", policy_input="state", steps=200, start_steps=200,
                             eval_every=200, eval_episodes=1, hidden_sizes=(8,), out=str(out),
                             progress=False, tensorboard=False))  # fmt: skip


def needs(name: str, teacher) -> dict:
    """The fields a row needs besides its name: a teacher for the distilled student."""
    from guidedrl.config import DistillConfig

    return (
        {"distill": DistillConfig(str(teacher))} if "distill" in ALGORITHMS[name].sections else {}
    )


@pytest.mark.parametrize("name", list(ALGORITHMS))
def test_each_rows_class_is_the_algorithm_the_row_describes(name, teacher):
    row = ALGORITHMS[name]
    cls = row.load()
    assert issubclass(cls, Algorithm) and cls.name == name
    cfg = TrainConfig(algo=name, env="Pendulum-v1", **needs(name, teacher))
    algo = make_algorithm(cfg, act_dim=1)
    assert type(algo) is cls
    critic_input = getattr(algo.core, "critic_input", None)  # the SAC family's critic
    reads_state = any(source.reads_state for source in algo.actor_inputs[1:]) or bool(
        critic_input and critic_input.reads_state
    )
    assert reads_state == row.privileged  # a privileged algorithm's training reads s_t
    assert isinstance(algo, RecurrentAlgorithm) == row.recurrent
    assert cfg.history == row.default_history


@pytest.mark.parametrize("name", list(ALGORITHMS))
def test_each_algorithms_policy_acts_from_its_agent(name, teacher):
    import jax
    import numpy as np

    cfg = TrainConfig(algo=name, env="Pendulum-v1", hidden_sizes=(8,), **needs(name, teacher))
    algo = make_algorithm(cfg, 1)
    history = 0 if ALGORITHMS[name].recurrent else ALGORITHMS[name].default_history
    inp = PolicyInput(algo.actor_inputs[0], 3, 1, history)
    agent = algo.init(jax.random.key(0), inp.history_spec.dim, 5)
    params = jax.device_get(algo.actor_params(agent))[0]
    policy = algo.policy(params, inp, np.array([-2.0]), np.array([2.0]), {"algo": name})
    assert isinstance(policy, Policy)
    assert isinstance(policy, RecurrentPolicy) == ALGORITHMS[name].recurrent
    assert policy.kind == algo.policy_kind
    if algo.policy_kind == "deterministic":
        assert policy.act_noise == TrainConfig().td3.act_noise  # TD3's exploration noise


def test_the_cli_choices_and_config_sections_come_from_the_table():
    assert ALGOS == tuple(ALGORITHMS)
    assert typing.get_args(flags()["algo"].type) == ALGOS
    for name, row in ALGORITHMS.items():
        for section in ("sac", "td3", "guided", "recurrent", "distill"):
            assert (misplaced_section(name, section) is None) == (section in row.sections)
    with pytest.raises(ConfigError, match="--algo must be one of sac, td3, guided-sac"):
        TrainConfig(algo="ppo")


def test_recurrent_and_privileged_rules_follow_the_rows():
    for name, row in ALGORITHMS.items():
        if row.recurrent:
            with pytest.raises(ConfigError, match="--history 2 is not allowed"):
                TrainConfig(algo=name, env="Pendulum-v1", history=2)
        if row.privileged:
            with pytest.raises(ConfigError, match="--policy-input state is not allowed"):
                TrainConfig(algo=name, env="Pendulum-v1", policy_input="state")


def test_the_report_orders_baselines_first_and_guided_sac_last():
    order = sorted(ALGORITHMS, key=report_order)
    assert order[0] == "sac" and order[-1] == "guided-sac"
    assert sorted(r.report_order for r in ALGORITHMS.values()) == list(range(len(ALGORITHMS)))
    assert report_order("someone-elses-algo") == len(ALGORITHMS)

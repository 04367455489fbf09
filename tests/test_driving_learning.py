"""SAC learns to drive through the v2 task within a small budget (slow: about a minute).

On v0 SAC and guided SAC creep and time out (issue 11: 96.7-99.2 % time-outs after
100,000 steps). On v1 (whose dynamics v2 shares) a pilot run of 5,000 steps already reached
the goal in 88 % of 300 fixed scenarios with no time-outs; this test asks for less.
"""

import pytest

from guidedrl.envs.driving import evaluate_driving, fixed_scenarios
from guidedrl.policy import Policy


@pytest.mark.slow
def test_sac_learns_to_move_and_arrive_on_v2(small):
    from guidedrl.config import SACConfig, TrainConfig
    from guidedrl.training import train

    env_id = "guidedrl/PedestrianCrossing-PO-v2"
    assert TrainConfig(env=env_id).gamma == 0.98  # the task's preset, as for v0
    cfg = small(
        algo="sac",
        env=env_id,
        steps=6000,
        episodes=100_000,
        start_steps=1000,
        update_after=1000,
        seed=0,
        eval_every=6000,
        eval_episodes=2,
        hidden_sizes=(256, 256),
        checkpoint_every=0,
        sac=SACConfig(tune_alpha=True),
    )
    run = train(cfg)
    policy = Policy.load(run / "policy.safetensors").actor()
    _, summary = evaluate_driving(policy, fixed_scenarios(100), env_id=env_id)
    assert summary["success_pct"] >= 50.0, summary
    assert summary["timeout_pct"] <= 10.0 and summary["offroad_pct"] <= 5.0, summary

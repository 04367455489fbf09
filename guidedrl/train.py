"""The training loop — the one loop every algorithm runs in.

Collect (uniform-random actions for ``start_steps``, then the actor's exploration
policy), store each step once in the replay buffer, run ``update_every`` gradient steps
every ``update_every`` environment steps once ``update_after`` steps are stored (one
jitted ``lax.scan`` per phase), evaluate the deterministic policy every ``eval_every``
steps, log, and save the deployable policy at the end.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import guidedrl
from guidedrl.config import PRIVILEGED_ALGOS, TrainConfig
from guidedrl.errors import GuidedRLError
from guidedrl.runtime import configure_threads


def make_env(cfg: TrainConfig) -> gym.Env:
    """The task, with ``info["state"]`` (the observation itself for a plain Gymnasium id)."""
    from guidedrl.envs.wrappers import PrivilegedState

    kwargs = {}
    if cfg.max_episode_steps is not None:
        kwargs["max_episode_steps"] = cfg.max_episode_steps
    env = gym.make(cfg.env, **kwargs)
    _, info = env.reset(seed=0)
    if "state" not in info:
        if cfg.algo in PRIVILEGED_ALGOS:
            raise GuidedRLError(
                f"--algo {cfg.algo} needs the privileged state info['state'], which {cfg.env} "
                "does not provide (use a guidedrl/POMDP-* id)"
            )
        # No privileged state: the task is fully observable and its state is the observation.
        env = PrivilegedState(env)
    if not isinstance(env.action_space, gym.spaces.Box):
        raise GuidedRLError(
            f"{cfg.env} has a {type(env.action_space).__name__} action space; "
            "guidedrl needs a continuous (Box) action space"
        )
    if not np.all(np.isfinite(env.action_space.low)) or not np.all(
        np.isfinite(env.action_space.high)
    ):
        raise GuidedRLError(f"{cfg.env} has an unbounded action space")
    return env


def prepare_run_dir(cfg: TrainConfig) -> Path:
    run = Path(cfg.run_dir)
    if run.exists() and any(run.iterdir()):
        if not cfg.overwrite:
            raise GuidedRLError(
                f"run directory {run} already exists; pass --overwrite to "
                "replace it or choose another --out"
            )
        shutil.rmtree(run)
    run.mkdir(parents=True, exist_ok=True)
    config = {"guidedrl_version": guidedrl.__version__, **cfg.to_dict()}
    (run / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    return run


def episode_seed(seed: int, episode: int) -> int:
    """Reset seed of training episode ``episode``: a function of (seed, episode) only."""
    return int(np.random.SeedSequence([seed, 0x7EA1, episode]).generate_state(1)[0])


def train(cfg: TrainConfig) -> Path:
    """Train one run described by ``cfg``; returns its run directory."""
    configure_threads(cfg.threads)
    import jax

    from guidedrl.algos import make_algorithm
    from guidedrl.buffer import ReplayBuffer
    from guidedrl.evaluation import eval_seeds, evaluate, policy_input
    from guidedrl.history import HistorySpec, HistoryTracker
    from guidedrl.logger import ProgressLogger
    from guidedrl.policy import Policy, PolicyInput
    from guidedrl.schedule import Schedule

    env, eval_env = make_env(cfg), make_env(cfg)
    run = prepare_run_dir(cfg)

    obs_dim = env.observation_space.shape[0]
    act_dim = env.action_space.shape[0]
    obs, info = env.reset(seed=episode_seed(cfg.seed, 0))
    state_dim = np.asarray(info["state"]).shape[0]
    hist = HistorySpec(obs_dim, act_dim, cfg.history, cfg.history_actions)

    seeds = np.random.SeedSequence(cfg.seed).spawn(4)
    act_rng = np.random.default_rng(seeds[0])
    sample_rng = np.random.default_rng(seeds[1])
    key = jax.random.key(int(seeds[2].generate_state(1)[0]))

    algo = make_algorithm(cfg, act_dim)
    # x_dim: the width of the (history) observation input the algorithm builds on.
    x_dim = state_dim if cfg.policy_input == "state" else hist.dim
    agent = algo.init(key, x_dim, state_dim)

    def make_input(source: str) -> PolicyInput:
        if source == "state":
            return PolicyInput("state", state_dim, act_dim)
        extra = state_dim if source == "observation+state" else 0
        return PolicyInput(source, obs_dim, act_dim, cfg.history, cfg.history_actions, extra)

    meta = {"algo": cfg.algo, "env": cfg.env, "guidedrl_version": guidedrl.__version__}
    policies = [
        Policy(
            algo.policy_kind,
            params,
            make_input(source),
            env.action_space.low,
            env.action_space.high,
            act_noise=cfg.td3.act_noise,
            meta={**meta, "actor": name},
        )
        for name, source, params in zip(
            algo.actor_names,
            algo.actor_inputs,
            jax.device_get(algo.actor_params(agent)),
            strict=True,
        )
    ]
    schedule = (
        Schedule(cfg.guided.schedule, cfg.guided.guide_prob, np.random.default_rng(seeds[3]))
        if len(policies) > 1
        else None
    )
    buffer = ReplayBuffer(min(cfg.buffer_size, cfg.steps), obs_dim, state_dim, act_dim, hist)
    tracker = HistoryTracker(hist)
    # The first actor is the deployed control actor; the others are evaluated beside it.
    extra_eval = tuple(f"eval_{name}_return_mean" for name in algo.actor_names[1:])
    logger = ProgressLogger(run, extra_eval + algo.metric_names, cfg.tensorboard)

    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, unit="step", dynamic_ncols=True, mininterval=1.0)

    episode, ep_step, ep_return = 0, 0, 0.0
    returns_since_eval: list[float] = []
    phase_metrics: list = []
    t0 = last_t = time.perf_counter()
    last_step = 0
    try:
        for t in range(1, cfg.steps + 1):
            who = schedule.actor(episode, ep_step) if schedule is not None else 0
            state = np.asarray(info["state"], np.float32)
            if t <= cfg.start_steps:
                a = act_rng.uniform(-1.0, 1.0, act_dim).astype(np.float32)
            else:
                x = policy_input(policies[who], tracker, obs, info)
                a = policies[who].explore(x, act_rng).astype(np.float32)
            next_obs, reward, terminated, truncated, info = env.step(policies[0].to_env(a))
            buffer.add(obs, state, a, reward, terminated, next_obs, info["state"], ep_step, who)
            tracker.push(obs, a)
            obs, ep_step, ep_return = next_obs, ep_step + 1, ep_return + float(reward)
            if terminated or truncated:
                returns_since_eval.append(ep_return)
                episode += 1
                obs, info = env.reset(seed=episode_seed(cfg.seed, episode))
                tracker.reset()
                ep_step, ep_return = 0, 0.0

            if t >= cfg.update_after and t % cfg.update_every == 0:
                batches = buffer.sample(sample_rng, cfg.batch_size, cfg.update_every)
                agent, metrics = algo.update(agent, batches)
                phase_metrics.append(metrics)
                for policy, params in zip(
                    policies, jax.device_get(algo.actor_params(agent)), strict=True
                ):
                    policy.set_params(params)

            if t % cfg.eval_every == 0 or t == cfg.steps:
                seeds_t = eval_seeds(cfg.seed, t, cfg.eval_episodes)
                result = evaluate(policies[0], eval_env, seeds_t)
                row = {"step": t, "episodes": episode, **result.row()}
                for column, policy in zip(extra_eval, policies[1:], strict=True):
                    row[column] = evaluate(policy, eval_env, seeds_t).mean
                now = time.perf_counter()
                row.update(
                    {
                        "train_return_mean": (
                            float(np.mean(returns_since_eval)) if returns_since_eval else None
                        ),
                        "train_episodes": len(returns_since_eval),
                        "steps_per_second": (t - last_step) / (now - last_t),
                        "time_elapsed": now - t0,
                    }
                )
                if phase_metrics:
                    stacked = jax.device_get(phase_metrics)
                    for name in algo.metric_names:
                        vals = np.array([m[name] for m in stacked], np.float64)
                        row[name] = float(np.nanmean(vals)) if np.isfinite(vals).any() else None
                _check_finite(row, t)
                logger.write(row)
                returns_since_eval, phase_metrics = [], []
                last_t, last_step = time.perf_counter(), t
                if bar is not None:
                    bar.set_postfix(
                        eval=f"{result.mean:.1f}",
                        sps=f"{row['steps_per_second']:.0f}",
                        refresh=False,
                    )
            if bar is not None and t % 100 == 0:
                bar.update(100)
    finally:
        if bar is not None:
            bar.close()
        logger.close()
        env.close()
        eval_env.close()
    from guidedrl.checkpoint import save_agent

    # The whole agent (every actor, critics, targets, optimisers) is a training artefact;
    # only the control actor is deployed.
    save_agent(run / "agent.safetensors", agent, {"algo": cfg.algo, "step": cfg.steps})
    policies[0].save(run / "policy.safetensors")
    return run


def _check_finite(row: dict, step: int) -> None:
    for k, v in row.items():
        if v is not None and not np.isfinite(v):
            raise GuidedRLError(f"{k} became {v} at step {step}; stopping the run")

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
from collections import deque
from pathlib import Path

import gymnasium as gym
import numpy as np

import guidedrl
from guidedrl.config import TrainConfig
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
    from guidedrl.evaluation import eval_seeds, evaluate
    from guidedrl.history import HistorySpec, HistoryTracker
    from guidedrl.logger import ProgressLogger
    from guidedrl.policy import Policy, PolicyInput

    env, eval_env = make_env(cfg), make_env(cfg)
    run = prepare_run_dir(cfg)

    obs_dim = env.observation_space.shape[0]
    act_dim = env.action_space.shape[0]
    obs, info = env.reset(seed=episode_seed(cfg.seed, 0))
    state_dim = np.asarray(info["state"]).shape[0]
    hist = HistorySpec(obs_dim, act_dim, cfg.history, cfg.history_actions)
    if cfg.policy_input == "state":
        inp = PolicyInput("state", state_dim, act_dim)
        x_dim = state_dim
    else:
        inp = PolicyInput("observation", obs_dim, act_dim, cfg.history, cfg.history_actions)
        x_dim = hist.dim

    seeds = np.random.SeedSequence(cfg.seed).spawn(3)
    act_rng = np.random.default_rng(seeds[0])
    sample_rng = np.random.default_rng(seeds[1])
    key = jax.random.key(int(seeds[2].generate_state(1)[0]))

    algo = make_algorithm(cfg, act_dim)
    agent = algo.init(key, x_dim, state_dim)
    policy = Policy(
        algo.policy_kind,
        jax.device_get(algo.actor_params(agent)),
        inp,
        env.action_space.low,
        env.action_space.high,
        act_noise=cfg.td3.act_noise,
        meta={"algo": cfg.algo, "env": cfg.env, "guidedrl_version": guidedrl.__version__},
    )
    buffer = ReplayBuffer(min(cfg.buffer_size, cfg.steps), obs_dim, state_dim, act_dim, hist)
    tracker = HistoryTracker(hist)
    logger = ProgressLogger(run, algo.metric_names, cfg.tensorboard)

    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, unit="step", dynamic_ncols=True, mininterval=1.0)

    episode, ep_step, ep_return = 0, 0, 0.0
    recent_returns: deque[float] = deque(maxlen=10)
    returns_since_eval: list[float] = []
    phase_metrics: list = []
    t0 = last_t = time.perf_counter()
    last_step = 0
    try:
        for t in range(1, cfg.steps + 1):
            state = np.asarray(info["state"], np.float32)
            x = state if inp.source == "state" else tracker.input(obs)
            if t <= cfg.start_steps:
                a = act_rng.uniform(-1.0, 1.0, act_dim).astype(np.float32)
            else:
                a = policy.explore(x, act_rng).astype(np.float32)
            next_obs, reward, terminated, truncated, info = env.step(policy.to_env(a))
            buffer.add(obs, state, a, reward, terminated, next_obs, info["state"], ep_step)
            tracker.push(obs, a)
            obs, ep_step, ep_return = next_obs, ep_step + 1, ep_return + float(reward)
            if terminated or truncated:
                recent_returns.append(ep_return)
                returns_since_eval.append(ep_return)
                episode += 1
                obs, info = env.reset(seed=episode_seed(cfg.seed, episode))
                tracker.reset()
                ep_step, ep_return = 0, 0.0

            if t >= cfg.update_after and t % cfg.update_every == 0:
                batches = buffer.sample(sample_rng, cfg.batch_size, cfg.update_every)
                agent, metrics = algo.update(agent, batches)
                phase_metrics.append(metrics)
                policy.set_params(jax.device_get(algo.actor_params(agent)))

            if t % cfg.eval_every == 0 or t == cfg.steps:
                result = evaluate(policy, eval_env, eval_seeds(cfg.seed, t, cfg.eval_episodes))
                now = time.perf_counter()
                row = {
                    "step": t,
                    "episodes": episode,
                    **result.row(),
                    "train_return_mean": (
                        float(np.mean(returns_since_eval)) if returns_since_eval else None
                    ),
                    "train_episodes": len(returns_since_eval),
                    "steps_per_second": (t - last_step) / (now - last_t),
                    "time_elapsed": now - t0,
                }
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
    policy.save(run / "policy.safetensors")
    return run


def _check_finite(row: dict, step: int) -> None:
    for k, v in row.items():
        if v is not None and not np.isfinite(v):
            raise GuidedRLError(f"{k} became {v} at step {step}; stopping the run")

"""The training loop — the one loop every algorithm runs in.

Collect (uniform-random actions for ``start_steps``, then the actor's exploration
policy), store each step once in the replay buffer, run ``update_every`` gradient steps
every ``update_every`` environment steps once ``update_after`` steps are stored (one
jitted ``lax.scan`` per phase), evaluate the deterministic policy every ``eval_every``
steps, log, and save the deployable policy at the end.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import signal
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import guidedrl
from guidedrl.config import PRIVILEGED_ALGOS, TrainConfig
from guidedrl.errors import GuidedRLError
from guidedrl.runtime import PRNG_IMPL, configure_threads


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
    """Reset seed of training episode ``episode``: a function of (seed, episode) only.

    This is what makes checkpoints at episode boundaries exact without saving the
    simulator: a resumed run resets its next episode exactly as the original did.
    """
    return int(np.random.SeedSequence([seed, 0x7EA1, episode]).generate_state(1)[0])


class RunInterrupted(GuidedRLError):
    """SIGINT/SIGTERM: the run stopped at a safe point after writing a checkpoint."""

    def __init__(self, signum: int, step: int, run_dir: Path):
        self.signum, self.step, self.run_dir = signum, step, run_dir
        name = signal.Signals(signum).name
        super().__init__(
            f"{name} at step {step}: checkpoint written; resume with "
            f"guidedrl train --resume {run_dir}"
        )

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def _rng_state(rng: np.random.Generator) -> dict:
    return rng.bit_generator.state


def _set_rng_state(rng: np.random.Generator, state: dict) -> None:
    rng.bit_generator.state = state


def train(cfg: TrainConfig, *, resume: bool = False) -> Path:
    """Train one run described by ``cfg``; returns its run directory.

    ``resume=True`` continues the run in ``cfg.run_dir`` from its latest complete
    checkpoint (see :func:`resume`); without one it starts over in the same directory.
    """
    configure_threads(cfg.threads)
    import jax

    from guidedrl.algos import make_algorithm
    from guidedrl.buffer import ReplayBuffer
    from guidedrl.checkpoint import (
        discard_checkpoints_after,
        latest_run_checkpoint,
        load_agent,
        restore_buffer,
        save_agent,
        write_run_checkpoint,
    )
    from guidedrl.evaluation import eval_seeds, evaluate, policy_input
    from guidedrl.history import HistorySpec, HistoryTracker
    from guidedrl.logger import ProgressLogger
    from guidedrl.policy import Policy, PolicyInput
    from guidedrl.schedule import Schedule

    env, eval_env = make_env(cfg), make_env(cfg)
    run = Path(cfg.run_dir)
    found = latest_run_checkpoint(run, log=_warn) if resume else None
    if found is None:
        if resume:
            _warn(f"{run}: no complete checkpoint; starting the run over")
            cfg = dataclasses.replace(cfg, overwrite=True)
        run = prepare_run_dir(cfg)

    obs_dim = env.observation_space.shape[0]
    act_dim = env.action_space.shape[0]
    obs, info = env.reset(seed=episode_seed(cfg.seed, 0))
    state_dim = np.asarray(info["state"]).shape[0]
    hist = HistorySpec(obs_dim, act_dim, cfg.history, cfg.history_actions)

    seeds = np.random.SeedSequence(cfg.seed).spawn(4)
    act_rng = np.random.default_rng(seeds[0])
    sample_rng = np.random.default_rng(seeds[1])
    schedule_rng = np.random.default_rng(seeds[3])
    key = jax.random.key(int(seeds[2].generate_state(1)[0]), impl=PRNG_IMPL)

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
        Schedule(cfg.guided.schedule, cfg.guided.guide_prob, schedule_rng)
        if len(policies) > 1
        else None
    )
    buffer = ReplayBuffer(min(cfg.buffer_size, cfg.steps), obs_dim, state_dim, act_dim, hist)
    tracker = HistoryTracker(hist)

    # Loop state: everything (beyond agent and buffer) a checkpoint must carry.
    t0_step, episode = 0, 0
    returns_since_eval: list[float] = []
    phase_metrics: list[dict[str, float]] = []
    elapsed_before = 0.0
    if found is not None:
        ckpt, manifest = found
        if manifest["config_fingerprint"] != cfg.fingerprint():
            raise GuidedRLError(
                f"{ckpt} was written by a different configuration "
                f"(fingerprint {manifest['config_fingerprint']} != "
                f"{cfg.fingerprint()})"
            )
        agent, _ = load_agent(ckpt / "agent.safetensors", agent)
        restore_buffer(ckpt, manifest, buffer)
        discard_checkpoints_after(run, manifest["step"])  # bad ones newer than this
        for rng, name in ((act_rng, "act"), (sample_rng, "sample"), (schedule_rng, "schedule")):
            _set_rng_state(rng, manifest["rng"][name])
        t0_step, episode = manifest["step"], manifest["episode"]
        returns_since_eval = manifest["returns_since_eval"]
        phase_metrics = manifest["phase_metrics"]
        elapsed_before = manifest["time_elapsed"]
        for policy, params in zip(policies, jax.device_get(algo.actor_params(agent)), strict=True):
            policy.set_params(params)
        obs, info = env.reset(seed=episode_seed(cfg.seed, episode))
    extra_eval = tuple(f"eval_{name}_return_mean" for name in algo.actor_names[1:])
    logger = ProgressLogger(
        run,
        extra_eval + algo.metric_names,
        cfg.tensorboard,
        resume_step=t0_step if found is not None else None,
    )

    def checkpoint(t: int) -> None:
        write_run_checkpoint(
            run,
            t,
            agent,
            buffer,
            {
                "config_fingerprint": cfg.fingerprint(),
                "algo": cfg.algo,
                "episode": episode,
                "rng": {
                    "act": _rng_state(act_rng),
                    "sample": _rng_state(sample_rng),
                    "schedule": _rng_state(schedule_rng),
                },
                "returns_since_eval": returns_since_eval,
                "phase_metrics": phase_metrics,
                "progress_rows": logger.rows_written,
                "time_elapsed": elapsed_before + time.perf_counter() - t_start,
            },
        )

    stop: list[int] = []  # the signal that asked us to stop, if any
    previous_handlers = _install_stop_handlers(stop)
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(
            total=cfg.steps, initial=t0_step, unit="step", dynamic_ncols=True, mininterval=1.0
        )

    ep_step, ep_return = 0, 0.0
    next_checkpoint = (
        (t0_step // cfg.checkpoint_every + 1) * cfg.checkpoint_every
        if (cfg.checkpoint_every)
        else None
    )
    t_start = last_t = time.perf_counter()
    last_step = t0_step
    try:
        t = t0_step
        for t in range(t0_step + 1, cfg.steps + 1):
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
            episode_ended = terminated or truncated
            if episode_ended:
                returns_since_eval.append(ep_return)
                episode += 1
                obs, info = env.reset(seed=episode_seed(cfg.seed, episode))
                tracker.reset()
                ep_step, ep_return = 0, 0.0

            if t >= cfg.update_after and t % cfg.update_every == 0:
                batches = buffer.sample(sample_rng, cfg.batch_size, cfg.update_every)
                agent, metrics = algo.update(agent, batches)
                params = jax.device_get(algo.actor_params(agent))
                metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
                _check_update(metrics, params, algo, t)
                phase_metrics.append(metrics)
                for policy, p in zip(policies, params, strict=True):
                    policy.set_params(p)

            # The run ends at --steps, or at the end of episode --episodes if that is sooner.
            last = t == cfg.steps or (
                cfg.episodes is not None and episode_ended and episode >= cfg.episodes
            )
            if t % cfg.eval_every == 0 or last:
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
                        "time_elapsed": elapsed_before + now - t_start,
                    }
                )
                for name in algo.metric_names:
                    vals = np.array([m[name] for m in phase_metrics], np.float64)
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
            # Checkpoints (and stops on a signal) happen only at episode boundaries, where
            # the next reset is a function of (seed, episode): resuming is then exact.
            if last:
                break
            if episode_ended:
                if stop:
                    checkpoint(t)
                    raise RunInterrupted(stop[0], t, run)
                if next_checkpoint is not None and t >= next_checkpoint:
                    checkpoint(t)
                    next_checkpoint = (t // cfg.checkpoint_every + 1) * cfg.checkpoint_every
            if bar is not None and t % 100 == 0:
                bar.update(100)
        if cfg.checkpoint_every:
            checkpoint(t)
        # The whole agent (every actor, critics, targets, optimisers) is a training
        # artefact; only the control actor is deployed.
        save_agent(run / "agent.safetensors", agent, {"algo": cfg.algo, "step": t})
        policies[0].save(run / "policy.safetensors")
        if not cfg.keep_checkpoints:
            shutil.rmtree(run / "checkpoints", ignore_errors=True)
    finally:
        _restore_handlers(previous_handlers)
        if bar is not None:
            bar.close()
        logger.close()
        env.close()
        eval_env.close()
    return run


def resume(run_dir: str | Path) -> Path:
    """Continue the run in ``run_dir`` from its latest complete checkpoint."""
    run = Path(run_dir)
    cfg_path = run / "config.json"
    if not cfg_path.is_file():
        raise GuidedRLError(f"{run} is not a run directory (no config.json)")
    try:
        data = json.loads(cfg_path.read_text())
    except json.JSONDecodeError as e:
        raise GuidedRLError(f"{cfg_path} is not valid JSON ({e})") from None
    data.pop("guidedrl_version", None)
    cfg = TrainConfig.from_dict({**data, "out": str(run)})
    if (run / "policy.safetensors").is_file():
        raise GuidedRLError(f"{run} has already finished ({cfg.steps} steps); nothing to resume")
    return train(cfg, resume=True)


def _warn(message: str) -> None:
    print(f"guidedrl: {message}", file=sys.stderr)


def _install_stop_handlers(stop: list[int]):
    """SIGINT/SIGTERM ask the loop to stop at the next safe point; a second one aborts."""

    def handler(signum, frame):
        if stop:
            raise KeyboardInterrupt
        stop.append(signum)
        _warn(f"{signal.Signals(signum).name} received: stopping at the next episode end")

    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread: leave signals to the caller
        pass
    return previous


def _restore_handlers(previous) -> None:
    for sig, h in previous.items():
        signal.signal(sig, h)


def _check_update(metrics: dict[str, float], params, algo, step: int) -> None:
    """Stop on a NaN/inf loss or actor parameter, naming it; the last checkpoint stays."""
    for name, v in metrics.items():
        if np.isinf(v) or (np.isnan(v) and name not in getattr(algo, "sparse_metrics", ())):
            raise GuidedRLError(
                f"{name} became {v} at step {step}; stopping the run "
                "(the last good checkpoint is kept)"
            )
    import jax

    for actor, p in zip(algo.actor_names, params, strict=True):
        if not all(np.isfinite(x).all() for x in jax.tree.leaves(p)):
            raise GuidedRLError(
                f"the {actor} actor's parameters became non-finite at step {step}; "
                "stopping the run (the last good checkpoint is kept)"
            )


def _check_finite(row: dict, step: int) -> None:
    for k, v in row.items():
        if v is not None and not np.isfinite(v):
            raise GuidedRLError(f"{k} became {v} at step {step}; stopping the run")

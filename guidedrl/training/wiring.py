"""What a run is made of, wired once: environments, run directory, algorithm and agent,
acting policies, schedule, replay buffer, logger and loop state (resumed from the latest
complete checkpoint when asked). :mod:`guidedrl.training.loop` drives it.

The wiring asks an algorithm only what :class:`~guidedrl.algos.base.Algorithm` declares
(how it samples, which policy acts for it, which metrics are sparse): no special cases."""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

import guidedrl
from guidedrl.config import PRIVILEGED_ALGOS, TrainConfig, provenance
from guidedrl.errors import GuidedRLError
from guidedrl.runtime import PRNG_IMPL
from guidedrl.training.logger import peak_rss_mib
from guidedrl.training.schedule import Schedule, SingleActor, WithReference

if TYPE_CHECKING:  # JAX-importing modules: imported only once threads are configured
    from guidedrl.algos.base import Algorithm
    from guidedrl.history import HistorySpec
    from guidedrl.policy import HistoryActor, RecurrentActor
    from guidedrl.training.buffer import ReplayBuffer
    from guidedrl.training.logger import ProgressLogger
    from guidedrl.training.state import LoopState


def make_env(cfg: TrainConfig) -> gym.Env:
    """The task, with ``info["state"]`` (the observation itself for a plain Gymnasium id),
    its contract checked at every step (:class:`~guidedrl.envs.contract.EnvContract`)."""
    from guidedrl.envs import make
    from guidedrl.envs.contract import EnvContract, check_observation_space
    from guidedrl.envs.wrappers import PrivilegedState

    kwargs = {}
    if cfg.max_episode_steps is not None:
        kwargs["max_episode_steps"] = cfg.max_episode_steps
    env = make(cfg.env, **kwargs)
    check_observation_space(env, cfg.env)
    _, info = env.reset(seed=0)
    if "state" not in info:
        if cfg.algo in PRIVILEGED_ALGOS:
            raise GuidedRLError(
                f"--algo {cfg.algo} needs the privileged state info['state'], which {cfg.env} "
                "does not provide (use a guidedrl/POMDP-* id, or register your env wrapped "
                "in guidedrl.envs.PrivilegedState(env, state_fn))"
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
    return EnvContract(env, cfg.env)  # checked at every step, before the buffer sees it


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
    from guidedrl.envs.making import module_record

    config = {**provenance(), **module_record(cfg.env), **cfg.to_dict()}
    (run / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    return run


def episode_seed(seed: int, episode: int) -> int:
    """Reset seed of training episode ``episode``: a function of (seed, episode) only.

    This is what makes checkpoints at episode boundaries exact without saving the
    simulator: a resumed run resets its next episode exactly as the original did.
    """
    return int(np.random.SeedSequence([seed, 0x7EA1, episode]).generate_state(1)[0])


def warn(message: str) -> None:
    print(f"guidedrl: {message}", file=sys.stderr)


@dataclass
class Training:
    """One run's pieces. ``actors[0]`` is the deployed control actor; all actors of a run
    share one history of the running episode."""

    cfg: TrainConfig
    run: Path
    env: gym.Env
    eval_env: gym.Env
    algo: Algorithm
    agent: Any  # the algorithm's agent: a pytree of parameters, optimiser states, key
    actors: list[HistoryActor | RecurrentActor]  # what acts for each acting policy
    schedule: Schedule | WithReference | SingleActor  # which actor acts at each step
    buffer: ReplayBuffer
    logger: ProgressLogger
    state: LoopState  # step and episode counters, random streams, what the next row averages
    resumed: bool
    started: float = 0.0  # perf_counter at the start of this sitting

    @classmethod
    def open(cls, cfg: TrainConfig, *, resume: bool) -> Training:
        import jax

        from guidedrl.algos import make_algorithm
        from guidedrl.history import HistorySpec
        from guidedrl.training import checkpoint as ckpt
        from guidedrl.training.buffer import ReplayBuffer
        from guidedrl.training.logger import ProgressLogger
        from guidedrl.training.state import LoopState

        env, eval_env = make_env(cfg), make_env(cfg)
        run = Path(cfg.run_dir)
        found = ckpt.latest_run_checkpoint(run, log=warn) if resume else None
        if found is None:
            if resume:
                warn(f"{run}: no complete checkpoint; starting the run over")
                cfg = dataclasses.replace(cfg, overwrite=True)
            run = prepare_run_dir(cfg)

        obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
        _, info = env.reset(seed=episode_seed(cfg.seed, 0))
        state_dim = np.asarray(info["state"]).shape[0]
        hist = HistorySpec(obs_dim, act_dim, cfg.history, cfg.history_actions)

        seeds = np.random.SeedSequence(cfg.seed).spawn(4)
        state = LoopState.fresh(seeds)
        key = jax.random.key(int(seeds[2].generate_state(1)[0]), impl=PRNG_IMPL)
        algo = make_algorithm(cfg, act_dim)
        names = list(getattr(env.unwrapped, "observation_names", ()))  # the env's own
        for flag in getattr(env.unwrapped, "binary_observations", ()):  # metrics split by it
            algo.split_metrics_by(flag, hist.dim - obs_dim + names.index(flag))
        agent = algo.init(key, hist.dim, state_dim)
        actors = acting_actors(cfg, algo, agent, env, hist, state_dim)
        buffer = ReplayBuffer(min(cfg.buffer_size, cfg.steps), obs_dim, state_dim, act_dim, hist)
        if found is not None:
            agent = restore(cfg, run, found, agent, buffer, state)
        extra_eval = tuple(f"eval_{name}_return_mean" for name in algo.actor_names[1:])
        logger = ProgressLogger(
            run,
            extra_eval + algo.metric_names,
            cfg.tensorboard,
            resume_step=state.step if found is not None else None,
        )
        schedule = make_schedule(cfg, len(actors), state, algo.second_actor_share())
        training = cls(
            cfg, run, env, eval_env, algo, agent, actors, schedule, buffer, logger, state,
            resumed=found is not None,
        )  # fmt: skip
        training.sync_policies()
        return training

    # --- what the loop calls, in the order it calls them --------------------------------

    def reset(self) -> tuple[np.ndarray, dict]:
        """Start training episode ``loop.episode``."""
        self.actors[0].reset()
        return self.env.reset(seed=episode_seed(self.cfg.seed, self.state.episode))

    def action(self, t: int, acting: int, obs, info) -> np.ndarray:
        """The action in [-1, 1] of step ``t``: uniform for ``start_steps``, then the acting
        actor's exploration."""
        rng = self.state.rng["act"]
        if t <= self.cfg.start_steps:
            return rng.uniform(-1.0, 1.0, self.env.action_space.shape[0]).astype(np.float32)
        return self.actors[acting].explore(obs, info, rng).astype(np.float32)

    def to_env(self, action: np.ndarray) -> np.ndarray:
        return self.actors[0].policy.to_env(action)

    def update(self, t: int) -> None:
        """One update phase: ``update_every`` gradient steps in one compiled scan."""
        import jax

        cfg, rng = self.cfg, self.state.rng["sample"]
        batches = self.algo.sample(self.buffer, rng, cfg.batch_size, cfg.update_every)
        self.agent, metrics = self.algo.update(self.agent, batches)
        metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
        params = self.sync_policies()
        check_update(metrics, params, self.algo, t)
        self.state.phase_metrics.append(metrics)

    def sync_policies(self) -> list:
        """Copy the agent's actor parameters into the NumPy policies that act."""
        import jax

        params = jax.device_get(self.algo.actor_params(self.agent))
        for actor, p in zip(self.actors, params, strict=True):
            actor.policy.set_params(p)
        return params

    def evaluate(self, steps_per_second_since: tuple[int, float]) -> dict[str, Any]:
        """Write the progress row of step ``loop.step``: deterministic evaluation of every
        actor on the same seeds, training returns and losses since the previous row."""
        from guidedrl.training.evaluation import eval_seeds, evaluate

        cfg, s = self.cfg, self.state
        seeds = eval_seeds(cfg.seed, s.step, cfg.eval_episodes)
        result = evaluate(self.actors[0].policy, self.eval_env, seeds)
        row = {"step": s.step, "episodes": s.episode, **result.row()}
        for name, actor in zip(self.algo.actor_names[1:], self.actors[1:], strict=True):
            row[f"eval_{name}_return_mean"] = evaluate(actor.policy, self.eval_env, seeds).mean
        since_step, since = steps_per_second_since
        returns = s.returns_since_eval
        row["train_return_mean"] = float(np.mean(returns)) if returns else None
        row["train_episodes"] = len(returns)
        row["steps_per_second"] = (s.step - since_step) / (time.perf_counter() - since)
        row["time_elapsed"] = self.elapsed()
        row["peak_rss_mib"] = peak_rss_mib()
        for name in self.algo.metric_names:
            vals = np.array([m[name] for m in s.phase_metrics], np.float64)
            row[name] = float(np.nanmean(vals)) if np.isfinite(vals).any() else None
        for k, v in row.items():
            if v is not None and not np.isfinite(v):
                raise GuidedRLError(f"{k} became {v} at step {s.step}; stopping the run")
        self.logger.write(row)
        s.next_row_done()
        # Steps since the previous row, from the cadence (a resumed sitting starts between
        # rows).
        since_row = s.step - (s.step - 1) // cfg.eval_every * cfg.eval_every
        self.agent = self.algo.after_evaluation(self.agent, row, since_row)
        return row

    def checkpoint(self) -> None:
        from guidedrl.training.checkpoint import write_run_checkpoint

        s = self.state
        manifest = {
            "config_fingerprint": self.cfg.fingerprint(),
            "config_results": json.loads(json.dumps(self.cfg.results_dict())),
            "algo": self.cfg.algo,
            **s.to_manifest(),
            "progress_rows": self.logger.rows_written,
            "time_elapsed": self.elapsed(),
        }
        write_run_checkpoint(self.run, s.step, self.agent, self.buffer, manifest)

    def elapsed(self) -> float:
        return self.state.time_elapsed + time.perf_counter() - self.started

    def finish(self) -> None:
        """The final checkpoint, the whole agent, the deployable policy; then clean up."""
        from guidedrl.training.checkpoint import save_agent

        if self.cfg.checkpoint_every:
            self.checkpoint()
        # The whole agent (every actor, critics, targets, optimisers) is a training
        # artefact; only the control actor is deployed.
        meta = {"algo": self.cfg.algo, "step": self.state.step}
        save_agent(self.run / "agent.safetensors", self.agent, meta)
        self.actors[0].policy.save(self.run / "policy.safetensors")
        if not self.cfg.keep_checkpoints:
            shutil.rmtree(self.run / "checkpoints", ignore_errors=True)

    def close(self) -> None:
        self.logger.close()
        self.env.close()
        self.eval_env.close()


def acting_actors(cfg: TrainConfig, algo: Algorithm, agent, env, hist: HistorySpec, state_dim):
    """What acts for each of the algorithm's acting policies, sharing one history."""
    import jax

    from guidedrl.history import HistoryTracker
    from guidedrl.policy import PolicyInput

    obs_dim, act_dim = hist.obs_dim, hist.act_dim
    meta = {"algo": cfg.algo, "env": cfg.env, "guidedrl_version": guidedrl.__version__}
    tracker = HistoryTracker(hist)
    actors = []
    params = jax.device_get(algo.actor_params(agent))
    for name, source, p in zip(algo.actor_names, algo.actor_inputs, params, strict=True):
        width = state_dim if source.reads_state else 0
        inp = PolicyInput(source, obs_dim, act_dim, cfg.history, cfg.history_actions, width)
        low, high = env.action_space.low, env.action_space.high
        policy = algo.policy(p, inp, low, high, {**meta, "actor": name})
        actors.append(policy.actor(tracker))
    return actors


def make_schedule(
    cfg: TrainConfig, n_actors: int, state: LoopState, share=None
) -> Schedule | WithReference | SingleActor:
    """Which actor acts at each step: the one actor; the algorithm's own share of the
    second (``share``: ``Algorithm.second_actor_share``, the distilled student's teacher);
    or guided SAC's schedule (with TGRL's reference actor on every other episode)."""
    if n_actors == 1:
        return SingleActor()
    if share is not None:
        start, final, steps = share
        rng = state.rng["schedule"]
        return Schedule("guide-prob", start, rng, final=final, decay=1.0, steps=steps)
    g = cfg.guided
    schedule = Schedule(
        g.schedule,
        g.guide_prob,
        state.rng["schedule"],
        final=g.guide_prob_final,
        decay=g.guide_prob_decay,
        steps=cfg.steps,
        episodes=cfg.episodes,
    )
    return WithReference(schedule) if g.tgrl else schedule


def restore(cfg: TrainConfig, run: Path, found, agent, buffer: ReplayBuffer, state: LoopState):
    """Load checkpoint ``found`` (``(path, manifest)``) into the buffer and loop state;
    returns the agent. A checkpoint of another configuration is refused."""
    from guidedrl.training import checkpoint as ckpt

    path, manifest = found
    if "config_results" in manifest:  # since 0.6: the record, field by field
        differ = cfg.differences_from(manifest["config_results"])
        if differ:
            raise GuidedRLError(
                f"{path} was written by a different configuration ({'; '.join(differ[:3])})"
            )
    elif not cfg.same_results_as(manifest["config_fingerprint"]):
        raise GuidedRLError(
            f"{path} was written by a different configuration "
            f"(fingerprint {manifest['config_fingerprint']} != {cfg.fingerprint()})"
        )
    agent, _ = ckpt.load_agent(path / "agent.safetensors", agent)
    ckpt.restore_buffer(path, manifest, buffer)
    ckpt.discard_checkpoints_after(run, manifest["step"])  # bad ones newer than this
    state.restore(manifest)
    return agent


def check_update(metrics: dict[str, float], params, algo: Algorithm, step: int) -> None:
    """Stop on a NaN/inf loss or actor parameter, naming it; the last checkpoint stays."""
    import jax

    for name, v in metrics.items():
        if np.isinf(v) or (np.isnan(v) and name not in algo.sparse_metrics):
            raise GuidedRLError(
                f"{name} became {v} at step {step}; stopping the run "
                "(the last good checkpoint is kept)"
            )
    for actor, p in zip(algo.actor_names, params, strict=True):
        if not all(np.isfinite(x).all() for x in jax.tree.leaves(p)):
            raise GuidedRLError(
                f"the {actor} actor's parameters became non-finite at step {step}; "
                "stopping the run (the last good checkpoint is kept)"
            )

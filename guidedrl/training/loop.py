"""The training loop — the one loop every algorithm runs in.

Collect (uniform-random actions for ``start_steps``, then the acting actor's
exploration), store each step once in the replay buffer, run ``update_every`` gradient
steps every ``update_every`` environment steps once ``update_after`` steps are stored
(one jitted ``lax.scan`` per phase), evaluate the deterministic policy every
``eval_every`` steps, checkpoint at episode ends, and save the deployable policy at the
end. The pieces it calls are wired in :mod:`guidedrl.training.wiring`.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from guidedrl.config import TrainConfig, budget_notes, without_provenance
from guidedrl.errors import GuidedRLError
from guidedrl.lock import RunFinished, hold_run, is_finished
from guidedrl.runtime import configure_threads, release_warnings
from guidedrl.training.signals import RunInterrupted, stop_requests
from guidedrl.training.wiring import Training


def train(cfg: TrainConfig, *, resume: bool = False) -> Path:
    """Train one run described by ``cfg``; returns its run directory.

    ``resume=True`` continues the run in ``cfg.run_dir`` from its latest complete
    checkpoint (see :func:`resume`); without one it starts over in the same directory.
    The run directory is held for the whole run (:mod:`guidedrl.lock`):
    :class:`RunInUse` if another process trains into it, :class:`RunFinished` for a
    resume of a finished run.
    """
    configure_threads(cfg.threads)  # only has effect before JAX is first imported
    with hold_run(cfg.run_dir):  # RunInUse if another process trains into it
        if resume and is_finished(cfg.run_dir):
            raise RunFinished(
                f"{cfg.run_dir} has already finished ({cfg.steps} steps); nothing to resume"
            )
        return _train(cfg, resume)


def _train(cfg: TrainConfig, resume: bool) -> Path:
    tr = Training.open(cfg, resume=resume)
    release_warnings()  # the run has started: what its set-up warned of is shown now
    for note in budget_notes(cfg):
        print(f"guidedrl: warning: {note}", file=sys.stderr)
    s = tr.state
    bar = _progress_bar(cfg, s.step)
    every = cfg.checkpoint_every
    next_checkpoint = (s.step // every + 1) * every if every else None
    try:
        with stop_requests() as stop:
            obs, info = tr.reset()
            ep_step, ep_return = 0, 0.0
            tr.started = time.perf_counter()
            since = (s.step, tr.started)  # for steps_per_second
            for t in range(s.step + 1, cfg.steps + 1):
                s.step = t
                acting = tr.schedule.actor(s.episode, ep_step, t)
                a = tr.action(t, acting, obs, info)
                next_obs, reward, terminated, truncated, next_info = tr.env.step(tr.to_env(a))
                tr.buffer.add(
                    obs, info["state"], a, reward, terminated, next_obs, next_info["state"],
                    ep_step, acting,
                )  # fmt: skip
                tr.actors[0].push(obs, a, float(reward))
                obs, info = next_obs, next_info
                ep_step, ep_return = ep_step + 1, ep_return + float(reward)
                ended = terminated or truncated
                if ended:
                    s.returns_since_eval.append(ep_return)
                    s.episode += 1
                    obs, info = tr.reset()
                    ep_step, ep_return = 0, 0.0

                if t >= cfg.update_after and t % cfg.update_every == 0:
                    tr.update(t)
                # The run ends at --steps, or at the end of episode --episodes if sooner.
                last = t == cfg.steps or (
                    cfg.episodes is not None and ended and s.episode >= cfg.episodes
                )
                if t % cfg.eval_every == 0 or last:
                    row = tr.evaluate(since)
                    since = (t, time.perf_counter())
                    if bar is not None:
                        bar.set_postfix(
                            eval=f"{row['eval_return_mean']:.1f}",
                            sps=f"{row['steps_per_second']:.0f}",
                            refresh=False,
                        )
                if last:
                    break
                # Checkpoints (and stops on a signal) happen only at episode ends, where the
                # next reset is a function of (seed, episode): resuming is then exact.
                if ended and (stop or (next_checkpoint is not None and t >= next_checkpoint)):
                    tr.checkpoint()
                    if stop:
                        raise RunInterrupted(stop[0], t, tr.run)
                    next_checkpoint = (t // every + 1) * every
                if bar is not None and t % 100 == 0:
                    bar.update(100)
            tr.finish()
    finally:
        if bar is not None:
            bar.update(s.step - bar.n)  # the last steps since the last multiple of 100
            bar.close()
        tr.close()
    return tr.run


MEASURE_SECONDS = 10.0
"""How long the learning steps run before the time left is estimated from their rate."""


def _took(seconds: float) -> str:
    if seconds < 60:
        return "under a minute"
    return f"about {seconds / 60:.0f} min" if seconds < 3600 else f"about {seconds / 3600:.1f} h"


class _Progress:
    """The progress bar, and one line with the time left once this machine's rate is
    measured: over the first :data:`MEASURE_SECONDS` of learning steps (the random start
    steps, with no gradient steps, run far faster and say nothing of the rest)."""

    def __init__(self, cfg: TrainConfig, initial: int):
        from tqdm import tqdm

        self.cfg, self._tqdm = cfg, tqdm
        self.bar = tqdm(
            total=cfg.steps, initial=initial, unit="step", dynamic_ncols=True, mininterval=1.0
        )
        self.learning_from = max(cfg.update_after, cfg.start_steps, initial)
        self._since: tuple[int, float] | None = None  # (step, time) learning was first seen
        self._said = False

    @property
    def n(self) -> int:
        return self.bar.n

    def set_postfix(self, **kwargs) -> None:
        self.bar.set_postfix(**kwargs)

    def close(self) -> None:
        self.bar.close()

    def update(self, steps: int) -> None:
        self.bar.update(steps)
        t = self.bar.n
        if self._said or t <= self.learning_from or t >= self.cfg.steps:
            return
        now = time.perf_counter()
        if self._since is None:
            self._since = (t, now)
            return
        step0, time0 = self._since
        if now - time0 >= MEASURE_SECONDS:
            rate = (t - step0) / (now - time0)
            self._tqdm.write(
                f"guidedrl: {rate:.0f} steps/s here over the first {t - step0:,} learning "
                f"steps: {_took((self.cfg.steps - t) / rate)} left",
                file=sys.stderr,
            )
            self._said = True


def _progress_bar(cfg: TrainConfig, initial: int) -> _Progress | None:
    """A progress bar (None with ``--no-progress``), after a line saying what the run is;
    the time it will take follows once this machine's rate is measured (:class:`_Progress`)
    — a run of the default 1,000,000 steps takes hours."""
    if not cfg.progress:
        return None
    left = cfg.steps - initial
    steps = f"{left:,} steps" + (f" (of {cfg.steps:,})" if initial else "")
    sooner = f" or fewer (--episodes {cfg.episodes:,} may end it sooner)" if cfg.episodes else ""
    print(
        f"guidedrl: training {cfg.algo} on {cfg.env} for {steps}{sooner}; the time left "
        "follows once this machine's rate is measured (the bar shows it); --steps sets the "
        "budget",
        file=sys.stderr,
    )
    return _Progress(cfg, initial)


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
    cfg = TrainConfig.from_dict({**without_provenance(data), "out": str(run)})
    return train(cfg, resume=True)

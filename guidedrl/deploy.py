"""Load a trained policy and act with it: :func:`load_policy` (also ``guidedrl.load_policy``).

One object for every algorithm and task — SAC, TD3, the control actor of guided SAC and
asymmetric SAC (the guide and the critics are not deployed), recurrent SAC and TD3, on
POMDP MuJoCo, driving or a user's own environment::

    policy = guidedrl.load_policy("runs/guided")       # a run directory, or its policy file
    env = policy.make_env()                            # the id it was trained on
    obs, info = env.reset(seed=0)
    policy.reset()                                     # an episode starts
    while True:
        action = policy.act(obs)                       # in the environment's units
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
        policy.observe_reward(reward)                  # only recurrent policies read it

Stable-Baselines3's ``predict(observation, state=None, episode_start=None,
deterministic=True) -> (action, state)`` is there too, for one observation or a batch
(a vectorised env), so that evaluation code written for SB3 (``evaluate_policy``) runs
unchanged. ``guidedrl eval``, ``guidedrl eval-driving`` and the training loop's own
evaluations act through this class.

**Memory.** A policy acts on its history (the last H observations and actions) or on a
recurrent state; both live in this object and restart at :meth:`reset` (``predict``:
where ``episode_start`` is true). **Rewards.** A recurrent policy whose encoder reads the
last reward ``r_{t-1}`` (recurrent SAC and TD3 by default) needs it at every step after
the first: pass ``act(obs, reward=r)`` or call :meth:`observe_reward` after the step. It
is never taken as 0: acting without it is a :class:`~guidedrl.errors.GuidedRLError`
that says so. ``predict`` has no reward argument (SB3's has none), so such a policy
needs :meth:`observe_reward` between calls there too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from guidedrl.errors import GuidedRLError
from guidedrl.policy import Policy, RecurrentPolicy

POLICY_FILE = "policy.safetensors"


class DeployedPolicy:
    """A trained actor with its memory: what :func:`load_policy` returns (module docs)."""

    def __init__(self, policy: Policy, env_id: str | None = None, seed: int = 0):
        self.policy = policy
        self.env_id = env_id if env_id is not None else policy.meta.get("env")
        """The id the policy was trained on (``module:id`` for a user's module)."""
        self.algo: str | None = policy.meta.get("algo")
        self.reads_reward = isinstance(policy, RecurrentPolicy) and bool(policy.spec.rew_embed)
        self._rng = np.random.default_rng(seed)  # for predict(deterministic=False)
        self._actors = [policy.actor()]  # one per environment of a batch
        self._owes = [False]  # a reward-reading policy has acted and not been told r
        self.env_module: dict | None = None
        """For a user's ``module:id``: the module's file and hash when the run trained
        (config.json's ``env_module``), named by the error when it cannot be imported."""

    @property
    def obs_dim(self) -> int:
        return self.policy.input.obs_dim

    @property
    def act_dim(self) -> int:
        return self.policy.input.act_dim

    @property
    def last_input(self) -> np.ndarray | None:
        """The input vector the policy last acted on — the history (or state) vector of an
        MLP policy, the step input ``[o_t, a_{t-1}, r_{t-1}]`` of a recurrent one — one
        row per environment after a batched :meth:`predict`: what an exported model
        (``guidedrl export``, ``docs/deploy.md``) is fed to give the same action."""
        return self._stacked("last_input")

    @property
    def last_carry(self) -> np.ndarray | None:
        """A recurrent policy's state before its last step (the exported model's
        ``carry``); None for the others."""
        if not isinstance(self.policy, RecurrentPolicy):
            return None
        return self._stacked("last_carry")

    def _stacked(self, name: str) -> np.ndarray | None:
        values = [getattr(a, name) for a in self._actors]
        if any(v is None for v in values):
            return None
        return values[0].copy() if len(values) == 1 else np.stack(values)

    def __repr__(self) -> str:
        return f"DeployedPolicy({self.algo or 'policy'} on {self.env_id})"

    # --- one environment -------------------------------------------------------------

    def reset(self) -> None:
        """An episode starts: clear the history (or recurrent state)."""
        self._resize(1)
        self._actors[0].reset()
        self._owes[0] = False

    def act(
        self,
        obs: np.ndarray,
        info: dict[str, Any] | None = None,
        reward: float | None = None,
        *,
        deterministic: bool = True,
    ) -> np.ndarray:
        """The action for ``obs`` in the environment's units (bounds applied).

        ``reward`` is the reward of the step that led to ``obs`` (ignored at an episode's
        first step, and by policies that do not read rewards). ``info`` is read only by a
        policy whose input includes the full state (``info["state"]``), which the deployed
        actors of this library never are."""
        self._resize(1)
        if reward is not None:
            self.observe_reward(reward)
        return self._act(0, obs, info, deterministic)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """``act(obs)``: the callable the driving evaluation steps."""
        return self.act(obs)

    def observe_reward(self, reward) -> None:
        """The reward of the last step (one per environment of a batch): the next step's
        ``r_{t-1}`` for a recurrent policy that reads it; ignored by the others."""
        rewards = np.atleast_1d(np.asarray(reward, np.float64))
        if rewards.shape != (len(self._actors),) or not np.all(np.isfinite(rewards)):
            raise GuidedRLError(
                f"observe_reward: expected {len(self._actors)} finite reward(s), got "
                f"{np.asarray(reward).tolist()!r}"
            )
        for i, r in enumerate(rewards):
            self._actors[i].observe_reward(float(r))
            self._owes[i] = False

    # --- Stable-Baselines3's interface ----------------------------------------------

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Stable-Baselines3's ``predict``: the action(s) for one observation
        (``(obs_dim,)``) or a batch (``(n_envs, obs_dim)``), and ``None`` for the state,
        which this object keeps itself (its history or recurrent state per environment).
        ``episode_start`` (one flag per environment, as SB3's ``evaluate_policy`` passes
        it) restarts that memory where true; a batch of another size starts afresh.
        ``deterministic=False`` samples the actor's exploration action."""
        if state is not None:
            raise GuidedRLError(
                "predict: state must be None (a guidedrl policy keeps its history or "
                "recurrent state itself; it restarts where episode_start is true)"
            )
        obs = np.asarray(observation)
        batched = obs.ndim == 2
        batch = obs if batched else obs[None]
        if obs.ndim not in (1, 2) or batch.shape[1:] != (self.obs_dim,):
            raise GuidedRLError(
                f"predict: expected an observation of shape ({self.obs_dim},) or "
                f"(n_envs, {self.obs_dim}), got {obs.shape}"
            )
        if len(batch) != len(self._actors):
            self._resize(len(batch), fresh=True)
        if episode_start is not None:
            starts = np.atleast_1d(np.asarray(episode_start, bool))
            if starts.shape != (len(batch),):
                raise GuidedRLError(
                    f"predict: episode_start has shape {starts.shape}, expected ({len(batch)},)"
                )
            for i in np.flatnonzero(starts):
                self._actors[i].reset()
                self._owes[i] = False
        actions = np.stack([self._act(i, o, None, deterministic) for i, o in enumerate(batch)])
        return (actions if batched else actions[0]), None

    # --- environments ----------------------------------------------------------------

    def make_env(self, **kwargs):
        """``guidedrl.make(env_id, **kwargs)`` of the id the policy was trained on."""
        if not self.env_id:
            raise GuidedRLError("this policy does not record its environment id")
        from guidedrl.envs import make
        from guidedrl.envs.making import module_hint

        try:
            return make(self.env_id, **kwargs)
        except GuidedRLError as e:
            if "cannot import module" not in str(e):
                raise
            raise type(e)(f"{e}{module_hint(self.env_module)}") from None

    # --- internals -------------------------------------------------------------------

    def _resize(self, n: int, fresh: bool = False) -> None:
        if fresh or len(self._actors) != n:
            self._actors = [self.policy.actor() for _ in range(n)]
            self._owes = [False] * n

    def _act(self, i: int, obs, info, deterministic: bool) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        if obs.shape != (self.obs_dim,):
            raise GuidedRLError(
                f"expected an observation of shape ({self.obs_dim},), got {obs.shape}"
            )
        if not np.all(np.isfinite(obs)):
            raise GuidedRLError(f"the observation has non-finite entries: {obs.tolist()}")
        if self._owes[i]:
            raise GuidedRLError(
                "this recurrent policy reads the last reward r_{t-1}: pass act(obs, "
                "reward=r) or call observe_reward(r) after each step (it is never taken as 0)"
            )
        actor = self._actors[i]
        if self.policy.input.source.reads_state and not (info and "state" in info):
            raise GuidedRLError('this policy reads the full state: pass info with "state"')
        if deterministic:
            a = actor.act(obs, info or {})
        else:
            a = actor.explore(obs, info or {}, self._rng)
            actor.push(obs, a)
        self._owes[i] = self.reads_reward
        return self.policy.to_env(a)


def load_policy(path: str | Path, seed: int = 0) -> DeployedPolicy:
    """The deployable policy of a run directory (its ``policy.safetensors``, written when
    the run finishes) or of a policy file; ``seed`` seeds ``predict(deterministic=False)``.
    A missing, foreign or corrupt file is one :class:`~guidedrl.errors.PolicyFileError`.
    """
    path = Path(path)
    if path.is_dir():
        file = path / POLICY_FILE
        if not file.is_file():
            raise GuidedRLError(
                f"{path} has no {POLICY_FILE}: not a run directory, or the run has not "
                "finished (resume it with guidedrl train --resume)"
            )
        path = file
    policy = Policy.load(path)
    env_id = policy.meta.get("env")
    config = path.parent / "config.json"
    saved = {}
    if config.is_file():
        import json

        try:
            saved = json.loads(config.read_text())
        except (OSError, ValueError):  # the policy file is what counts here
            saved = {}
    if env_id is None:
        env_id = saved.get("env")
    deployed = DeployedPolicy(policy, env_id, seed)
    deployed.env_module = saved.get("env_module")
    return deployed


__all__ = ["DeployedPolicy", "load_policy"]

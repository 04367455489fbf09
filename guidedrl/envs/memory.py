"""A memory diagnostic: the cue is shown at the first step only, the reward asks for it
at the last (a T-maze in one dimension, after Bakker 2001).

``guidedrl/CueMemory-v0``: each episode draws a cue ``c`` in {-1, +1}. The observation is
``[c, 0]`` at step 0 and ``[0, t / (T - 1)]`` at steps ``t = 1 .. T-1`` (the clock is seen,
the cue is not); the one action ``a`` in [-1, 1] matters only at the last step, which pays
``c * a``. A policy that remembers the cue earns 1 per episode; a reactive one, which sees
the same last observation whatever the cue, earns 0 in expectation. ``info["state"]`` is
``[c, t / (T - 1)]``: the privileged state holds the cue at every step.

>>> env = CueMemoryEnv(length=3)
>>> obs, info = env.reset(seed=0)
>>> bool(obs[0] == info["state"][0]), obs[1]
(True, 0.0)
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

MEMORY_ID = "guidedrl/CueMemory-v0"


class CueMemoryEnv(gym.Env[np.ndarray, np.ndarray]):
    metadata = {"render_modes": []}

    def __init__(self, length: int = 5):
        if not isinstance(length, int) or length < 2:
            raise ValueError(f"length must be an integer >= 2, got {length!r}")
        self.length = length
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._cue, self._t = 0.0, 0

    def _clock(self) -> float:
        return self._t / (self.length - 1)

    def _out(self) -> tuple[np.ndarray, dict]:
        cue_seen = self._cue if self._t == 0 else 0.0
        obs = np.array([cue_seen, self._clock()], np.float32)
        return obs, {"state": np.array([self._cue, self._clock()], np.float32)}

    def reset(self, *, seed: int | None = None, options=None):
        super().reset(seed=seed)
        self._cue = float(self.np_random.choice([-1.0, 1.0]))
        self._t = 0
        return self._out()

    def step(self, action):
        a = float(np.clip(np.asarray(action, np.float64).reshape(-1)[0], -1.0, 1.0))
        if not np.isfinite(a):
            raise ValueError(f"action contains NaN or infinity: {action!r}")
        last = self._t == self.length - 1
        reward = self._cue * a if last else 0.0
        self._t += 1
        obs, info = self._out() if not last else (np.zeros(2, np.float32), {})
        if last:
            info = {"state": np.array([self._cue, 1.0], np.float32)}
        return obs, reward, last, False, info


def register_memory_task() -> None:
    if MEMORY_ID not in gym.registry:
        gym.register(id=MEMORY_ID, entry_point="guidedrl.envs.memory:CueMemoryEnv")

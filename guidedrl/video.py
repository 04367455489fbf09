"""Frames of an episode and a GIF of them, for any environment that renders RGB arrays
(``render_mode="rgb_array"``: the MuJoCo tasks through MuJoCo's offscreen renderer, the
driving task through its own NumPy rasteriser). ``guidedrl video`` and ``guidedrl
drive-video`` record with them: what a trained policy does, not only its return."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from guidedrl.errors import GuidedRLError


def check_gif_path(path: str) -> None:
    """A command's ``--out`` must name a GIF: refused in one line before any work."""
    if not path.endswith(".gif"):
        raise GuidedRLError(f"--out must name a .gif file, got {path!r}")


def episode_frames(
    env: Any,
    policy: Callable[[np.ndarray], Any],
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int | None = None,
    every: int = 1,
) -> tuple[list[np.ndarray], dict[str, Any]]:
    """One episode of ``env`` (made with ``render_mode="rgb_array"``), reset with ``seed``
    and ``options`` and driven by ``policy`` until it ends or ``max_steps``: every
    ``every``-th frame (the first and the last always), and the info of its last step
    (or of the reset) with ``return`` and ``steps`` added."""
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError(
            f"record_gif needs an environment made with render_mode='rgb_array', "
            f"got render_mode={getattr(env, 'render_mode', None)!r}"
        )
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset"):  # a policy with a history starts the episode empty
        policy.reset()
    observe_reward = getattr(policy, "observe_reward", None)  # recurrent: r_{t-1} is an input
    frames = [env.render()]
    steps, done, total = 0, False, 0.0
    while not done and (max_steps is None or steps < max_steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        if observe_reward is not None:
            observe_reward(float(reward))
        total += float(reward)
        steps += 1
        done = terminated or truncated
        if steps % every == 0 or done or steps == max_steps:
            frames.append(env.render())
    return frames, {**info, "return": total, "steps": steps}


def write_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float | None = None) -> int:
    """Save ``(H, W, 3)`` uint8 frames as a looping GIF at ``fps`` (default 10); return
    the frame count."""
    fps = 10.0 if fps is None else float(fps)
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps!r}")
    if not frames:
        raise ValueError("record_gif got no frames")
    shape = np.shape(frames[0])
    for i, f in enumerate(frames):
        a = np.asarray(f)
        if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3 or a.shape != shape:
            raise ValueError(
                f"frame {i} must be an (H, W, 3) uint8 array like frame 0 {shape}, "
                f"got {a.dtype} {a.shape}"
            )
    images = [Image.fromarray(np.asarray(f)) for f in frames]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # GIF delays are in hundredths of a second; Pillow takes milliseconds.
    duration = max(20, int(round(100.0 / fps)) * 10)
    images[0].save(path, save_all=True, append_images=images[1:], duration=duration, loop=0)
    return len(images)

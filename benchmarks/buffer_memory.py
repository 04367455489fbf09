"""Resident memory of a full 1,000,000-transition replay buffer.

guidedrl/POMDP-HalfCheetah-v4 sizes (obs 17, state 17, action 6) with history H = 4,
filled completely so every page is resident. Prints the RSS increase and, for
comparison, what storing stacked histories (h_t and h_{t+1}) instead would take.
Target: <= 400 MB.

    python benchmarks/buffer_memory.py
"""

from __future__ import annotations

import numpy as np
import psutil

from guidedrl.history import HistorySpec
from guidedrl.training.buffer import ReplayBuffer

N, OBS, STATE, ACT, H = 1_000_000, 17, 17, 6, 4


def main() -> None:
    proc = psutil.Process()
    before = proc.memory_info().rss
    spec = HistorySpec(OBS, ACT, H, True)
    buf = ReplayBuffer(N, OBS, STATE, ACT, spec)
    rng = np.random.default_rng(0)
    chunk = 100_000
    for start in range(0, N, chunk):  # fill in bulk: the layout is what we measure
        sl = slice(start, start + chunk)
        for arr in (buf.obs, buf.next_obs, buf.state, buf.next_state, buf.action):
            arr[sl] = rng.standard_normal((chunk, arr.shape[1]), dtype=np.float32)
        buf.reward[sl] = 1.0
        buf.terminated[sl] = 0.0
        buf.episode_step[sl] = np.arange(chunk) % 1000
        buf.time[sl] = np.arange(start, start + chunk)
    buf.size = N
    rss = proc.memory_info().rss - before
    b = buf.sample(rng, 100, 50)
    assert b.history.shape == (50, 100, spec.dim)
    stacked = N * 4 * (2 * spec.dim + 2 * STATE + ACT + 2)
    print(
        f"buffer arrays: {buf.nbytes / 1e6:.0f} MB; resident increase: {rss / 1e6:.0f} MB "
        f"(target <= 400 MB)"
    )
    print(
        f"storing stacked histories instead: {stacked / 1e6:.0f} MB ({stacked / buf.nbytes:.1f}x)"
    )


if __name__ == "__main__":
    main()

"""Replay buffer: one copy per step, histories by index, no leaks, wrap-around."""

import numpy as np

from guidedrl.history import HistorySpec, HistoryTracker
from guidedrl.training.buffer import ReplayBuffer


def fill(buf, episodes):
    """Store episodes of given lengths; obs value = global step, action = step / 100."""
    t = 0
    for length in episodes:
        for k in range(length):
            last = k == length - 1
            buf.add([t], [t + 0.5], [t / 100], float(t), last, [t + 1], [t + 1.5], k)
            t += 1
    return t


def test_histories_stop_at_episode_start():
    buf = ReplayBuffer(100, 1, 1, 1, HistorySpec(1, 1, 3, True))
    fill(buf, [2, 5])
    h, h_next = buf.histories(np.array([0, 1, 2, 3, 6]))
    slots = h[:, :9].reshape(5, 3, 3)
    # step 0: first of its episode -> all padding
    assert np.all(slots[0] == 0) and h[0, -1] == 0
    # step 1: one real past step (t=0) in the newest slot
    np.testing.assert_allclose(slots[1, 2], [0, 0.0, 1])
    assert np.all(slots[1, :2] == 0)
    # step 2 starts episode 2: nothing from episode 1 leaks in
    assert np.all(slots[2] == 0) and h[2, -1] == 2
    # step 3: (o2, a2)
    np.testing.assert_allclose(slots[3, 2], [2, 0.02, 1])
    # step 6: the last of episode 2 sees steps 3, 4, 5, oldest first
    np.testing.assert_allclose(slots[4], [[3, 0.03, 1], [4, 0.04, 1], [5, 0.05, 1]])
    # h_{t+1} of step 6 sees 4, 5, 6 and ends in next_obs 7
    np.testing.assert_allclose(
        h_next[4, :9].reshape(3, 3), [[4, 0.04, 1], [5, 0.05, 1], [6, 0.06, 1]]
    )
    assert h_next[4, -1] == 7


def test_wrap_around_never_reads_overwritten_steps():
    buf = ReplayBuffer(8, 1, 1, 1, HistorySpec(1, 1, 2, True))
    fill(buf, [11])  # one long episode, 3 steps overwritten
    assert buf.size == 8 and buf.ptr == 3
    # slot 3 holds t=3, the oldest kept; its past (t=1, 2) was overwritten by t=9, 10.
    h, _ = buf.histories(np.array([3, 4, 5, 0]))
    slots = h[:, :6].reshape(4, 2, 3)
    assert np.all(slots[0] == 0)  # t=3: nothing valid
    np.testing.assert_allclose(slots[1], [[0, 0, 0], [3, 0.03, 1]])  # t=4 sees t=3 only
    np.testing.assert_allclose(slots[2], [[3, 0.03, 1], [4, 0.04, 1]])  # t=5
    np.testing.assert_allclose(slots[3], [[6, 0.06, 1], [7, 0.07, 1]])  # slot 0 holds t=8
    assert h[3, -1] == 8


def test_termination_kept_apart_from_truncation():
    buf = ReplayBuffer(10, 1, 1, 1, HistorySpec(1, 1, 0))
    buf.add([0], [0], [0], 1.0, False, [1], [1], 0)  # truncated: not terminal
    buf.add([1], [1], [0], 1.0, True, [2], [2], 0)
    b = buf.gather(np.array([0, 1]))
    np.testing.assert_array_equal(b.terminated, [0.0, 1.0])
    np.testing.assert_array_equal(b.next_history[:, 0], [1, 2])
    np.testing.assert_array_equal(b.state[:, 0], [0, 1])
    np.testing.assert_array_equal(b.next_state[:, 0], [1, 2])


def test_buffer_history_matches_online_tracker():
    spec = HistorySpec(2, 1, 4, True)
    buf = ReplayBuffer(50, 2, 2, 1, spec)
    tracker = HistoryTracker(spec)
    rng = np.random.default_rng(0)
    online = []
    for k in range(12):
        if k in (0, 7):
            tracker.reset()
            ep = 0
        o, a = rng.standard_normal(2), rng.uniform(-1, 1, 1)
        online.append(tracker.input(o))
        buf.add(o, o, a, 0.0, False, o + 1, o + 1, ep)
        tracker.push(o, a)
        ep += 1
    h, _ = buf.histories(np.arange(12))
    np.testing.assert_allclose(h, np.stack(online), rtol=0, atol=1e-7)


def test_sample_shapes_and_copies():
    buf = ReplayBuffer(100, 3, 5, 2, HistorySpec(3, 2, 4, True))
    for k in range(30):
        buf.add(np.ones(3) * k, np.ones(5), np.zeros(2), 0.0, False, np.ones(3), np.ones(5), k)
    b = buf.sample(np.random.default_rng(0), batch_size=16, num_batches=7)
    assert b.history.shape == (7, 16, 4 * 6 + 3) and b.next_history.shape == b.history.shape
    assert b.state.shape == (7, 16, 5) and b.action.shape == (7, 16, 2)
    assert b.reward.shape == (7, 16) and b.history.dtype == np.float32
    assert not np.shares_memory(b.state, buf.state)
    assert np.all(b.history.max(axis=-1) < 30)  # only stored steps are sampled


def test_memory_of_a_million_halfcheetah_steps_is_under_400mb():
    buf = ReplayBuffer(1_000_000, 17, 17, 6, HistorySpec(17, 6, 4, True))
    assert buf.nbytes <= 400 * 2**20

"""The training loop: reproducibility, learning, and the saved policy."""

import csv
import os

import numpy as np
import pytest

from guidedrl.config import SACConfig, TrainConfig
from guidedrl.inputs import Source
from guidedrl.policy import Policy
from guidedrl.training import train
from guidedrl.training.logger import MACHINE_COLUMNS


def rows(run):
    with open(run / "progress.csv", newline="") as f:
        return list(csv.DictReader(f))


def without_timing(rs):
    return [{k: v for k, v in r.items() if k not in MACHINE_COLUMNS} for r in rs]


@pytest.mark.parametrize("algo,history", [("sac", 2), ("td3", 0)])
def test_same_seed_same_progress(small, algo, history):
    def go(name, seed=0):
        cfg = small(
            name,
            algo=algo,
            steps=1500,
            seed=seed,
            history=history,
            start_steps=500,
            update_after=500,
            eval_every=500,
            eval_episodes=2,
            hidden_sizes=(32, 32),
            keep_checkpoints=True,
        )
        return train(cfg)

    run_a, run_b = go("a"), go("b")
    a, b = rows(run_a), rows(run_b)
    assert len(a) == 3
    assert without_timing(a) == without_timing(b)  # every digit of every column
    # ... and the same files, byte for byte: the policy, and the last checkpoint's agent
    policy = (run_a / "policy.safetensors").read_bytes()
    assert policy == (run_b / "policy.safetensors").read_bytes()
    ckpt_a, ckpt_b = (sorted((r / "checkpoints").glob("step-*"))[-1] for r in (run_a, run_b))
    assert ckpt_a.name == ckpt_b.name == "step-0000001500"
    assert (ckpt_a / "agent.safetensors").read_bytes() == (
        ckpt_b / "agent.safetensors"
    ).read_bytes()
    c = go("c", seed=1)
    assert without_timing(a) != without_timing(rows(c))


def pendulum(small, name, **fields):
    """Pendulum-v1 at the default network size, learning from step 1,000."""
    base = dict(env="Pendulum-v1", start_steps=2_000, update_after=1_000, hidden_sizes=(256, 256))
    return small(name, **{**base, **fields})


@pytest.mark.slow
def test_sac_learns_pendulum_within_15000_steps(small):
    cfg = pendulum(small, "run", steps=15_000, seed=0, eval_every=5_000, eval_episodes=10)
    run = train(cfg)
    final = float(rows(run)[-1]["eval_return_mean"])
    assert final > -400, f"final evaluation return {final}"
    # The saved policy is the trained one: reloading it reproduces a good return.
    from guidedrl.training import make_env
    from guidedrl.training.evaluation import evaluate

    policy = Policy.load(run / "policy.safetensors")
    result = evaluate(policy, make_env(cfg), [100 + i for i in range(5)])
    assert result.mean > -400


@pytest.mark.slow
def test_sac_with_tuned_alpha_and_td3_learn_pendulum(small):
    for name, kw in (
        ("sac-tuned", dict(algo="sac", sac=SACConfig(tune_alpha=True))),
        ("td3", dict(algo="td3")),
    ):
        cfg = pendulum(small, name, steps=12_000, seed=1, eval_every=6_000, eval_episodes=5, **kw)
        final = float(rows(train(cfg))[-1]["eval_return_mean"])
        assert final > -400, f"{name}: final evaluation return {final}"


def test_policy_input_state_uses_privileged_state(small):
    # The driving task's observation (10 wide) and state (9 wide) differ, so the input
    # width tells which one the policy reads.
    cfg = small(env="guidedrl/PedestrianCrossing-PO-v0", policy_input="state")
    policy = Policy.load(train(cfg) / "policy.safetensors")
    assert policy.input.source is Source.STATE
    assert policy.input.obs_dim == 10 and policy.input.state_dim == 9
    assert policy.params["hidden_0.kernel"].shape == (9, 16)


def test_saved_policy_round_trip_and_refusals(tmp_path, small):
    cfg = small(steps=200, history=4, eval_every=200)
    path = train(cfg) / "policy.safetensors"
    p = Policy.load(path)
    assert p.meta["algo"] == "sac" and p.meta["env"] == "guidedrl/POMDP-Hopper-v4"
    assert p.input.history == 4 and p.params["hidden_0.kernel"].shape == (4 * 15 + 11, 16)
    x = np.zeros(4 * 15 + 11, np.float32)
    np.testing.assert_array_equal(Policy.load(path).act(x), p.act(x))

    from guidedrl.errors import PolicyFileError

    data = path.read_bytes()
    (tmp_path / "trunc.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(PolicyFileError, match="trunc.safetensors"):
        Policy.load(tmp_path / "trunc.safetensors")
    # A pickle renamed to .safetensors is refused without being unpickled.
    import pickle

    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    (tmp_path / "evil.safetensors").write_bytes(pickle.dumps(Payload()))
    with pytest.raises(PolicyFileError, match="evil.safetensors"):
        Policy.load(tmp_path / "evil.safetensors")
    assert not marker.exists()
    # A valid safetensors file that is not a guidedrl policy.
    from safetensors.numpy import save_file

    save_file({"w": np.zeros(3, np.float32)}, str(tmp_path / "other.safetensors"))
    with pytest.raises(PolicyFileError, match="not a guidedrl policy"):
        Policy.load(tmp_path / "other.safetensors")


def test_episode_budget_ends_the_run_at_an_episode_end(tmp_path, small):
    cfg = small("r", env="Pendulum-v1", steps=5000, episodes=3, eval_every=250, hidden_sizes=(8,))
    rs = rows(train(cfg))
    assert [int(r["step"]) for r in rs] == [250, 500, 600]  # Pendulum: 200-step episodes
    assert int(rs[-1]["episodes"]) == 3
    assert (tmp_path / "r" / "policy.safetensors").is_file()
    assert TrainConfig(env="guidedrl/PedestrianCrossing-PO-v0").episodes == 10_000
    assert TrainConfig(env="guidedrl/POMDP-Hopper-v4").episodes is None


@pytest.mark.parametrize("name", ["guided-sac-hopper-0.1.0", "td3-hopper-0.2.0"])
def test_policies_written_by_earlier_versions_still_load_and_act(name):
    """Policy files that guidedrl 0.1.0 and 0.2.0 wrote (sources spelt ``observation``, the
    metadata's old keys) load, read the history, and act exactly as their own parameters
    say. They are results/pomdp's Hopper PO seed-0 files as those versions committed them,
    kept in tests/legacy/ since issue 44's refresh retrains such runs at the current code."""
    from pathlib import Path

    path = Path(__file__).resolve().parent / "legacy" / f"{name}.safetensors"
    policy = Policy.load(path)
    assert policy.input.source is Source.HISTORY
    x = np.linspace(-1, 1, policy.input.dim).astype(np.float32)
    h = x
    for i in range(len(policy._hidden)):
        h = np.maximum(
            h @ policy.params[f"hidden_{i}.kernel"] + policy.params[f"hidden_{i}.bias"], 0
        )
    head = "mean" if policy.kind == "gaussian" else "out"
    expect = np.tanh(h @ policy.params[f"{head}.kernel"] + policy.params[f"{head}.bias"])
    np.testing.assert_allclose(policy.act(x), expect, rtol=1e-6)


CLAIM = """
import json, os, sys
from guidedrl.runtime import claim_cpu
cpu = claim_cpu(sys.argv[1])
print(json.dumps([cpu, sorted(os.sched_getaffinity(0))]), flush=True)
sys.stdin.readline()  # held until the test lets go
"""


@pytest.mark.skipif(
    not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="needs a machine with two CPUs or more",
)
def test_each_run_takes_a_cpu_of_its_own_while_one_is_free(tmp_path):
    """claim_cpu: runs started at once hold distinct CPUs (each pinned to its own); once
    every CPU is held, a further run is pinned nowhere; GUIDEDRL_CLAIM_CPU=0 opts out;
    a CPU whose run ended is free again."""
    import json
    import subprocess
    import sys

    n = len(os.sched_getaffinity(0))

    def start(env=None):
        return subprocess.Popen(
            [sys.executable, "-c", CLAIM, str(tmp_path)], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True, env={**os.environ, **(env or {})},
        )  # fmt: skip

    def claimed(proc):  # what the process holds; then it ends
        got = json.loads(proc.stdout.readline())
        proc.communicate("")
        return got

    procs = [start() for _ in range(n + 1)]
    got = [json.loads(p.stdout.readline()) for p in procs]  # all of them hold theirs
    for p in procs:
        p.communicate("")
    held = [cpu for cpu, _ in got if cpu is not None]
    assert sorted(held) == sorted(os.sched_getaffinity(0))  # each CPU once
    assert all(where == [cpu] for cpu, where in got if cpu is not None)
    (unpinned,) = [where for cpu, where in got if cpu is None]
    assert len(unpinned) == n
    assert claimed(start({"GUIDEDRL_CLAIM_CPU": "0"})) == [None, sorted(os.sched_getaffinity(0))]
    assert claimed(start())[0] is not None  # every earlier run has ended: their CPUs are free

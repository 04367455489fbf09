"""Never lose a run: SIGKILL at any moment + --resume == the uninterrupted run."""

import csv
import os
import pickle
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from guidedrl.training.logger import MACHINE_COLUMNS

ARGS = [
    "train",
    "--env",
    "Pendulum-v1",
    "--steps",
    "2000",
    "--buffer-size",  # smaller than the run: the ring wraps between checkpoints
    "700",
    "--checkpoint-every",
    "400",
    "--eval-every",
    "500",
    "--eval-episodes",
    "2",
    "--start-steps",
    "300",
    "--update-after",
    "300",
    "--hidden-sizes",
    "32",
    "32",
    "--no-progress",
    "--seed",
    "4",
]


from conftest import guidedrl_cli as cli  # noqa: E402


def start(out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "guidedrl", *ARGS, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


def checkpoints(out: Path) -> list[Path]:
    root = out / "checkpoints"
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if (p / "manifest.json").is_file())


def wait_for(pred, proc, timeout=300):
    t0 = time.time()
    while not pred():
        assert proc.poll() is None, "run finished before the kill point"
        assert time.time() - t0 < timeout
        time.sleep(0.05)


def rows(out: Path):
    with open(out / "progress.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in MACHINE_COLUMNS} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "run"
    r = cli(*ARGS, "--out", str(out))
    assert r.returncode == 0, r.stderr
    return rows(out)


def newest_step(out: Path) -> int:
    found = checkpoints(out)
    return int(found[-1].name.removeprefix("step-")) if found else 0


@pytest.mark.parametrize("kill_point", ["first-checkpoint", "second-checkpoint", "random"])
def test_sigkill_then_resume_reproduces_progress(tmp_path, reference, kill_point):
    out = tmp_path / "run"
    proc = start(out)
    if kill_point == "first-checkpoint":
        wait_for(lambda: newest_step(out) >= 400, proc)
    elif kill_point == "second-checkpoint":
        wait_for(lambda: newest_step(out) >= 800, proc)
    else:  # somewhere between checkpoints, mid-episode, mid-update
        rng = random.Random()
        threshold = rng.choice([400, 800, 1200])
        wait_for(lambda: newest_step(out) >= threshold, proc)
        time.sleep(rng.uniform(0.0, 0.4))
        assert proc.poll() is None, "run finished before the kill point"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / "policy.safetensors").exists()
    r = cli("train", "--resume", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert rows(out) == reference


def test_td3_resumes_exactly_from_a_checkpoint_mid_run(small, tmp_path):
    """TD3 (a delayed actor, target-policy and exploration noise) resumed from its first
    checkpoint equals the uninterrupted run, on a POMDP task with a history (the cluster
    tests resume SAC only)."""
    from conftest import resumed_from_first_checkpoint

    from guidedrl.training import train

    cfg = small("whole", algo="td3", history=2, steps=800, eval_every=400, checkpoint_every=300,
                keep_checkpoints=True)  # fmt: skip
    whole = train(cfg)
    assert rows(resumed_from_first_checkpoint(whole, tmp_path / "cut")) == rows(whole)


def test_checkpoint_killed_mid_write_or_truncated_falls_back(tmp_path, reference):
    out = tmp_path / "run"
    proc = start(out)
    wait_for(lambda: len(checkpoints(out)) >= 2, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    older, newest = checkpoints(out)[-2:]
    # The buffer chunk only the newest uses is truncated at a random byte: the newest
    # checkpoint must be refused and the older one used.
    import json

    chunk = json.loads((newest / "manifest.json").read_text())["buffer_chunks"][-1]["file"]
    buf = out / "checkpoints" / "buffer" / chunk
    data = buf.read_bytes()
    buf.write_bytes(data[: random.Random(1).randrange(1, len(data))])
    # A checkpoint whose write was interrupted before its manifest: ignored too.
    (out / "checkpoints" / "step-9999999999").mkdir()
    (out / "checkpoints" / "step-9999999999" / "agent.safetensors").write_bytes(b"\0" * 10)
    r = cli("train", "--resume", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "truncated or modified" in r.stderr
    assert rows(out) == reference


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_sigint_sigterm_checkpoint_and_exit(tmp_path, reference, sig, code):
    out = tmp_path / "run"
    proc = start(out)
    wait_for(lambda: len(checkpoints(out)) >= 1, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    last = err.decode().strip().splitlines()[-1]
    assert "checkpoint written" in last and f"guidedrl train --resume {out}" in last
    r = cli("train", "--resume", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert rows(out) == reference


def test_resume_refuses_finished_and_foreign_runs(tmp_path):
    r = cli("train", "--resume", str(tmp_path))
    assert r.returncode == 2 and "no config.json" in r.stderr
    r = cli("train", "--resume", str(tmp_path), "--steps", "10")
    assert r.returncode == 2 and "drop --steps" in r.stderr


def test_pickle_disguised_as_checkpoint_is_not_executed(tmp_path):
    import jax

    from guidedrl.algos import make_algorithm
    from guidedrl.config import TrainConfig
    from guidedrl.errors import PolicyFileError
    from guidedrl.training.checkpoint import check_run_checkpoint, load_agent

    marker = tmp_path / "side-effect"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    evil = tmp_path / "agent.safetensors"
    evil.write_bytes(pickle.dumps(Payload()))
    algo = make_algorithm(TrainConfig(env="Pendulum-v1", hidden_sizes=(8,)), 1)
    with pytest.raises(PolicyFileError, match="not a valid safetensors"):
        load_agent(evil, algo.init(jax.random.key(0), 3, 3))
    (tmp_path / "manifest.json").write_text('{"format": "guidedrl-run-checkpoint"}')
    with pytest.raises(PolicyFileError):
        check_run_checkpoint(tmp_path)
    assert not marker.exists()


def test_a_checkpoint_missing_a_file_is_named_and_skipped_and_buffer_is_no_checkpoint(
    tmp_path,
):
    """A work tree recovered without its ignored files keeps manifests whose agent file is
    gone: the resume says which file is missing, falls back to the older checkpoint, and
    does not take ``checkpoints/buffer/`` (the chunks) for a checkpoint."""
    import json

    from guidedrl.training.checkpoint import (
        RUN_CHECKPOINT_FORMAT,
        RUN_CHECKPOINT_VERSION,
        latest_run_checkpoint,
    )

    root = tmp_path / "checkpoints"
    (root / "buffer").mkdir(parents=True)
    head = {"format": RUN_CHECKPOINT_FORMAT, "format_version": RUN_CHECKPOINT_VERSION}
    for step, files in ((1, {}), (2, {"agent.safetensors": {"bytes": 8, "sha256": "0"}})):
        (root / f"step-{step:010d}").mkdir()
        manifest = head | {"step": step, "files": files, "buffer_chunks": []}
        (root / f"step-{step:010d}" / "manifest.json").write_text(json.dumps(manifest))
    said = []
    ckpt, manifest = latest_run_checkpoint(tmp_path, said.append)
    assert (ckpt.name, manifest["step"]) == ("step-0000000001", 1)
    assert len(said) == 1 and "agent.safetensors is missing" in said[0], said


def test_checkpoint_keeps_the_prng_a_run_started_with(tmp_path):
    """A checkpoint's keys come back in their own PRNG implementation (recorded, or told
    apart by shape in files that predate the record), not the template's."""
    import jax
    import numpy as np
    from safetensors import safe_open
    from safetensors.numpy import load_file, save_file

    from guidedrl.errors import PolicyFileError
    from guidedrl.training.checkpoint import load_agent, save_agent

    saved = {"w": jax.numpy.ones(3), "key": jax.random.key(7, impl="threefry2x32")}
    template = {"w": jax.numpy.zeros(3), "key": jax.random.key(0, impl="rbg")}
    path = tmp_path / "agent.safetensors"
    save_agent(path, saved, {"x": 1})
    agent, meta = load_agent(path, template)
    assert meta == {"x": 1} and str(jax.random.key_impl(agent["key"])) == "threefry2x32"
    np.testing.assert_array_equal(
        jax.random.key_data(agent["key"]), jax.random.key_data(saved["key"])
    )

    with safe_open(str(path), framework="numpy") as f:
        metadata = dict(f.metadata())
    old = tmp_path / "old.safetensors"  # as written before key_impls existed
    save_file(
        load_file(str(path)),
        str(old),
        metadata={k: v for k, v in metadata.items() if k != "key_impls"},
    )
    assert str(jax.random.key_impl(load_agent(old, template)[0]["key"])) == "threefry2x32"

    bad = tmp_path / "bad.safetensors"
    save_file(load_file(str(path)), str(bad), metadata={**metadata, "key_impls": '{"key": "nope"}'})
    with pytest.raises(PolicyFileError, match="unknown PRNG 'nope'"):
        load_agent(bad, template)


def test_checkpoints_of_0_2_are_recognised_by_their_fingerprint():
    """0.2 hashed checkpoint_every and threads and had no recurrent section or
    tune_alpha_from; its checkpoints still resume (these fingerprints were computed by
    guidedrl 0.2)."""
    from guidedrl.config import SACConfig, TrainConfig

    old = TrainConfig(env="Pendulum-v1", checkpoint_every=400)
    assert old.same_results_as("b2e5ab454d660a87")
    guided = TrainConfig(algo="guided-sac", sac=SACConfig(tune_alpha=True), threads=2)
    assert guided.same_results_as("4480772aa99351eb")
    assert not TrainConfig(env="Pendulum-v1", seed=1).same_results_as("b2e5ab454d660a87")


def test_fields_added_since_0_4_leave_older_fingerprints_alone():
    """A field added later (ADDED_SINCE_0_4) is left out of the fingerprint at its
    default, so 0.4.0's checkpoints still resume (fingerprints computed by guidedrl
    0.4.0), and setting it makes another run."""
    from guidedrl.config import SACConfig, TrainConfig

    assert TrainConfig(env="Pendulum-v1").same_results_as("41d9cb87b48dfdac")
    recurrent = TrainConfig(algo="recurrent-sac", env="Pendulum-v1", sac=SACConfig(tune_alpha=True))
    assert recurrent.same_results_as("8508a20f181aa7b1")
    sac = SACConfig(tune_alpha=True, tune_alpha_from="start-steps")
    guided = TrainConfig(algo="guided-sac", sac=sac)
    assert guided.same_results_as("6074e684e2d50a73")
    half = TrainConfig(algo="guided-sac", sac=SACConfig(target_entropy_scale=0.5))
    assert half.fingerprint() != TrainConfig(algo="guided-sac").fingerprint()


def test_checkpoints_of_0_5_are_recognised_by_their_fingerprint():
    """0.5.0's hash-only checkpoints of configs that set a field added since 0.4 (TGRL,
    a target-entropy scale) still resume (fingerprints computed by guidedrl 0.5.0)."""
    from guidedrl.config import GuidedSACConfig, SACConfig, TrainConfig

    assert TrainConfig(algo="guided-sac", guided=GuidedSACConfig(tgrl=True)).same_results_as(
        "f1842d08fd3695ce"
    )
    half = SACConfig(tune_alpha=True, target_entropy_scale=0.5)
    assert TrainConfig(algo="sac", sac=half).same_results_as("bc2b24cb9d16a361")
    other = SACConfig(tune_alpha=True, target_entropy_scale=0.6)
    assert not TrainConfig(algo="sac", sac=other).same_results_as("bc2b24cb9d16a361")


def test_a_checkpoints_record_is_compared_field_by_field_with_declared_defaults():
    """Since 0.6 a checkpoint records its results dict: a field the record lacks (added
    to guidedrl since) matches at its declared default and nowhere else, so no list of
    new fields is kept by hand; a changed field is named."""
    import json

    from guidedrl.config import GuidedSACConfig, TrainConfig

    cfg = TrainConfig(algo="guided-sac", guided=GuidedSACConfig(tgrl=True))
    record = json.loads(json.dumps(cfg.results_dict()))
    assert cfg.differences_from(record) == []
    older = {
        **record,
        "guided": {k: v for k, v in record["guided"].items() if k != "advisor_kappa"},
    }
    del older["batch_size"]
    assert cfg.differences_from(older) == []  # both absent, both at their defaults
    kappa = TrainConfig(algo="guided-sac", guided=GuidedSACConfig(tgrl=True, advisor_kappa=5.0))
    assert kappa.differences_from(older) == ["guided.advisor_kappa 20.0 -> 5.0"]
    assert TrainConfig(algo="guided-sac", batch_size=64).differences_from(record) == [
        "batch_size 100 -> 64",
        "guided.tgrl True -> False",
        "guided.tgrl_weight_step 0.01 -> None",  # TGRL's step is set only with --tgrl
    ]
    # a record of a field this version does not have is another run
    assert cfg.differences_from({**record, "belief": 1.0}) == ["belief 1.0 -> (not a field)"]


def test_policy_input_is_saved_as_its_flag_and_the_old_spelling_still_reads():
    """--policy-input history is saved as "history" since 0.6 ("observation" before): an
    old config.json, an old checkpoint record and an old hash all still match."""
    import json

    from guidedrl.config import TrainConfig

    new = TrainConfig(env="Pendulum-v1")
    assert new.policy_input == "history" and new.to_dict()["policy_input"] == "history"
    old = json.loads(json.dumps({**new.to_dict(), "policy_input": "observation"}))
    assert TrainConfig.from_dict(old).fingerprint() == new.fingerprint()
    record = json.loads(json.dumps({**new.results_dict(), "policy_input": "observation"}))
    assert new.differences_from(record) == []
    assert new.same_results_as("41d9cb87b48dfdac")  # 0.4.0's hash, "observation" in it


def test_a_second_sigterm_still_ends_with_a_checkpoint(tmp_path, reference):
    """SIGTERM twice (the session's end and the run's study driver both send one) is one
    request: the run still stops at its episode end with a checkpoint (exit 143) and
    resumes to the uninterrupted run; only a second SIGINT aborts."""
    out = tmp_path / "run"
    proc = start(out)
    wait_for(lambda: len(checkpoints(out)) >= 1, proc)
    proc.send_signal(signal.SIGTERM)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "checkpoint written" in err.decode().strip().splitlines()[-1]
    r = cli("train", "--resume", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert rows(out) == reference


STUDY = """\
env = {{ "Pendulum-v1" = "full" }}
seeds = [4]
budget = 2000
out = "{out}"

[eval]
every = 500
episodes = 2

[defaults]
buffer-size = 700
checkpoint-every = 400
start-steps = 300
update-after = 300
hidden-sizes = [32, 32]
tensorboard = false

[algorithms.sac]
algo = "sac"
"""


def test_sigterm_to_a_study_stops_its_runs_with_a_checkpoint(tmp_path, reference):
    """SIGTERM to a study's driver (``kill``, the end of a session) stops it as Ctrl-C
    does: each run at its next episode end with a checkpoint, not killed with its parent
    at once; the study's next call resumes the run to the uninterrupted run's rows."""
    out = tmp_path / "study"
    path = tmp_path / "s.toml"
    path.write_text(STUDY.format(out=out))
    run = out / "Pendulum-v1-full" / "sac" / "seed4"
    argv = [sys.executable, "-m", "guidedrl", "study", str(path), "--workers", "1"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wait_for(lambda: len(checkpoints(run)) >= 1, proc)
    first = checkpoints(run)[-1].name
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err  # the study's "interrupted"
    assert b"SIGTERM received: stopping at the next episode end" in err
    steps = [int(p.name.split("-")[1]) for p in checkpoints(run)]
    # stopped at an episode end with a checkpoint: the next one after the signal, or the
    # one it came in the middle of writing (its manifest, which the wait saw, is written
    # before the loop reads the stop: under load the signal can land in between)
    assert max(steps) % 200 == 0 and max(steps) >= int(first.split("-")[1])
    again = subprocess.run(argv, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert rows(run) == reference

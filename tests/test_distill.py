"""The distilled student (``--algo distilled-sac``, guidedrl.algos.distill): the teacher's
share of acting falls to 0 over the DAgger phase, so the student's own states fill the
buffer and are labelled by the teacher; the regression target is the teacher's action on
the batch's states, by value; the deployed policy is the student on the history; a run
resumes exactly mid-distillation and mid-fine-tune; a bad teacher is one line."""

import csv
import io
import shutil

import jax
import numpy as np
import pytest
from conftest import random_batch
from safetensors.numpy import load_file

import guidedrl
from guidedrl.algos.base import Algorithm, Settings
from guidedrl.algos.distill import DistilledSAC
from guidedrl.config import ConfigError, DistillConfig, SACConfig, TrainConfig
from guidedrl.inputs import Source
from guidedrl.training.logger import MACHINE_COLUMNS
from guidedrl.training.schedule import CONTROL, GUIDE

ENV = "guidedrl/POMDP-Hopper-v4"


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    from conftest import small_config

    from guidedrl.training import train

    out = tmp_path_factory.mktemp("teacher") / "run"
    return train(small_config(out, policy_input="state", steps=400))


def student_config(small, name, teacher, **fields):
    base = dict(algo="distilled-sac", distill=DistillConfig(teacher=str(teacher), dagger_steps=500),
                steps=800, eval_every=400, checkpoint_every=300, keep_checkpoints=True)  # fmt: skip
    return small(name, **{**base, **fields})


def rows(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in MACHINE_COLUMNS} for r in csv.DictReader(f)]


def test_the_student_drives_more_as_the_teacher_hands_over(small, teacher):
    """The buffer holds both actors' steps during DAgger (the teacher's share falling),
    the student's alone after; batches are uniform draws of all of it."""
    from guidedrl.training import train

    run = train(student_config(small, "s", teacher))
    buffer = {}
    for f in sorted((run / "checkpoints" / "buffer").glob("rows-*.safetensors")):
        for k, v in load_file(str(f)).items():
            buffer.setdefault(k, []).append(v)
    actor = np.concatenate(buffer["actor"])
    first, later = actor[:250], actor[250:500]
    assert (first == GUIDE).mean() > (later == GUIDE).mean() > 0  # the teacher hands over
    assert (later == CONTROL).mean() > 0.3  # the student's own states, labelled too
    assert np.all(actor[500:] == CONTROL)  # fine-tuning: the student alone
    assert DistilledSAC.sample is Algorithm.sample  # uniform over the whole buffer
    deployed = guidedrl.load_policy(run)
    assert deployed.policy.input.source is Source.HISTORY and deployed.algo == "distilled-sac"
    last = rows(run / "progress.csv")[-1]
    assert float(last["teacher_steps"]) == 400.0  # the teacher's cost, in every row


def test_the_regression_target_is_the_teachers_action_on_the_batchs_states(teacher):
    algo = DistilledSAC(Settings(hidden_sizes=(16,)), SACConfig(), DistillConfig(str(teacher)),
                        3, ENV, update_after=100)  # fmt: skip
    agent = algo.init(jax.random.key(0), 11, 11)
    batch = random_batch(np.random.default_rng(0), 32, 11, 11, 3)
    student = jax.device_get(agent.actor)
    _, metrics = algo._gradient_step(agent, batch)
    taught = guidedrl.load_policy(teacher).policy  # the teacher's own NumPy policy
    from guidedrl.policy import Policy, PolicyInput

    mine = Policy("gaussian", student, PolicyInput(Source.HISTORY, 11, 3), -np.ones(3), np.ones(3))
    want = np.mean((mine.act(batch.history) - taught.act(batch.state)) ** 2)
    assert float(metrics["bc_loss"]) == pytest.approx(want, rel=1e-4)


def test_a_tuned_temperature_starts_at_the_teachers_and_holds_through_dagger(teacher):
    """DAgger trains no entropy term: a temperature tuned meanwhile grows without bound
    (the first pilot student's critic loss became inf). It starts at the teacher's last,
    holds while DAgger lasts and is tuned after; the student's log-std is taught the
    teacher's, so that its spread is the one that temperature was tuned for."""
    sac = SACConfig(tune_alpha=True, alpha=0.7)
    algo = DistilledSAC(Settings(hidden_sizes=(16,)), sac, DistillConfig(str(teacher), 500), 3,
                        ENV, update_after=100)  # fmt: skip
    with open(teacher / "progress.csv", newline="") as f:
        want = float(list(csv.DictReader(f))[-1]["alpha"])
    agent = algo.init(jax.random.key(0), 11, 11)
    assert float(np.exp(agent.log_alpha)) == pytest.approx(want, rel=1e-6) != 0.7
    batch = random_batch(np.random.default_rng(0), 32, 11, 11, 3)
    spreads = []
    for _ in range(60):  # DAgger: 400 gradient steps (500 - update_after)
        agent, metrics = algo._gradient_step(agent, batch)
        spreads.append(float(metrics["bc_log_std"]))
    assert float(np.exp(agent.log_alpha)) == pytest.approx(want, rel=1e-6)  # held
    assert spreads[-1] < 0.5 * spreads[0]  # the student's spread approaches the teacher's
    tuned, _ = algo._gradient_step(agent.replace(step=400), batch)  # DAgger is over
    assert float(tuned.log_alpha) != float(agent.log_alpha)


@pytest.mark.parametrize("dagger", [700, 400], ids=["mid-distillation", "mid-fine-tune"])
def test_a_student_resumes_exactly(small, teacher, tmp_path, dagger):
    """Resumed from the earlier of the two checkpoints kept (at about 600 steps): inside
    the DAgger phase of 700 steps, or in the fine-tuning after one of 400."""
    from guidedrl.training import resume, train

    distill = DistillConfig(teacher=str(teacher), dagger_steps=dagger)
    whole = train(student_config(small, "whole", teacher, distill=distill))
    first = sorted((whole / "checkpoints").glob("step-*"))[0]
    at = int(first.name.split("-")[1])
    assert (at < dagger) == (dagger == 700) and at < 800
    cut = tmp_path / "cut"
    shutil.copytree(whole, cut)
    for later in sorted((cut / "checkpoints").glob("step-*"))[1:]:
        shutil.rmtree(later)
    for f in ("policy.safetensors", "agent.safetensors"):
        (cut / f).unlink()
    resume(cut)
    assert rows(cut / "progress.csv") == rows(whole / "progress.csv")


def test_a_bad_teacher_is_one_line(small, teacher, tmp_path):
    from guidedrl.training import train

    with pytest.raises(ConfigError, match="needs --teacher RUN_DIR"):
        TrainConfig(algo="distilled-sac")
    with pytest.raises(ConfigError, match="not a finished run"):
        train(student_config(small, "a", tmp_path / "nowhere"))
    history = train(small("h", steps=150))  # a policy on the history: no teacher
    with pytest.raises(ConfigError, match="a teacher is a SAC run on the state"):
        train(student_config(small, "b", history))
    with pytest.raises(ConfigError, match="was trained on 'guidedrl/POMDP-Hopper-v4'"):
        train(student_config(small, "c", teacher, env="guidedrl/POMDP-Walker2d-v4"))


def test_the_reports_show_the_teachers_steps_beside_the_students(small, teacher, tmp_path):
    """Issue 44: the teacher's environment steps are the method's cost too; the MuJoCo
    report's budget and the driving report's timing line give them and the total."""
    from guidedrl.experiments.report import make_report
    from guidedrl.experiments.report.driving import Row, timing_lines
    from guidedrl.experiments.runs import read_run

    run = guidedrl.train(student_config(small, "student", teacher))
    own = read_run(teacher).steps[-1]
    assert read_run(run).teacher_steps == own == 400
    assert read_run(teacher).teacher_steps is None
    table, csv_table = (p.read_text() for p in make_report([run], tmp_path / "report")[:2])
    assert "| 800 + 400 teacher |" in table
    (row,) = csv.DictReader(io.StringIO(csv_table))
    assert row["teacher_steps"] == "400"
    (line,) = timing_lines([Row("student", "partial", ENV, [run])])
    assert "(800 decisions; + 400 of its teacher = 1,200 in all)" in line

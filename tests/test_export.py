"""Deploy outside Python: ``guidedrl export RUN --format onnx`` writes the control actor as
an ONNX graph and its input layout as JSON; onnxruntime on that graph gives the native
policy's actions (``DeployedPolicy.act``) to 1e-5 on 1,000 inputs of a real rollout, for
every algorithm (MLP and recurrent, with and without a history, a GRU and an LSTM, with
and without the reward input); the layout alone rebuilds the input from raw
observations; a driving policy run through onnxruntime scores what the native one scores;
the documented example runs."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import guidedrl
from guidedrl.errors import GuidedRLError
from guidedrl.export import InputBuilder, OnnxPolicy, export_onnx
from guidedrl.training import train

ort = pytest.importorskip("onnxruntime")
ROOT = Path(__file__).resolve().parent.parent
# One worker for the module: its fixture trains every variant, and split over two
# pytest-xdist workers it trained them twice (about a minute each, session 30's CI).
pytestmark = pytest.mark.xdist_group("export")

# name -> TrainConfig fields: every algorithm of the table, and the input variants
VARIANTS = {
    "sac": dict(algo="sac"),
    "sac-h4": dict(algo="sac", history=4),
    "sac-h3-no-actions": dict(algo="sac", history=3, history_actions=False),
    "td3": dict(algo="td3"),
    "td3-h4": dict(algo="td3", history=4),
    "asym-sac": dict(algo="asym-sac", history=4),
    "guided-sac": dict(algo="guided-sac"),
    "recurrent-sac": dict(algo="recurrent-sac", recurrent=dict(rnn="gru")),
    "recurrent-sac-lstm-no-reward": dict(
        algo="recurrent-sac", recurrent=dict(rnn="lstm", rnn_reward_input=False)
    ),
    "recurrent-td3": dict(algo="recurrent-td3", recurrent=dict(rnn="gru")),
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from conftest import small_config, small_rnn

    root = tmp_path_factory.mktemp("export")
    out = {}
    for name, fields in VARIANTS.items():
        if "recurrent" in fields:
            fields = {**fields, "recurrent": small_rnn(**fields["recurrent"])}
        out[name] = train(small_config(root / name, **fields))
    return out


def rollout_inputs(policy, n: int = 1000):
    """``n`` (input, carry, action) triples of the native policy acting in its own env."""
    env = policy.make_env()
    obs, _ = env.reset(seed=3)
    policy.reset()
    inputs, carries, actions, r, episode = [], [], [], None, 0
    while len(inputs) < n:
        actions.append(policy.act(obs, reward=r))
        inputs.append(policy.last_input)
        carries.append(policy.last_carry)
        obs, r, term, trunc, _ = env.step(actions[-1])
        if term or trunc:
            episode += 1
            obs, _ = env.reset(seed=3 + episode)
            policy.reset()
            r = None
    return np.stack(inputs), carries, np.stack(actions)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_onnx_matches_the_native_policy_on_a_real_rollout(runs, name, tmp_path):
    model, layout_path = export_onnx(runs[name], tmp_path / "policy.onnx")
    layout = json.loads(layout_path.read_text())
    policy = guidedrl.load_policy(runs[name])
    inputs, carries, actions = rollout_inputs(policy)
    assert inputs.shape == (1000, layout["input_dim"])
    feed = {"input": inputs}
    if layout["kind"] == "recurrent":
        feed["carry"] = np.stack(carries)
        assert layout["recurrent"]["carry_dim"] == feed["carry"].shape[1]
    else:
        assert all(c is None for c in carries)
    sess = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    outs = dict(zip(layout["outputs"], sess.run(None, feed), strict=True))
    assert np.abs(outs["action"] - actions).max() <= 1e-5
    low, high = np.array(layout["action_low"]), np.array(layout["action_high"])
    unit = 2 * (actions - low) / (high - low) - 1
    assert np.abs(outs["action_unit"] - unit).max() <= 1e-5
    if layout["kind"] == "recurrent":  # the carry handed on is the next step's carry
        nxt = [i for i in range(999) if carries[i + 1] is not None and carries[i + 1].any()]
        assert np.abs(outs["carry_out"][nxt] - np.stack(carries)[[i + 1 for i in nxt]]).max() < 1e-5


@pytest.mark.parametrize("name", ["sac-h4", "sac-h3-no-actions", "recurrent-sac"])
def test_the_layout_alone_rebuilds_the_input_from_raw_observations(runs, name, tmp_path):
    """InputBuilder knows only the JSON: the same vectors as the native policy's."""
    model, layout_path = export_onnx(runs[name], tmp_path / "p.onnx")
    builder = InputBuilder(json.loads(layout_path.read_text()))
    native = guidedrl.load_policy(runs[name])
    env = native.make_env()
    for seed in (0, 1):  # two episodes: reset clears the memory
        obs, _ = env.reset(seed=seed)
        native.reset()
        builder.reset()
        r = None
        for _ in range(60):
            a = native.act(obs, reward=r)
            np.testing.assert_allclose(builder.input(obs), native.last_input, atol=1e-6)
            if native.last_carry is not None:
                np.testing.assert_allclose(builder.carry, native.last_carry, atol=1e-5)
            actor = native._actors[0]
            if builder.layout["kind"] == "recurrent":  # what the model hands back
                builder.push(obs, actor.prev_action, 0.0, actor.carry)
            else:
                builder.push(obs, native.policy.act(native.last_input))
            obs, r, term, trunc, _ = env.step(a)
            builder.observe_reward(r)
            if term or trunc:
                break


def test_the_layout_names_every_segment_of_a_history(runs, tmp_path):
    _, path = export_onnx(runs["sac-h4"], tmp_path / "p.onnx")
    lay = json.loads(path.read_text())
    names = [s["name"] for s in lay["segments"]]
    assert names[:3] == ["obs[t-4]", "action[t-4]", "valid[t-4]"] and names[-1] == "obs[t]"
    ends = [s["offset"] + s["size"] for s in lay["segments"]]
    assert ends[-1] == lay["input_dim"] == 4 * (11 + 3 + 1) + 11
    assert [s["offset"] for s in lay["segments"][1:]] == ends[:-1]
    assert lay["history"] == 4 and lay["env"] == "guidedrl/POMDP-Hopper-v4"
    assert lay["model"] == "p.onnx" and lay["observation_names"] is None


def test_a_driving_policy_through_onnxruntime_scores_what_the_native_one_scores(tmp_path):
    from conftest import small_config

    from guidedrl.envs.driving.evaluation import evaluate_driving, fixed_scenarios

    run = train(small_config(tmp_path / "run", env="guidedrl/PedestrianCrossing-PO-v2", history=4))
    model, layout_path = export_onnx(run, tmp_path / "driving.onnx")
    layout = json.loads(layout_path.read_text())
    assert layout["observation_names"][:2] == ["lane_offset", "heading"]
    scenarios = fixed_scenarios(200, seed=11)
    env_id = "guidedrl/PedestrianCrossing-PO-v2"
    _, native = evaluate_driving(guidedrl.load_policy(run), scenarios, env_id=env_id)
    _, exported = evaluate_driving(OnnxPolicy(model), scenarios, env_id=env_id)
    rates = [k for k in native if k.endswith("_pct") or k in ("episodes", "observability")]
    assert {k: exported[k] for k in rates} == {k: native[k] for k in rates}
    for k in set(native) - set(rates):  # means (NaN where no episode counts)
        assert exported[k] == pytest.approx(native[k], rel=1e-5, nan_ok=True), k


def test_the_cli_exports_and_bad_input_is_one_line(runs, tmp_path):
    cli = [sys.executable, "-m", "guidedrl", "export"]
    ok = subprocess.run(
        [*cli, str(runs["td3"]), "--format", "onnx", "--out", str(tmp_path / "td3.onnx")],
        capture_output=True,
        text=True,
    )
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "td3.onnx").is_file() and (tmp_path / "td3.json").is_file()
    for args, says in (
        ([str(tmp_path / "nowhere")], "nowhere"),
        ([str(runs["td3"]), "--out", str(tmp_path / "x.pt")], "x.pt"),
        ([str(runs["td3"]), "--format", "tflite"], "tflite"),
    ):
        bad = subprocess.run([*cli, *args], capture_output=True, text=True)
        lines = [ln for ln in bad.stderr.splitlines() if ln.strip()]
        assert bad.returncode == 2 and len(lines) == 1 and says in lines[0], bad.stderr


def test_a_foreign_layout_is_refused():
    with pytest.raises(GuidedRLError, match="not a guidedrl ONNX layout"):
        InputBuilder({"format": "something-else"})


def test_the_documented_example_runs(runs, tmp_path):
    """docs/deploy.md's onnxruntime example (examples/onnx_act.py): numpy, json and
    onnxruntime only for acting; its return is guidedrl eval's."""
    from guidedrl.training.evaluation import evaluate

    model, _ = export_onnx(runs["sac-h4"], tmp_path / "policy.onnx")
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "onnx_act.py"), str(model), "--seed", "7"],
        capture_output=True,
        text=True,
        check=True,
    )
    ret = float(out.stdout.split("return")[-1])
    policy = guidedrl.load_policy(runs["sac-h4"])
    assert ret == pytest.approx(evaluate(policy, policy.make_env(), [7]).returns[0], abs=1e-3)

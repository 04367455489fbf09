"""Deploy outside Python: the control actor as an ONNX graph, its input layout as JSON.

``guidedrl export RUN_DIR --format onnx --out policy.onnx`` (or :func:`export_onnx`)
writes two files:

- ``policy.onnx``: the deterministic actor of the run's ``policy.safetensors`` (what
  :class:`~guidedrl.deploy.DeployedPolicy` acts with), built from ``onnx``'s own helpers
  — a handful of MatMul/Add/Relu/Tanh nodes (and for a recurrent policy the GRU or LSTM
  cell, written out gate by gate as :meth:`~guidedrl.policy.RecurrentPolicy.step`
  computes it). Inputs and outputs have a dynamic batch axis ``N``:

  ======================  ==============================================================
  ``input`` (N, dim)      the policy's own input vector (``layout["segments"]``)
  ``carry`` (N, C)        recurrent only: the encoder's state before this step (0 at an
                          episode's start)
  ``action`` (N, A)       the action in the environment's units (the bounds applied)
  ``action_unit`` (N, A)  the same action in the policy's [-1, 1] scale: what the next
                          step's history (or recurrent input) records
  ``carry_out`` (N, C)    recurrent only: the state after this step, the next ``carry``
  ======================  ==============================================================

- ``policy.json`` (the model's name with ``.json``): the layout as data — dims, history
  length, the segments of the input vector, the action bounds, the observation names
  where the environment reports them (``env.unwrapped.observation_names``). Any language
  can rebuild the input from raw observations with it; :class:`InputBuilder` is the
  reference (NumPy only, 40 lines), and ``docs/deploy.md`` spells the rule out.

Why not ``jax2onnx``: the deployed policy is already NumPy (no JAX, ``policy.py``), so
the graph is written from the same weights by the same equations; ``jax2onnx`` would
trace a JAX re-implementation of it and pulls some 25 packages (orbax, equinox,
huggingface_hub, netron, ...) for a dozen nodes. ``tests/test_export.py`` holds the
two to 1e-5 on real rollouts of every algorithm.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from guidedrl.errors import GuidedRLError
from guidedrl.policy import Policy, RecurrentPolicy

LAYOUT_FORMAT = "guidedrl-onnx-layout"
LAYOUT_FORMAT_VERSION = 1
OPSET = 17
EXPORT_FORMATS = ("onnx",)


def _require_onnx():
    try:
        import onnx
        from onnx import helper
    except ImportError:
        raise GuidedRLError(
            "exporting to ONNX needs the onnx package: pip install 'guidedrl[export]'"
        ) from None
    return onnx, helper


# --- the input layout ------------------------------------------------------------------


def _history_segments(obs_dim: int, act_dim: int, length: int, actions: bool) -> list[dict]:
    """``[o_{t-H}, a_{t-H}, m_{t-H}, ..., o_t]`` (guidedrl.history) as named segments."""
    segments, offset = [], 0

    def add(name: str, size: int, what: str) -> None:
        nonlocal offset
        segments.append({"name": name, "offset": offset, "size": size, "what": what})
        offset += size

    for k in range(length, 0, -1):
        add(f"obs[t-{k}]", obs_dim, "observation")
        if actions:
            add(f"action[t-{k}]", act_dim, "action_unit taken after it")
        add(f"valid[t-{k}]", 1, "1 for a real step, 0 for padding before the episode")
    add("obs[t]", obs_dim, "observation")
    return segments


def input_layout(policy: Policy, observation_names: list[str] | None = None) -> dict[str, Any]:
    """The JSON layout of ``policy``'s ONNX input (module docs)."""
    inp = policy.input
    recurrent = isinstance(policy, RecurrentPolicy)
    if recurrent:
        segments = [
            {"name": "obs[t]", "offset": 0, "size": inp.obs_dim, "what": "observation"},
            {
                "name": "action[t-1]",
                "offset": inp.obs_dim,
                "size": inp.act_dim,
                "what": "action_unit of the last step (0 at an episode's start)",
            },
        ]
        if policy.spec.rew_embed:
            segments.append(
                {
                    "name": "reward[t-1]",
                    "offset": inp.obs_dim + inp.act_dim,
                    "size": 1,
                    "what": "reward of the last step (0 at an episode's start)",
                }
            )
    elif inp.source.reads_history:
        segments = _history_segments(inp.obs_dim, inp.act_dim, inp.history, inp.history_actions)
    else:
        segments = []
    if inp.source.reads_state:
        offset = sum(s["size"] for s in segments)
        segments.append(
            {"name": "state", "offset": offset, "size": inp.state_dim, "what": 'info["state"]'}
        )
    layout: dict[str, Any] = {
        "format": LAYOUT_FORMAT,
        "format_version": LAYOUT_FORMAT_VERSION,
        "algo": policy.meta.get("algo"),
        "env": policy.meta.get("env"),
        "kind": "recurrent" if recurrent else "mlp",
        "source": inp.source.value,
        "obs_dim": inp.obs_dim,
        "act_dim": inp.act_dim,
        "state_dim": inp.state_dim,
        "history": 0 if recurrent else inp.history,
        "history_actions": inp.history_actions,
        "input_dim": sum(s["size"] for s in segments),
        "segments": segments,
        "action_low": policy.action_low.tolist(),
        "action_high": policy.action_high.tolist(),
        "observation_names": list(observation_names) if observation_names else None,
        "inputs": ["input", "carry"] if recurrent else ["input"],
        "outputs": ["action", "action_unit", "carry_out"]
        if recurrent
        else ["action", "action_unit"],
    }
    if recurrent:
        layout["recurrent"] = {
            "cell": policy.spec.cell,
            "hidden": policy.spec.hidden,
            "carry_dim": policy.spec.carry_dim,
            "reads_reward": bool(policy.spec.rew_embed),
        }
    return layout


class InputBuilder:
    """Builds the ONNX model's ``input`` (and ``carry``) from raw observations, from the
    layout alone: the reference for a re-implementation in another language.

    Per step: ``x = builder.input(obs)`` before the model runs, then
    ``builder.push(obs, action_unit, reward, carry_out)`` with what it returned;
    :meth:`reset` at an episode's start."""

    def __init__(self, layout: dict[str, Any]):
        if layout.get("format") != LAYOUT_FORMAT:
            raise GuidedRLError(f"not a guidedrl ONNX layout (format={layout.get('format')!r})")
        self.layout = layout
        self.reset()

    def reset(self) -> None:
        lay = self.layout
        self.past: list[np.ndarray] = []  # slots [o, a, 1] of the last H steps, oldest first
        self.prev_action = np.zeros(lay["act_dim"], np.float32)
        self.prev_reward = 0.0
        carry = lay["recurrent"]["carry_dim"] if lay["kind"] == "recurrent" else 0
        self.carry = np.zeros(carry, np.float32)

    def input(self, obs, state=None) -> np.ndarray:
        lay = self.layout
        obs = np.asarray(obs, np.float32)
        if lay["kind"] == "recurrent":
            parts = [obs, self.prev_action]
            if lay["recurrent"]["reads_reward"]:
                parts.append(np.asarray([self.prev_reward], np.float32))
        elif lay["source"] == "state":
            parts = []
        else:
            h, slot = lay["history"], lay["obs_dim"] + lay["act_dim"] * lay["history_actions"] + 1
            padding = [np.zeros(slot, np.float32)] * (h - len(self.past))
            parts = [*padding, *self.past, obs]
        if lay["state_dim"] and lay["source"] != "history":
            parts.append(np.asarray(state, np.float32))
        return np.concatenate(parts).astype(np.float32)

    def push(self, obs, action_unit, reward: float = 0.0, carry_out=None) -> None:
        lay = self.layout
        self.prev_action = np.asarray(action_unit, np.float32).reshape(-1)
        self.prev_reward = float(reward)
        if carry_out is not None:
            self.carry = np.asarray(carry_out, np.float32).reshape(-1)
        if lay["history"]:
            parts = [np.asarray(obs, np.float32)]
            if lay["history_actions"]:
                parts.append(self.prev_action)
            self.past = [*self.past, np.concatenate([*parts, [1.0]]).astype(np.float32)]
            self.past = self.past[-lay["history"] :]

    def observe_reward(self, reward: float) -> None:
        """The reward of the last step (the next step's ``reward[t-1]``)."""
        self.prev_reward = float(reward)


class OnnxPolicy:
    """An exported model run by onnxruntime with its :class:`InputBuilder`: ``obs ->
    action`` in the environment's units, with ``reset()`` and ``observe_reward(r)`` as
    :class:`~guidedrl.deploy.DeployedPolicy` has them (so ``evaluate_driving`` and the
    evaluation loops take it as they take a native policy)."""

    def __init__(self, model: str | Path, layout: str | Path | None = None):
        try:
            import onnxruntime as ort
        except ImportError:
            raise GuidedRLError(
                "running an ONNX model needs onnxruntime: pip install 'guidedrl[export]'"
            ) from None
        model = Path(model)
        layout_path = Path(layout) if layout else model.with_suffix(".json")
        if not layout_path.is_file():
            raise GuidedRLError(f"no layout beside the model: {layout_path} not found")
        self.layout = json.loads(layout_path.read_text())
        self.builder = InputBuilder(self.layout)
        self.session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
        self.recurrent = self.layout["kind"] == "recurrent"

    def reset(self) -> None:
        self.builder.reset()

    def observe_reward(self, reward: float) -> None:
        self.builder.observe_reward(reward)

    def act(self, obs, state=None) -> np.ndarray:
        """The action for ``obs`` (``state``: ``info["state"]``, for a policy that reads
        it), in the environment's units; the memory advances."""
        feed = {"input": self.builder.input(obs, state)[None]}
        if self.recurrent:
            feed["carry"] = self.builder.carry[None]
        outs = dict(zip(self.layout["outputs"], self.session.run(None, feed), strict=True))
        carry = outs["carry_out"][0] if self.recurrent else None
        self.builder.push(obs, outs["action_unit"][0], 0.0, carry)
        return outs["action"][0]

    def __call__(self, obs) -> np.ndarray:
        return self.act(obs)


# --- the graph -------------------------------------------------------------------------


class _Graph:
    """A small builder over ``onnx.helper``: named initialisers and nodes."""

    def __init__(self):
        self.onnx, self.helper = _require_onnx()
        self.nodes: list = []
        self.inits: list = []
        self._n = 0

    def name(self, stem: str) -> str:
        self._n += 1
        return f"{stem}_{self._n}"

    def const(self, value, stem: str = "c", dtype=np.float32) -> str:
        name = self.name(stem)
        arr = np.asarray(value, dtype)
        self.inits.append(self.onnx.numpy_helper.from_array(arr, name))
        return name

    def op(self, op: str, *inputs: str, out: str | None = None, n_out: int = 1, **attrs):
        outs = [out] if out else [self.name(op.lower()) for _ in range(n_out)]
        self.nodes.append(self.helper.make_node(op, list(inputs), outs, **attrs))
        return outs[0] if n_out == 1 else outs

    def dense(self, x: str, w: np.ndarray, b: np.ndarray, act: str | None = None) -> str:
        y = self.op("Add", self.op("MatMul", x, self.const(w, "w")), self.const(b, "b"))
        return self.op(act, y) if act else y

    def cols(self, x: str, start: int, end: int) -> str:
        return self.op(
            "Slice",
            x,
            self.const([start], "start", np.int64),
            self.const([end], "end", np.int64),
            self.const([1], "axis", np.int64),
        )

    def split(self, x: str, parts: int, width: int) -> list[str]:
        sizes = self.const([width] * parts, "split", np.int64)
        return self.op("Split", x, sizes, n_out=parts, axis=1)


def _mlp_head(g: _Graph, policy: Policy, x: str) -> None:
    """Trunk, ``tanh(mean)`` and the map to the environment's bounds."""
    for w, b in policy._hidden:
        x = g.dense(x, w, b, "Relu")
    unit = g.op("Tanh", g.dense(x, *policy._head), out="action_unit")
    half = 0.5 * (policy.action_high - policy.action_low)
    scaled = g.op(
        "Mul", g.op("Mul", g.op("Add", unit, g.const(1.0)), g.const(0.5)), g.const(2.0 * half)
    )
    g.op("Add", g.const(policy.action_low), scaled, out="action")


def _recurrent_cell(g: _Graph, policy: RecurrentPolicy, x: str, carry: str) -> str:
    """The encoder's step (mirrors RecurrentPolicy.step); returns ``z_t``."""
    inp, spec = policy.input, policy.spec
    bounds = [0, inp.obs_dim, inp.obs_dim + inp.act_dim, inp.obs_dim + inp.act_dim + 1]
    embedded = [
        g.dense(g.cols(x, bounds[i], bounds[i + 1]), w, b, "Relu")
        for i, (w, b) in enumerate(policy._embed)
    ]
    joined = g.op("Concat", *embedded, axis=1)
    wi, bi, wh = policy._gates
    hid = spec.hidden
    xg = g.dense(joined, wi, bi)
    hg = g.op("MatMul", g.cols(carry, spec.carry_dim - hid, spec.carry_dim), g.const(wh, "wh"))
    if spec.cell == "gru":
        xr, xz, xn = g.split(xg, 3, hid)
        hr, hz, hn = g.split(hg, 3, hid)
        r = g.op("Sigmoid", g.op("Add", xr, hr))
        z = g.op("Sigmoid", g.op("Add", xz, hz))
        n = g.op("Tanh", g.op("Add", xn, g.op("Mul", r, hn)))
        keep = g.op("Mul", g.op("Sub", g.const(1.0), z), n)
        return g.op("Add", keep, g.op("Mul", z, carry), out="carry_out")  # z_t: the carry
    i, f, gg, o = g.split(g.op("Add", xg, hg), 4, hid)
    c = g.op(
        "Add",
        g.op("Mul", g.op("Sigmoid", f), g.cols(carry, 0, hid)),
        g.op("Mul", g.op("Sigmoid", i), g.op("Tanh", gg)),
    )
    h = g.op("Mul", g.op("Sigmoid", o), g.op("Tanh", c))
    g.op("Concat", c, h, axis=1, out="carry_out")
    return h


def build_onnx(policy: Policy, layout: dict[str, Any]):
    """The ``onnx.ModelProto`` of ``policy``'s deterministic action (module docs)."""
    g = _Graph()
    helper, tp = g.helper, g.onnx.TensorProto
    act = policy.input.act_dim
    inputs = [helper.make_tensor_value_info("input", tp.FLOAT, ["N", layout["input_dim"]])]
    outputs = [
        helper.make_tensor_value_info("action", tp.FLOAT, ["N", act]),
        helper.make_tensor_value_info("action_unit", tp.FLOAT, ["N", act]),
    ]
    if isinstance(policy, RecurrentPolicy):
        carry = policy.spec.carry_dim
        inputs.append(helper.make_tensor_value_info("carry", tp.FLOAT, ["N", carry]))
        outputs.append(helper.make_tensor_value_info("carry_out", tp.FLOAT, ["N", carry]))
        _mlp_head(g, policy, _recurrent_cell(g, policy, "input", "carry"))
    else:
        _mlp_head(g, policy, "input")
    graph = helper.make_graph(g.nodes, "guidedrl_policy", inputs, outputs, g.inits)
    model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", OPSET)],
        producer_name="guidedrl",
        doc_string=json.dumps({k: layout[k] for k in ("algo", "env", "kind", "input_dim")}),
    )
    model.ir_version = 8  # the oldest IR of opset 17: readable by older runtimes too
    g.onnx.checker.check_model(model)
    return model


def _observation_names(env_id: str | None) -> list[str] | None:
    """``env.unwrapped.observation_names`` where the environment has it, else None."""
    if not env_id:
        return None
    try:
        from guidedrl.envs import make

        env = make(env_id)
    except Exception:  # an own module not importable here: the names are optional
        return None
    try:
        names = getattr(env.unwrapped, "observation_names", None)
        return list(names) if names is not None else None
    finally:
        env.close()


def export_onnx(source: str | Path | Policy, out: str | Path) -> tuple[Path, Path]:
    """Write ``out`` (the ONNX model) and its layout beside it (``out`` with ``.json``)
    for a run directory, a policy file or a :class:`~guidedrl.policy.Policy`; returns
    both paths."""
    from guidedrl.deploy import load_policy

    policy = source if isinstance(source, Policy) else load_policy(source).policy
    out = Path(out)
    if out.suffix != ".onnx":
        raise GuidedRLError(f"--out must name a .onnx file, got {str(out)!r}")
    layout = input_layout(policy, _observation_names(policy.meta.get("env")))
    layout["model"] = out.name
    model = build_onnx(policy, layout)
    out.parent.mkdir(parents=True, exist_ok=True)
    layout_path = out.with_suffix(".json")
    onnx, _ = _require_onnx()
    tmp = out.with_name(out.name + ".tmp")
    onnx.save(model, str(tmp))
    tmp.replace(out)
    layout_path.write_text(json.dumps(layout, indent=2) + "\n")
    return out, layout_path


__all__ = ["InputBuilder", "OnnxPolicy", "build_onnx", "export_onnx", "input_layout"]

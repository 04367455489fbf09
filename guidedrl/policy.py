"""The deployable policy: observation (or history) in, action out, in NumPy.

Acting in NumPy from a copy of the actor's parameters costs ~14 µs per step on this
CPU against ~190 µs for a jitted call (see ``shared/jax-notes.md``), and it makes
deployment independent of JAX. The forward pass mirrors :mod:`guidedrl.networks`
layer by layer; ``tests/test_networks.py`` pins the two to float tolerance.

``policy.safetensors`` holds the actor's parameters by layer name plus JSON metadata
(what the input is, the action bounds, the environment) — no pickle.
:class:`HistoryActor` is a policy with the running history of its episode: what acts in
training, in evaluation, in ``guidedrl eval`` and in ``guidedrl eval-driving``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from guidedrl.errors import GuidedRLError, PolicyFileError
from guidedrl.files import save_safetensors
from guidedrl.history import HistorySpec, HistoryTracker
from guidedrl.inputs import Source

# Spinning Up's clip of the actor's log-std; guidedrl.networks uses these (acting must not
# import JAX, so they live here).
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
POLICY_FORMAT = "guidedrl-policy"
POLICY_FORMAT_VERSION = 1
POLICY_KINDS = ("gaussian", "deterministic")


@dataclass(frozen=True)
class EncoderSpec:
    """Sizes of one encoder (the same for actor and critic)."""

    cell: str = "gru"
    hidden: int = 128
    obs_embed: int = 32
    act_embed: int = 16
    rew_embed: int = 16  # 0: the reward is not an input

    @property
    def carry_dim(self) -> int:
        return self.hidden * (2 if self.cell == "lstm" else 1)


@dataclass(frozen=True)
class PolicyInput:
    """What the policy reads (a :class:`~guidedrl.inputs.Source`): the history ``h_t`` of
    ``history`` steps of ``obs_dim``-wide observations, the ``state_dim``-wide full state,
    or both (guided SAC's guide)."""

    source: Source
    obs_dim: int
    act_dim: int
    history: int = 0
    history_actions: bool = True
    state_dim: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "source", Source.parse(self.source))

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PolicyInput:
        """Read the metadata of this or an earlier format: before 0.3 a ``state`` policy
        kept the state's width in ``obs_dim`` and sources were spelt ``observation``."""
        data = dict(data)
        if data.get("source") == "state" and not data.get("state_dim"):
            data["state_dim"] = data["obs_dim"]
        return cls(**data)

    @property
    def dim(self) -> int:
        return self.source.width(self.history_spec.dim, self.state_dim)

    @property
    def history_spec(self) -> HistorySpec:
        return HistorySpec(self.obs_dim, self.act_dim, self.history, self.history_actions)


def flatten_params(tree: Any, prefix: str = "") -> dict[str, np.ndarray]:
    """``{"hidden_0.kernel": array, ...}`` from a nested parameter dict."""
    out: dict[str, np.ndarray] = {}
    for k, v in tree.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict) or hasattr(v, "items"):
            out.update(flatten_params(v, name + "."))
        else:
            out[name] = np.asarray(v, dtype=np.float32)
    return out


class Policy:
    """A NumPy actor. ``act(x)`` is deterministic (mean action); ``explore`` samples."""

    def __init__(
        self,
        kind: str,
        params: dict[str, np.ndarray],
        input: PolicyInput,
        action_low: np.ndarray,
        action_high: np.ndarray,
        act_noise: float = 0.1,
        meta: dict[str, Any] | None = None,
    ):
        if kind not in POLICY_KINDS:
            raise ValueError(f"unknown policy kind {kind!r}")
        self.kind = kind
        self.input = input
        self.action_low = np.asarray(action_low, np.float32)
        self.action_high = np.asarray(action_high, np.float32)
        self.act_noise = float(act_noise)
        self.meta = dict(meta or {})
        self.set_params(params)

    def set_params(self, params: dict[str, np.ndarray]) -> None:
        """Replace the weights (after an update phase) with host copies of ``params``."""
        flat = flatten_params(params)
        self.params = {k.removeprefix("params.").removeprefix("mlp."): v for k, v in flat.items()}
        self._set_head(self.params)

    def _set_head(self, flat: dict[str, np.ndarray]) -> None:
        n = 0
        while f"hidden_{n}.kernel" in flat:
            n += 1
        self._hidden = [(flat[f"hidden_{i}.kernel"], flat[f"hidden_{i}.bias"]) for i in range(n)]
        head = ("mean",) if self.kind == "gaussian" else ("out",)
        self._head = (flat[f"{head[0]}.kernel"], flat[f"{head[0]}.bias"])
        self._log_std = (
            (flat["log_std.kernel"], flat["log_std.bias"]) if (self.kind == "gaussian") else None
        )

    def _trunk(self, x: np.ndarray) -> np.ndarray:
        h = np.asarray(x, np.float32)
        for w, b in self._hidden:
            h = np.maximum(h @ w + b, 0.0)
        return h

    def act(self, x: np.ndarray) -> np.ndarray:
        """Deterministic action in [-1, 1]: ``tanh(mean)``."""
        w, b = self._head
        return np.tanh(self._trunk(x) @ w + b)

    def explore(self, x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Exploration action in [-1, 1]: a squashed-Gaussian sample, or mean + N(0, noise)."""
        h = self._trunk(x)
        w, b = self._head
        mean = h @ w + b
        if self.kind == "gaussian":
            ws, bs = self._log_std
            std = np.exp(np.clip(h @ ws + bs, LOG_STD_MIN, LOG_STD_MAX))
            return np.tanh(mean + std * rng.standard_normal(mean.shape).astype(np.float32))
        a = np.tanh(mean) + self.act_noise * rng.standard_normal(mean.shape).astype(np.float32)
        return np.clip(a, -1.0, 1.0)

    def actor(self, tracker: HistoryTracker | None = None) -> HistoryActor:
        """What acts with this policy in an episode (a history, shared if ``tracker``)."""
        return HistoryActor(self, tracker)

    def to_env(self, action: np.ndarray) -> np.ndarray:
        """Map an action in [-1, 1] to the environment's bounds."""
        return self.action_low + (action + 1.0) * 0.5 * (self.action_high - self.action_low)

    # --- files -----------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        meta = {
            "format": POLICY_FORMAT,
            "format_version": str(POLICY_FORMAT_VERSION),
            "kind": self.kind,
            "input": json.dumps(asdict(self.input)),
            "action_low": json.dumps(self.action_low.tolist()),
            "action_high": json.dumps(self.action_high.tolist()),
            "extra": json.dumps(self.meta),
            **self._file_metadata(),
        }
        tensors = {k: np.ascontiguousarray(v) for k, v in self.params.items()}
        save_safetensors(path, tensors, meta)

    def _file_metadata(self) -> dict[str, str]:
        return {}

    @classmethod
    def load(cls, path: str | Path) -> Policy:
        """Load and validate ``policy.safetensors``; raises :class:`PolicyFileError` if bad."""
        from safetensors import safe_open

        path = Path(path)
        if not path.is_file():
            raise PolicyFileError(f"policy file not found: {path}")
        try:
            with safe_open(str(path), framework="numpy") as f:
                meta = f.metadata() or {}
                tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118
        except Exception as e:  # safetensors raises several types for a foreign file
            raise PolicyFileError(f"{path} is not a valid safetensors file ({e})") from None
        if meta.get("format") != POLICY_FORMAT:
            fmt = meta.get("format")
            raise PolicyFileError(f"{path} is not a guidedrl policy (format={fmt!r})")
        if meta.get("format_version") != str(POLICY_FORMAT_VERSION):
            raise PolicyFileError(
                f"{path} has policy format version {meta.get('format_version')!r}, "
                f"this guidedrl reads {POLICY_FORMAT_VERSION}"
            )
        try:
            inp = PolicyInput.from_json(json.loads(meta["input"]))
            low = np.asarray(json.loads(meta["action_low"]), np.float32)
            high = np.asarray(json.loads(meta["action_high"]), np.float32)
            extra = json.loads(meta.get("extra", "{}"))
            if "recurrent" in meta:
                spec = EncoderSpec(**json.loads(meta["recurrent"]))
                policy = RecurrentPolicy(
                    meta["kind"], tensors, inp, low, high, meta=extra, spec=spec
                )
            else:
                policy = cls(meta["kind"], tensors, inp, low, high, meta=extra)
        except (KeyError, TypeError, ValueError, json.JSONDecodeError) as e:
            raise PolicyFileError(f"{path} has inconsistent policy metadata ({e})") from None
        policy._check_shapes(path)
        return policy

    def _check_shapes(self, path: Path) -> None:
        self._check_head(path, self.input.dim)

    def _check_head(self, path: Path, prev: int) -> None:
        for i, (w, b) in enumerate(self._hidden):
            if w.ndim != 2 or w.shape[0] != prev or b.shape != (w.shape[1],):
                raise PolicyFileError(
                    f"{path}: layer hidden_{i} has shape {w.shape}, expected ({prev}, ·)"
                )
            prev = w.shape[1]
        heads = [self._head] + ([self._log_std] if self._log_std else [])
        for w, b in heads:
            if w.shape != (prev, self.input.act_dim) or b.shape != (self.input.act_dim,):
                raise PolicyFileError(
                    f"{path}: output layer has shape {w.shape}, "
                    f"expected ({prev}, {self.input.act_dim})"
                )
        if self.action_low.shape != (self.input.act_dim,) or self.action_high.shape != (
            self.input.act_dim,
        ):
            raise PolicyFileError(
                f"{path}: action bounds do not match act_dim {self.input.act_dim}"
            )


class HistoryActor:
    """A :class:`Policy` with the running history ``h_t`` of its episode.

    ``tracker`` may be shared by several actors of one episode (guided SAC's two actors
    act in turn on one history). Only a policy that reads the state touches
    ``info["state"]``.
    """

    def __init__(self, policy: Policy, tracker: HistoryTracker | None = None):
        self.policy = policy
        self.tracker = tracker if tracker is not None else HistoryTracker(policy.input.history_spec)

    def reset(self) -> None:
        self.tracker.reset()

    last_input: np.ndarray | None = None
    """The input vector of the last :meth:`input` (what an exported model is fed)."""

    def input(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        source = self.policy.input.source
        history = self.tracker.input(obs) if source.reads_history else None
        self.last_input = source.select_np(history, info)
        return self.last_input

    def push(self, obs: np.ndarray, action: np.ndarray, reward: float = 0.0) -> None:
        """Record that ``action`` (in [-1, 1]) was taken after ``obs`` (the reward is not
        part of a history)."""
        self.tracker.push(obs, action)

    def observe_reward(self, reward: float) -> None:
        """The reward of the last :meth:`act`; a history does not read rewards."""

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        """The deterministic action in [-1, 1] (recorded in the history)."""
        a = self.policy.act(self.input(obs, info or {}))
        if not np.all(np.isfinite(a)):
            raise GuidedRLError(f"policy produced a non-finite action {a.tolist()}")
        self.push(obs, a)
        return a

    def explore(self, obs, info, rng: np.random.Generator) -> np.ndarray:
        """An exploration action in [-1, 1] (not recorded: the caller pushes what it took)."""
        return self.policy.explore(self.input(obs, info), rng)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """``obs -> environment action``: the callable that driving evaluation steps."""
        return self.policy.to_env(self.act(obs))


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


class RecurrentPolicy(Policy):
    """A recurrent actor in NumPy: the encoder of :mod:`guidedrl.algos.recurrent` (embeddings,
    one GRU/LSTM cell) and the MLP head of :class:`Policy` on its output ``z_t``.

    Parameters are named ``encoder.*`` and ``head.*``; :meth:`act` and :meth:`explore`
    take ``z_t``, which :class:`RecurrentActor` computes step by step.
    """

    def __init__(self, *args, spec, **kwargs):
        self.spec = spec
        super().__init__(*args, **kwargs)

    def set_params(self, params) -> None:
        flat = flatten_params(params)
        self.params = {k.replace("params.", ""): v for k, v in flat.items()}

        def part(prefix: str) -> dict[str, np.ndarray]:
            n = len(prefix)  # TD3's head sits under mlp/ (see networks.DeterministicActor)
            return {
                k[n:].removeprefix("mlp."): v
                for k, v in self.params.items()
                if k.startswith(prefix)
            }

        self._set_head(part("head."))
        e = part("encoder.")
        self._embed = [(e["embed_obs.kernel"], e["embed_obs.bias"])]
        self._embed.append((e["embed_act.kernel"], e["embed_act.bias"]))
        if self.spec.rew_embed:
            self._embed.append((e["embed_rew.kernel"], e["embed_rew.bias"]))
        self._gates = (e["input_gates.kernel"], e["input_gates.bias"], e["hidden_gates.kernel"])

    def step(self, carry: np.ndarray, obs, prev_action, prev_reward: float) -> np.ndarray:
        """The next carry (mirrors :meth:`guidedrl.algos.recurrent.Encoder.cell`)."""
        inputs = [np.asarray(obs, np.float32), np.asarray(prev_action, np.float32)]
        if self.spec.rew_embed:
            inputs.append(np.asarray([prev_reward], np.float32))
        embedded = [
            np.maximum(v @ w + b, 0.0) for v, (w, b) in zip(inputs, self._embed, strict=True)
        ]
        x = np.concatenate(embedded)
        wi, bi, wh = self._gates
        hid = self.spec.hidden
        xg, hg = x @ wi + bi, carry[-hid:] @ wh
        if self.spec.cell == "gru":
            xr, xz, xn = np.split(xg, 3)
            hr, hz, hn = np.split(hg, 3)
            r, z = _sigmoid(xr + hr), _sigmoid(xz + hz)
            n = np.tanh(xn + r * hn)
            return ((1.0 - z) * n + z * carry).astype(np.float32)
        i, f, g, o = np.split(xg + hg, 4)
        c = _sigmoid(f) * carry[:hid] + _sigmoid(i) * np.tanh(g)
        return np.concatenate([c, _sigmoid(o) * np.tanh(c)]).astype(np.float32)

    def actor(self, tracker: HistoryTracker | None = None) -> RecurrentActor:
        return RecurrentActor(self)

    def _file_metadata(self) -> dict[str, str]:
        return {"recurrent": json.dumps(asdict(self.spec))}

    def _check_shapes(self, path: Path) -> None:
        self._check_head(path, self.spec.hidden)
        dims = [self.input.obs_dim, self.input.act_dim, 1][: len(self._embed)]
        for (w, b), d in zip(self._embed, dims, strict=True):
            if w.shape[0] != d or b.shape != (w.shape[1],):
                raise PolicyFileError(f"{path}: embedding of shape {w.shape}, expected ({d}, ·)")
        wi, bi, wh = self._gates
        width = sum(w.shape[1] for w, _ in self._embed)
        gates = (3 if self.spec.cell == "gru" else 4) * self.spec.hidden
        if (
            wi.shape != (width, gates)
            or bi.shape != (gates,)
            or wh.shape != (self.spec.hidden, gates)
        ):
            raise PolicyFileError(
                f"{path}: recurrent cell of shape {wi.shape}, expected ({width}, {gates})"
            )


class RecurrentActor:
    """A :class:`RecurrentPolicy` with its carry: ``o_t``, ``a_{t-1}`` and ``r_{t-1}`` go in
    at each step; the carry restarts from zero at :meth:`reset` (an episode's start)."""

    def __init__(self, policy: RecurrentPolicy):
        self.policy = policy
        self.reset()

    def reset(self) -> None:
        p = self.policy
        self.carry = np.zeros(p.spec.carry_dim, np.float32)
        self.prev_action = np.zeros(p.input.act_dim, np.float32)
        self.prev_reward = 0.0
        self._next: tuple[object, np.ndarray] | None = None  # (obs, carry after it)
        self._last: tuple | None = None  # (obs, a_{t-1}, r_{t-1}, carry) of the last input

    @property
    def last_input(self) -> np.ndarray | None:
        """The step input ``[o_t, a_{t-1}, r_{t-1}]`` of the last :meth:`input` (what an
        exported model is fed beside :attr:`last_carry`)."""
        if self._last is None:
            return None
        obs, prev_action, prev_reward, _ = self._last
        parts = [np.asarray(obs, np.float32), prev_action]
        if self.policy.spec.rew_embed:
            parts.append(np.asarray([prev_reward], np.float32))
        return np.concatenate(parts)

    @property
    def last_carry(self) -> np.ndarray | None:
        """The carry before the step of :attr:`last_input`."""
        return None if self._last is None else self._last[3]

    def _advance(self, obs) -> np.ndarray:
        self._last = (obs, self.prev_action, self.prev_reward, self.carry)
        if self._next is None or self._next[0] is not obs:
            self._next = (
                obs,
                self.policy.step(self.carry, obs, self.prev_action, self.prev_reward),
            )
        return self._next[1]

    def input(self, obs, info=None) -> np.ndarray:
        """``z_t``: the encoder's output after ``obs`` (not yet committed)."""
        return self._advance(obs)[-self.policy.spec.hidden :]

    def push(self, obs, action, reward: float = 0.0) -> None:
        """Commit step t: ``obs`` was seen, ``action`` taken, ``reward`` received."""
        self.carry = self._advance(obs)
        self._next = None
        self.prev_action = np.asarray(action, np.float32)
        self.prev_reward = float(reward)

    def observe_reward(self, reward: float) -> None:
        """The reward of the last :meth:`act`, the next step's ``r_{t-1}``."""
        self.prev_reward = float(reward)

    def act(self, obs, info=None) -> np.ndarray:
        """The deterministic action in [-1, 1]; the step is committed with reward 0 until
        :meth:`observe_reward` says otherwise."""
        a = self.policy.act(self.input(obs))
        if not np.all(np.isfinite(a)):
            raise GuidedRLError(f"policy produced a non-finite action {a.tolist()}")
        self.push(obs, a)
        return a

    def explore(self, obs, info, rng: np.random.Generator) -> np.ndarray:
        return self.policy.explore(self.input(obs), rng)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.policy.to_env(self.act(obs))

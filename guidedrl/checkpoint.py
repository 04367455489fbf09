"""Agent checkpoints without pickle: every leaf of the agent pytree in safetensors.

Each leaf is named by its path in the tree (``critic/params/q/hidden_0/kernel``,
``actor_opt/0/mu/...``); PRNG keys are stored as their raw ``key_data``. Loading builds
a fresh template agent from the config, checks every name, shape and dtype against the
file, and unflattens onto the template's structure: nothing in the file is executed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import jax
import numpy as np

from guidedrl.errors import PolicyFileError

CHECKPOINT_FORMAT = "guidedrl-agent"
CHECKPOINT_VERSION = 1


def _name(path) -> str:
    parts = []
    for p in path:
        for attr in ("key", "name", "idx"):
            if hasattr(p, attr):
                parts.append(str(getattr(p, attr)))
                break
        else:
            parts.append(str(p))
    return "/".join(parts)


def _is_key(leaf) -> bool:
    return isinstance(leaf, jax.Array) and jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key)


def flatten_agent(agent: Any) -> dict[str, np.ndarray]:
    leaves, _ = jax.tree_util.tree_flatten_with_path(agent)
    out: dict[str, np.ndarray] = {}
    for path, leaf in leaves:
        value = jax.random.key_data(leaf) if _is_key(leaf) else leaf
        # np.array, not np.ascontiguousarray: the latter turns 0-d scalars into shape (1,).
        out[_name(path)] = np.array(jax.device_get(value), order="C")
    return out


def save_agent(path: str | Path, agent: Any, meta: dict[str, Any]) -> None:
    """Write ``agent`` atomically: temporary file, fsync, rename."""
    from safetensors.numpy import save_file

    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    metadata = {
        "format": CHECKPOINT_FORMAT,
        "format_version": str(CHECKPOINT_VERSION),
        "jax_version": jax.__version__,
        "meta": json.dumps(meta),
    }
    save_file(flatten_agent(agent), str(tmp), metadata=metadata)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    tmp.replace(path)


def load_agent(path: str | Path, template: Any) -> tuple[Any, dict[str, Any]]:
    """Restore an agent saved by :func:`save_agent` onto ``template``'s structure."""
    from safetensors import safe_open

    path = Path(path)
    try:
        with safe_open(str(path), framework="numpy") as f:
            metadata = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118
    except Exception as e:
        raise PolicyFileError(f"{path} is not a valid safetensors file ({e})") from None
    if metadata.get("format") != CHECKPOINT_FORMAT:
        raise PolicyFileError(f"{path} is not a guidedrl agent checkpoint")
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    restored = []
    for p, leaf in leaves:
        name = _name(p)
        if name not in tensors:
            raise PolicyFileError(f"{path} lacks {name}")
        expect = jax.random.key_data(leaf) if _is_key(leaf) else leaf
        value = tensors.pop(name)
        if value.shape != expect.shape or value.dtype != expect.dtype:
            raise PolicyFileError(
                f"{path}: {name} is {value.dtype}{list(value.shape)}, "
                f"expected {expect.dtype}{list(expect.shape)}"
            )
        restored.append(
            jax.random.wrap_key_data(value) if _is_key(leaf) else jax.numpy.asarray(value)
        )
    if tensors:
        raise PolicyFileError(f"{path} has unexpected entries: {sorted(tensors)[:3]}")
    return jax.tree_util.tree_unflatten(treedef, restored), json.loads(metadata["meta"])

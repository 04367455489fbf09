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


# --- run checkpoints: agent + replay buffer + loop state -------------------------------

RUN_CHECKPOINT_FORMAT = "guidedrl-run-checkpoint"
RUN_CHECKPOINT_VERSION = 1
KEEP = 2  # complete checkpoints kept; the previous survives until the new one is complete


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_run_checkpoint(
    run_dir: Path, step: int, agent: Any, buffer_arrays: dict, manifest: dict[str, Any]
) -> Path:
    """Write ``checkpoints/step-<step>/``: data files first (fsynced), the manifest last.

    A checkpoint counts only once its ``manifest.json`` exists and every file matches the
    size and SHA-256 it records, so a kill at any moment leaves the previous one in force.
    """
    from safetensors.numpy import save_file

    root = run_dir / "checkpoints"
    ckpt = root / f"step-{step:010d}"
    if ckpt.exists():
        import shutil

        shutil.rmtree(ckpt)
    ckpt.mkdir(parents=True)
    save_agent(ckpt / "agent.safetensors", agent, {"step": step})
    tmp = ckpt / "buffer.safetensors.tmp"
    save_file(
        {k: np.ascontiguousarray(v) for k, v in buffer_arrays.items()},
        str(tmp),
        metadata={"format": "guidedrl-buffer"},
    )
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    tmp.replace(ckpt / "buffer.safetensors")
    files = {}
    for name in ("agent.safetensors", "buffer.safetensors"):
        p = ckpt / name
        files[name] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
    full = {
        "format": RUN_CHECKPOINT_FORMAT,
        "format_version": RUN_CHECKPOINT_VERSION,
        "jax_version": jax.__version__,
        "step": step,
        "files": files,
        **manifest,
    }
    tmp = ckpt / "manifest.json.tmp"
    with open(tmp, "w") as f:
        json.dump(full, f)
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(ckpt / "manifest.json")
    _fsync_dir(ckpt)
    _fsync_dir(root)
    complete = sorted(p for p in root.iterdir() if (p / "manifest.json").is_file())
    for old in complete[:-KEEP]:
        import shutil

        shutil.rmtree(old, ignore_errors=True)
    return ckpt


def check_run_checkpoint(ckpt: Path) -> dict[str, Any]:
    """The manifest of a complete, untampered checkpoint; :class:`PolicyFileError` if not."""
    try:
        manifest = json.loads((ckpt / "manifest.json").read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise PolicyFileError(f"{ckpt}: no readable manifest ({e})") from None
    if manifest.get("format") != RUN_CHECKPOINT_FORMAT:
        raise PolicyFileError(f"{ckpt}: not a guidedrl run checkpoint")
    if manifest.get("format_version") != RUN_CHECKPOINT_VERSION:
        raise PolicyFileError(
            f"{ckpt}: checkpoint format version "
            f"{manifest.get('format_version')!r}, expected {RUN_CHECKPOINT_VERSION}"
        )
    for name, info in manifest.get("files", {}).items():
        p = ckpt / name
        if not p.is_file() or p.stat().st_size != info["bytes"] or _sha256(p) != info["sha256"]:
            raise PolicyFileError(f"{p} is truncated or modified (size/SHA-256 mismatch)")
    return manifest


def latest_run_checkpoint(run_dir: Path, log=None) -> tuple[Path, dict[str, Any]] | None:
    """The newest complete checkpoint of ``run_dir``, skipping (and reporting) bad ones."""
    root = run_dir / "checkpoints"
    if not root.is_dir():
        return None
    for ckpt in sorted(root.iterdir(), reverse=True):
        if not ckpt.is_dir():
            continue
        try:
            return ckpt, check_run_checkpoint(ckpt)
        except PolicyFileError as e:
            if log is not None:
                log(f"skipping checkpoint: {e}")
    return None


def read_buffer_arrays(ckpt: Path) -> dict[str, np.ndarray]:
    from safetensors.numpy import load_file

    return load_file(str(ckpt / "buffer.safetensors"))

"""Agent checkpoints without pickle: every leaf of the agent pytree in safetensors.

Each leaf is named by its path in the tree (``critic/params/q/hidden_0/kernel``,
``actor_opt/0/mu/...``); PRNG keys are stored as their raw ``key_data`` with the name of
their implementation in the metadata, and come back in that implementation (a run keeps
the PRNG it started with, whatever the default has become since). Loading builds
a fresh template agent from the config, checks every name, shape and dtype against the
file, and unflattens onto the template's structure: nothing in the file is executed.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jax
import numpy as np

from guidedrl.errors import PolicyFileError
from guidedrl.files import atomic_write, fsync_dir, save_safetensors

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


def key_impls(agent: Any) -> dict[str, str]:
    """``{leaf name: PRNG implementation}`` for every key in ``agent``."""
    leaves, _ = jax.tree_util.tree_flatten_with_path(agent)
    return {_name(p): str(jax.random.key_impl(leaf)) for p, leaf in leaves if _is_key(leaf)}


# Files written before the implementation was recorded held threefry or rbg keys, which
# their key_data shapes tell apart.
_IMPL_BY_SHAPE = {(2,): "threefry2x32", (4,): "rbg"}


def flatten_agent(agent: Any) -> dict[str, np.ndarray]:
    leaves, _ = jax.tree_util.tree_flatten_with_path(agent)
    out: dict[str, np.ndarray] = {}
    for path, leaf in leaves:
        value = jax.random.key_data(leaf) if _is_key(leaf) else leaf
        # np.array, not np.ascontiguousarray: the latter turns 0-d scalars into shape (1,).
        out[_name(path)] = np.array(jax.device_get(value), order="C")
    return out


def _agent_metadata(agent: Any, meta: dict[str, Any]) -> dict[str, str]:
    return {
        "format": CHECKPOINT_FORMAT,
        "format_version": str(CHECKPOINT_VERSION),
        "jax_version": jax.__version__,
        "meta": json.dumps(meta),
        "key_impls": json.dumps(key_impls(agent)),
    }


def save_agent(path: str | Path, agent: Any, meta: dict[str, Any]) -> None:
    """Write ``agent`` atomically: temporary file, fsync, rename."""
    save_safetensors(path, flatten_agent(agent), _agent_metadata(agent, meta))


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
    try:
        impls = json.loads(metadata.get("key_impls", "{}"))
        assert isinstance(impls, dict)
    except (ValueError, AssertionError):
        raise PolicyFileError(f"{path}: unreadable key_impls metadata") from None
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    restored = []
    for p, leaf in leaves:
        name = _name(p)
        if name not in tensors:
            raise PolicyFileError(f"{path} lacks {name}")
        value = tensors.pop(name)
        if _is_key(leaf):
            impl = impls.get(name) or _IMPL_BY_SHAPE.get(
                value.shape, str(jax.random.key_impl(leaf))
            )
            try:
                expect = jax.random.key_data(jax.random.key(0, impl=impl))
            except (ValueError, TypeError, KeyError):
                raise PolicyFileError(f"{path}: {name} has unknown PRNG {impl!r}") from None
        else:
            expect = leaf
        if value.shape != expect.shape or value.dtype != expect.dtype:
            raise PolicyFileError(
                f"{path}: {name} is {value.dtype}{list(value.shape)}, "
                f"expected {expect.dtype}{list(expect.shape)}"
            )
        restored.append(
            jax.random.wrap_key_data(value, impl=impl)
            if _is_key(leaf)
            else jax.numpy.asarray(value)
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


def _write_safetensors(path: Path, tensors: dict[str, np.ndarray], metadata: dict) -> dict:
    """Atomic write (tmp + fsync + rename); returns the file's size and SHA-256."""
    save_safetensors(path, {k: np.array(v, order="C") for k, v in tensors.items()}, metadata)
    return {"bytes": path.stat().st_size, "sha256": _sha256(path)}


def write_run_checkpoint(
    run_dir: Path, step: int, agent: Any, buffer: Any, manifest: dict[str, Any]
) -> Path:
    """Write ``checkpoints/step-<step>/``: data files first (fsynced), the manifest last.

    The replay buffer is stored incrementally: each checkpoint writes only the rows added
    since the previous one, as an immutable chunk under ``checkpoints/buffer/``, and its
    manifest lists the chunks that cover what the ring still holds. A checkpoint counts
    only once its ``manifest.json`` exists and every file it names matches the size and
    SHA-256 recorded there, so a kill at any moment leaves the previous one in force.
    """
    import shutil

    root = run_dir / "checkpoints"
    chunk_dir = root / "buffer"
    chunk_dir.mkdir(parents=True, exist_ok=True)
    ckpt = root / f"step-{step:010d}"
    if ckpt.exists():
        shutil.rmtree(ckpt)
    ckpt.mkdir()
    files = {
        "agent.safetensors": _write_safetensors(
            ckpt / "agent.safetensors",
            flatten_agent(agent),
            _agent_metadata(agent, {"step": step}),
        )
    }

    oldest = max(0, buffer.total - buffer.capacity)
    previous = _newest_manifest(root)
    chunks = []
    if previous is not None:
        chunks = [c for c in previous["buffer_chunks"] if c["stop"] > oldest]
    start = chunks[-1]["stop"] if chunks else oldest
    if chunks and chunks[0]["start"] < oldest:  # its head was overwritten: keep the tail only
        chunks[0] = {**chunks[0], "skip": oldest - chunks[0]["start"]}
    if buffer.total > start:
        name = f"rows-{start:012d}-{buffer.total:012d}.safetensors"
        info = _write_safetensors(
            chunk_dir / name, buffer.rows(start, buffer.total), {"format": "guidedrl-buffer-chunk"}
        )
        chunks.append({"file": name, "start": start, "stop": buffer.total, **info})
    full = {
        "format": RUN_CHECKPOINT_FORMAT,
        "format_version": RUN_CHECKPOINT_VERSION,
        "jax_version": jax.__version__,
        "step": step,
        "files": files,
        "buffer_total": buffer.total,
        "buffer_chunks": chunks,
        **manifest,
    }
    with atomic_write(ckpt / "manifest.json") as tmp:
        tmp.write_text(json.dumps(full))
    fsync_dir(ckpt)
    fsync_dir(root)
    _prune(root)
    return ckpt


def _newest_manifest(root: Path) -> dict[str, Any] | None:
    """The newest manifest, unverified: this process wrote it (or resumed from it)."""
    for p in sorted(root.glob("step-*"), reverse=True):
        if (p / "manifest.json").is_file():
            return json.loads((p / "manifest.json").read_text())
    return None


def discard_checkpoints_after(run_dir: Path, step: int) -> None:
    """Remove checkpoints newer than the one a run resumed from (they failed to verify)."""
    import shutil

    for p in (run_dir / "checkpoints").glob("step-*"):
        if int(p.name.removeprefix("step-")) > step:
            shutil.rmtree(p, ignore_errors=True)


def _prune(root: Path) -> None:
    """Keep the newest :data:`KEEP` complete checkpoints and the chunks they use."""
    import shutil

    steps = sorted(p for p in root.iterdir() if p.name.startswith("step-"))
    complete = [p for p in steps if (p / "manifest.json").is_file()]
    keep = complete[-KEEP:]
    for p in steps:
        if p not in keep and (p in complete or p < keep[0]):
            shutil.rmtree(p, ignore_errors=True)
    used = set()
    for p in keep:
        used |= {c["file"] for c in json.loads((p / "manifest.json").read_text())["buffer_chunks"]}
    for f in (root / "buffer").iterdir():
        if f.name not in used and not f.name.endswith(".tmp"):
            f.unlink()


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
    named = [(ckpt / n, i) for n, i in manifest.get("files", {}).items()]
    named += [(ckpt.parent / "buffer" / c["file"], c) for c in manifest.get("buffer_chunks", [])]
    for p, info in named:
        if not p.is_file():
            raise PolicyFileError(f"{p} is missing (named by {ckpt.name}/manifest.json)")
        if p.stat().st_size != info["bytes"] or _sha256(p) != info["sha256"]:
            raise PolicyFileError(f"{p} is truncated or modified (size/SHA-256 mismatch)")
    return manifest


def latest_run_checkpoint(run_dir: Path, log=None) -> tuple[Path, dict[str, Any]] | None:
    """The newest complete checkpoint of ``run_dir``, skipping (and reporting) bad ones."""
    root = run_dir / "checkpoints"
    if not root.is_dir():
        return None
    for ckpt in sorted(root.glob("step-*"), reverse=True):  # not buffer/: no checkpoint
        if not ckpt.is_dir():
            continue
        try:
            return ckpt, check_run_checkpoint(ckpt)
        except PolicyFileError as e:
            if log is not None:
                log(f"skipping checkpoint: {e}")
    return None


def restore_buffer(ckpt: Path, manifest: dict[str, Any], buffer: Any) -> None:
    """Refill ``buffer`` from the chunks a (checked) checkpoint names."""
    from safetensors.numpy import load_file

    for c in manifest["buffer_chunks"]:
        arrays = load_file(str(ckpt.parent / "buffer" / c["file"]))
        skip = c.get("skip", 0)
        buffer.restore_rows(c["start"] + skip, {k: v[skip:] for k, v in arrays.items()})
    buffer.set_counters(manifest["buffer_total"])

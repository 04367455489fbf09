"""Where a run ran, as its ``config.json`` records it beside what it is: the package and
library versions, the CPU's vector instruction set and, for a user's ``module:id``, the
module's file. None of it is part of the run's identity (:func:`without_provenance`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

# Keys of config.json that say where a run ran, not what it is: the package version, the
# versions of the libraries that decide its numbers (PROVENANCE_PACKAGES) and the CPU's
# vector instruction set (XLA compiles for the host's: the same run gives other last bits
# on an AVX-512 CPU than on an AVX2-only one), and for a user's ``module:id`` the module's
# file and hash (guidedrl.envs.making.module_record). Every reader of config.json leaves
# them out of the run's identity.
PROVENANCE = frozenset({"guidedrl_version", "versions", "cpu", "env_module"})
# The libraries whose release can move a run's numbers on the same CPU: MuJoCo's physics
# (4.1.0 changes Hopper's returns in the last bits), XLA's kernels, NumPy's reductions.
# constraints.txt pins them for the committed goldens and results.
PROVENANCE_PACKAGES = ("jax", "jaxlib", "numpy", "mujoco", "gymnasium", "flax", "optax")


def provenance() -> dict[str, Any]:
    """What a new run's ``config.json`` records of where it ran (:data:`PROVENANCE`)."""
    from importlib.metadata import PackageNotFoundError, version

    import guidedrl

    versions = {}
    for name in PROVENANCE_PACKAGES:
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            versions[name] = None
    return {"guidedrl_version": guidedrl.__version__, "versions": versions, "cpu": cpu()}


def cpu() -> dict[str, str]:
    """The CPU a run's numbers depend on: its model and the widest vector instruction set
    XLA can compile for (``avx512``, ``avx2``, ``avx``, ``sse``; off x86 the machine, e.g.
    ``arm64``; ``unknown`` where the CPU's flags cannot be read)."""
    import platform

    model, flags = platform.processor() or platform.machine(), set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
                break
    except OSError:  # not Linux
        pass
    if platform.machine().lower() not in ("x86_64", "amd64", "i386", "i686"):
        isa = platform.machine()
    elif not flags:
        isa = "unknown"
    else:
        isa = next((i for i in ("avx512f", "avx2", "avx") if i in flags), "sse")
    return {"model": model, "isa": isa.removesuffix("f")}


def without_provenance(saved: dict[str, Any]) -> dict[str, Any]:
    """A saved config.json less its :data:`PROVENANCE` keys: what TrainConfig reads."""
    return {k: v for k, v in saved.items() if k not in PROVENANCE}


def current_names(saved: dict[str, Any]) -> dict[str, Any]:
    """A saved config.json with the values renamed since it was written, as this version
    writes them: ``policy_input`` ``"observation"`` (until 0.6) is ``"history"``."""
    if saved.get("policy_input") == "observation":
        return {**saved, "policy_input": "history"}
    return saved


def source_stamp() -> str:
    """A stamp of the guidedrl package's source files (paths, sizes, modification times):
    it changes when the code under a long-running process is edited, which a study's
    driver notes (its new runs import the new code)."""
    import hashlib

    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        st = f.stat()
        digest.update(f"{f.relative_to(root)}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return digest.hexdigest()[:16]

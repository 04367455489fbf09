"""The Ray backend of the runner: every run a Ray task, on a cluster that may lose nodes.

- **One task per run**: one CPU, a fresh worker process (``max_calls=1``), on the
  cluster at ``address`` or on a local Ray instance with ``workers`` CPUs.
- **A lost worker or node is retried**, at most ``retries`` times per run: a task that
  ends in Ray's ``WorkerCrashedError`` (its process died: killed, out of memory, a hard
  exit) or ``NodeDiedError`` (its node was pre-empted, rebooted, cut off) is submitted
  again, and resumes from the run's last complete checkpoint (a resumed run is exact:
  its ``progress.csv`` equals an uninterrupted one). The new try waits up to
  :data:`LOCK_WAIT_S` for the run's lock, which the lost worker holds until it notices
  that its node is gone. A run that fails for its own
  reasons (an exception: a bad config, a NaN) returns its failure as its result and is
  never retried.
- **Nothing is written where the driver cannot see it**: the driver writes a token file,
  ``.guidedrl-driver-<token>``, in the directory that holds every run of the call; a
  task that does not find it, with its contents, on its node refuses to train
  (``refused: node ID on HOST does not see DIR ...``). The run is submitted again to the
  other nodes (Ray's ``ray.io/node-id`` label, ``!in(...)`` of every node that refused),
  the study's summary names the node, and a run no node can see is failed.
- **Paths on nodes that mount the shared filesystem elsewhere**: ``GUIDEDRL_PATH_MAP``
  in a node's environment (``DRIVER_PREFIX=NODE_PREFIX``, several joined by
  ``os.pathsep``) maps the driver's paths to the node's before the check above.
- **A user's environment module reaches every worker**: a ``module:id`` whose module is
  not installed (a file or package found on the driver's path, such as its working
  directory) is shipped to the job's workers through Ray's ``runtime_env``
  ``py_modules``. When the caller has initialised Ray itself, its ``ray.init`` must
  ship it (``runtime_env={"py_modules": [...]}``), or every node must have it.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import socket
import sys
import sysconfig
import uuid
from dataclasses import dataclass
from pathlib import Path

from guidedrl.config import TrainConfig
from guidedrl.errors import GuidedRLError
from guidedrl.experiments.one_run import from_portable, portable, train_one
from guidedrl.experiments.status import Kind, RunStatus, failed

REFUSED = "refused: "
TOKEN_PREFIX = ".guidedrl-driver-"
PATH_MAP = "GUIDEDRL_PATH_MAP"
NODE_LABEL = "ray.io/node-id"
DEFAULT_RETRIES = 2
LOCK_WAIT_S = 120.0  # how long a retry waits for the lost attempt's worker to let go
_LOST = ("WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError")


def require_ray():
    """Import Ray or say how to install it."""
    try:
        import ray
    except ImportError:
        raise GuidedRLError(
            "the ray backend needs Ray, which is not installed: pip install 'guidedrl[ray]'"
        ) from None
    return ray


def map_path(path: str, mapping: str | None = None) -> str:
    """``path`` as this node sees it, by ``GUIDEDRL_PATH_MAP`` (or ``mapping``)."""
    mapping = os.environ.get(PATH_MAP, "") if mapping is None else mapping
    for pair in filter(None, mapping.split(os.pathsep)):
        driver, sep, node = pair.partition("=")
        driver = driver.rstrip("/")
        if not sep or not driver:
            raise GuidedRLError(f"{PATH_MAP} entry {pair!r}: expected DRIVER_PREFIX=NODE_PREFIX")
        if path == driver or path.startswith(driver + "/"):
            return node.rstrip("/") + path[len(driver) :]
    return path


@dataclass(frozen=True)
class Refusal:
    """What a task answers instead of a run's status on a node that does not see the run
    directories as the driver does: the node's id and one line that says so."""

    node: str
    line: str

    def __str__(self) -> str:
        return f"{REFUSED}{self.line}"


def run_on_node(data: dict, root: str, token: str, lock_wait: float = 0.0) -> RunStatus | Refusal:
    """The Ray task: check that this node sees the driver's ``root``, then train the run
    whose :func:`~guidedrl.experiments.one_run.portable` config is ``data`` (a node may
    run newer code than the driver)."""
    import ray

    seen_root = map_path(root)
    mark = Path(seen_root) / f"{TOKEN_PREFIX}{token}"
    try:
        sees = mark.read_text().strip() == token
    except OSError:
        sees = False
    if not sees:
        node = ray.get_runtime_context().get_node_id()
        via = f" (mapped to {seen_root} by {PATH_MAP})" if seen_root != root else ""
        return Refusal(
            node,
            f"node {node} on {socket.gethostname()} does not see {root}{via} as "
            f"the driver does (no {mark.name} there); not trained there",
        )
    cfg = from_portable(data)
    if isinstance(cfg, RunStatus):
        return cfg
    return train_one(dataclasses.replace(cfg, out=map_path(cfg.out)), lock_wait)


def shipped_modules(env_id: str) -> list[str]:
    """The user module of a ``module:id`` to ship to workers: its file, or its top-level
    package's directory; none when it is installed (site-packages) or not a file."""
    module, sep, _ = env_id.partition(":")
    if not sep:
        return []
    top = module.split(".")[0]
    try:
        mod = sys.modules.get(top) or importlib.import_module(top)
    except ImportError:
        return []  # the run fails on its node with the import error, as it would here
    file = getattr(mod, "__file__", None)
    if not file:
        return []
    path = Path(file).resolve()
    path = path.parent if path.name == "__init__.py" else path
    installed = {sysconfig.get_paths()[k] for k in ("purelib", "platlib")}
    if any(path.is_relative_to(Path(p).resolve()) for p in installed):
        return []
    return [str(path)]


def _seeing_root(runs: list[TrainConfig]) -> Path:
    """The deepest directory holding every run of the call."""
    return Path(os.path.commonpath([str(Path(c.run_dir).resolve().parent) for c in runs]))


class RayPool:
    """Every run a Ray task; Ray queues them by CPU, so every run is submitted at once."""

    def __init__(
        self,
        workers: int,
        address: str | None,
        runs: list[TrainConfig],
        retries: int = DEFAULT_RETRIES,
        notify=print,
    ):
        ray = self._ray = require_ray()
        self._owned = not ray.is_initialized()
        modules = sorted({m for env in {c.env for c in runs} for m in shipped_modules(env)})
        if self._owned:
            options = {"log_to_driver": False}
            if modules:  # Ray uploads them once; every worker of this job imports them
                options["runtime_env"] = {"py_modules": modules}
            try:
                if address is None:
                    # "local": a new instance even where a cluster runs on this machine
                    ray.init("local", num_cpus=workers, include_dashboard=False, **options)
                else:
                    ray.init(address=address, **options)
            except (ConnectionError, RuntimeError, ValueError) as e:
                where = f"the Ray cluster at {address}" if address else "a local Ray instance"
                raise GuidedRLError(f"cannot start or join {where}: {e}") from None
        self.slots = int(ray.cluster_resources().get("CPU", workers))
        self.retries, self.notify = retries, notify
        self._remote = ray.remote(num_cpus=1, max_calls=1, max_retries=0)(run_on_node)
        self._lost = tuple(getattr(ray.exceptions, n) for n in _LOST if hasattr(ray.exceptions, n))
        self._refs: dict = {}  # ObjectRef -> (config, tries)
        self.blind: dict[str, str] = {}  # node id -> its refusal
        self.refused: dict[str, int] = {}  # node id -> runs it refused
        self.token = uuid.uuid4().hex
        self.root = str(_seeing_root(runs))
        self._mark = Path(self.root) / f"{TOKEN_PREFIX}{self.token}"
        try:
            self._mark.parent.mkdir(parents=True, exist_ok=True)
            self._mark.write_text(self.token + "\n")
        except OSError as e:
            self.close()
            raise GuidedRLError(f"cannot write the driver's token in {self.root}: {e}") from None

    def free(self) -> bool:
        return True

    def start(self, cfg: TrainConfig, tries: int = 1) -> None:
        options: dict = {}
        if self.blind:
            options["label_selector"] = {NODE_LABEL: f"!in({','.join(sorted(self.blind))})"}
        remote = self._remote.options(**options) if options else self._remote
        wait = LOCK_WAIT_S if tries > 1 else 0.0
        self._refs[remote.remote(portable(cfg), self.root, self.token, wait)] = (cfg, tries)

    def wait(self, timeout: float) -> list[tuple[TrainConfig, RunStatus]]:
        if not self._refs:
            return []
        ready, _ = self._ray.wait(
            list(self._refs), num_returns=len(self._refs), timeout=timeout, fetch_local=False
        )
        finished = []
        for ref in ready:
            cfg, tries = self._refs.pop(ref)
            status = self._status(ref, cfg, tries)
            if status is not None:
                finished.append((cfg, status))
        return finished

    def _status(self, ref, cfg: TrainConfig, tries: int) -> RunStatus | None:
        """A finished task's status, or None when its run was submitted again."""
        try:
            status = self._ray.get(ref)
        except self._lost as e:
            why = f"{type(e).__name__}: {str(e).splitlines()[0]}"
            if tries <= self.retries:
                self.notify(
                    f"{cfg.run_dir}: lost its worker or node (try {tries} of "
                    f"{self.retries + 1}: {why}); again, from its last checkpoint"
                )
                self.start(cfg, tries + 1)
                return None
            return failed(f"lost its worker or node on each of {tries} tries; last: {why}")
        except Exception as e:
            return failed(f"{type(e).__name__}: {str(e).splitlines()[0]}")
        if not isinstance(status, Refusal):
            if tries > 1 and status.kind is Kind.IN_USE:  # the lost attempt's lock outlived it
                return failed(
                    f"after its node was lost, {cfg.run_dir} is still held "
                    f"({status.holder}) after {LOCK_WAIT_S:.0f} s; "
                    "run the study again once that lock is gone (docs/scale.md)"
                )
            return status
        node, line = status.node, status.line
        if node not in self.blind:
            self.notify(line)
        self.blind[node] = line
        self.refused[node] = self.refused.get(node, 0) + 1
        if not self._seeing_nodes():
            return failed(f"{line}, and no other node of the cluster is left to train it")
        self.start(cfg, tries)
        return None

    def _seeing_nodes(self) -> list[str]:
        """Alive nodes with CPUs that have not refused a run."""
        return [
            n["NodeID"]
            for n in self._ray.nodes()
            if n.get("Alive") and n.get("Resources", {}).get("CPU", 0) > 0
            and n["NodeID"] not in self.blind
        ]  # fmt: skip

    def notes(self) -> list[str]:
        """One line per node that refused runs, for the study's summary."""
        return [
            f"{self.blind[node]} ({count} run{'s' if count > 1 else ''} refused there and "
            "sent to other nodes)"
            for node, count in self.refused.items()
        ]

    def close(self) -> None:
        for ref in self._refs:
            try:
                self._ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - the cluster already gone: nothing to stop
                pass
        self._refs.clear()
        self._mark.unlink(missing_ok=True)
        if self._owned:
            self._ray.shutdown()


__all__ = [
    "DEFAULT_RETRIES",
    "PATH_MAP",
    "RayPool",
    "Refusal",
    "map_path",
    "require_ray",
    "run_on_node",
]

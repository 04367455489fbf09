"""What the Ray backend costs per run, against the local backend, on this machine.

One small study (``--runs`` runs of SAC on POMDP-InvertedDoublePendulum, ``--steps``
steps each) is trained, in turn, by the local backend (``--workers`` processes), by Ray
on a simulated two-node cluster (``ray.cluster_utils.Cluster``: a head without CPUs and
two worker nodes of one CPU, joined by address as a user's cluster is; the time to start
the cluster is not counted, joining it is) and by a local Ray instance that the study
starts itself (counted). Each backend runs ``--repeats`` times, interleaved; every study
goes into a fresh directory. Prints the median wall time of each and the overhead per
run: (backend - local) / (runs per slot), since runs go ``--workers`` at a time.

    python benchmarks/ray_overhead.py --runs 6 --steps 1000 --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from guidedrl.experiments.study import run_study

STUDY = """\
tasks = ["InvertedDoublePendulum"]
observability = ["partial"]
seeds = {seeds}
budget = {steps}

[eval]
every = {steps}
episodes = 2

[defaults]
start-steps = 200
update-after = 200
hidden-sizes = [32, 32]
tensorboard = false

[algorithms.sac]
algo = "sac"
"""


def timed(path: Path, out: Path, **kw) -> float:
    t0 = time.perf_counter()
    summary = run_study(path, out=out, progress=False, log=lambda line: None, **kw)
    took = time.perf_counter() - t0
    assert summary.ok and len(summary.done) == len(summary.status), summary
    return took


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=6)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args()
    from ray.cluster_utils import Cluster

    tmp = Path(tempfile.mkdtemp(prefix="ray-overhead-"))
    path = tmp / "study.toml"
    path.write_text(STUDY.format(seeds=a.runs, steps=a.steps))
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    for _ in range(a.workers):
        cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    times: dict[str, list[float]] = {"local": [], "ray cluster": [], "ray local instance": []}
    try:
        for k in range(a.repeats):
            times["local"].append(timed(path, tmp / f"local{k}", workers=a.workers))
            times["ray cluster"].append(
                timed(path, tmp / f"cluster{k}", backend="ray", address=cluster.address)
            )
            times["ray local instance"].append(
                timed(path, tmp / f"instance{k}", backend="ray", workers=a.workers)
            )
    finally:
        cluster.shutdown()
    per_slot = a.runs / a.workers
    local = statistics.median(times["local"])
    print(f"{a.runs} runs x {a.steps} steps, {a.workers} at a time, {a.repeats} repeats")
    for name, ts in times.items():
        med = statistics.median(ts)
        extra = "" if name == "local" else f"; overhead per run {(med - local) / per_slot:+.1f} s"
        print(f"{name:>20}: median {med:6.1f} s (all: {', '.join(f'{t:.1f}' for t in ts)}){extra}")


if __name__ == "__main__":
    main()

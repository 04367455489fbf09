"""Learning check of guided SAC on guidedrl/POMDP-Hopper-v4 (issue 3).

Same seeds and budget for guided SAC, asymmetric SAC, SAC with H = 4 and SAC with H = 0,
all with their default flags. Resumable: finished runs are skipped. The runs live where
the POMDP study (scripts/pomdp_study.sh) puts the same configs,
``RUNS/<task>-partial/<algorithm>/seed<k>``, so each is trained once for both.

    python scripts/hopper_guided_check.py --steps 100000 --seeds 0 1 2 --workers 2
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

from guidedrl.config import TrainConfig
from guidedrl.experiments.report import make_report
from guidedrl.experiments.runner import run_all
from guidedrl.experiments.status import Kind

# Directory names as in studies/thesis.toml (sac, guided-sac) and ablations.toml.
CONDITIONS = {
    "guided-sac": dict(algo="guided-sac"),
    "asym-sac": dict(algo="asym-sac"),
    "sac-h4": dict(algo="sac", history=4),
    "sac": dict(algo="sac", history=0),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="guidedrl/POMDP-Hopper-v4")
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="results/hopper-guided", help="table and report")
    p.add_argument("--runs", default="results/pomdp", help="where the run directories go")
    a = p.parse_args()
    out = Path(a.out)
    cell = Path(a.runs) / f"{a.env.split('POMDP-')[-1].rsplit('-', 1)[0]}-partial"
    configs = [
        TrainConfig(env=a.env, steps=a.steps, seed=s, out=str(cell / n / f"seed{s}"), **kw)
        for s in a.seeds
        for n, kw in CONDITIONS.items()
    ]
    status = run_all(configs, a.workers)
    failed = [d for d, s in status.items() if s.kind is Kind.FAILED]
    if failed:
        print(f"{len(failed)} runs failed: {failed}", file=sys.stderr)
    done = [c.run_dir for c in configs if (Path(c.run_dir) / "policy.safetensors").is_file()]
    make_report(done, out / "report")  # table.md/.csv with IQM and CIs, curves.png
    table = (out / "report" / "table.md").read_text()
    cmd = "python " + " ".join(sys.argv)
    machine = platform.processor() or platform.machine()
    (out / "table.md").write_text(
        f"# {a.env}: guided SAC vs baselines\n\nCommand: `{cmd}`  \nBudget: {a.steps:,} env "
        f"steps per run, seeds {a.seeds}, default flags of each algorithm, deterministic "
        f"evaluation every 10,000 steps for 10 episodes.  \nMachine: {machine}, "
        f"2 cores, {a.workers} single-threaded runs at a time. Curves: report/curves.png. "
        f"Runs: {cell}/.\n\n"
        f"{table}\n"
    )
    print(table)


if __name__ == "__main__":
    main()

"""Learning-curve plots from run directories (Spinning Up style: group runs by condition)."""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from guidedrl.errors import GuidedRLError


def read_progress(run_dir: str | Path) -> dict[str, np.ndarray]:
    path = Path(run_dir) / "progress.csv"
    if not path.is_file():
        raise GuidedRLError(f"no progress.csv in {run_dir}")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise GuidedRLError(f"{path} has no evaluation rows yet")
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}


def run_label(cfg: dict) -> str:
    """A condition's name: the algorithm and its history length."""
    return f"{cfg['algo']} H={cfg.get('history') or 0}"


def plot_runs(run_dirs: list[str], out: str | Path) -> Path:
    """One panel per environment; per algorithm the mean over seeds and a ±1 std band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for d in run_dirs:
        cfg_path = Path(d) / "config.json"
        if not cfg_path.is_file():
            raise GuidedRLError(f"{d} is not a run directory (no config.json)")
        cfg = json.loads(cfg_path.read_text())
        label = run_label(cfg)
        groups[cfg["env"]][label].append(read_progress(d))
    fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 4), squeeze=False)
    for ax, (env, by_algo) in zip(axes[0], sorted(groups.items()), strict=True):
        for label, runs in sorted(by_algo.items()):
            n = min(len(r["step"]) for r in runs)
            steps = runs[0]["step"][:n]
            ret = np.stack([r["eval_return_mean"][:n] for r in runs])
            mean, std = ret.mean(0), ret.std(0)
            ax.plot(steps, mean, label=f"{label} ({len(runs)} seed{'s' * (len(runs) > 1)})")
            ax.fill_between(steps, mean - std, mean + std, alpha=0.25)
        budget = int(max(r["step"][-1] for runs in by_algo.values() for r in runs))
        ax.set_title(f"{env} — {budget:,} steps")
        ax.set_xlabel("environment steps")
        ax.set_ylabel("evaluation return (deterministic)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out

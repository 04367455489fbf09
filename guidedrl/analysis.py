"""Result tables from run directories: final and maximum average return over seeds.

"Maximum average return" of a run is the best of its evaluation means (the original
work's statistic, biased upward); the final return is the last evaluation's mean. A
table cell is the mean ± standard deviation over seeds.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from guidedrl.plotting import read_progress


def run_label(cfg: dict) -> str:
    """A condition's name: the algorithm and, when it has one, its history length."""
    history = cfg.get("history") or 0
    return f"{cfg['algo']} H={history}"


def summarize(run_dirs: list[str | Path]) -> list[dict]:
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for d in run_dirs:
        cfg = json.loads((Path(d) / "config.json").read_text())
        groups[(cfg["env"], run_label(cfg))].append(read_progress(d))
    out = []
    for (env, label), runs in sorted(groups.items()):
        finals = np.array([r["eval_return_mean"][-1] for r in runs])
        maxes = np.array([np.nanmax(r["eval_return_mean"]) for r in runs])
        out.append(
            {
                "env": env,
                "condition": label,
                "seeds": len(runs),
                "steps": int(max(r["step"][-1] for r in runs)),
                "final_mean": finals.mean(),
                "final_std": finals.std(),
                "max_mean": maxes.mean(),
                "max_std": maxes.std(),
            }
        )
    return out


def markdown_table(rows: list[dict]) -> str:
    lines = [
        "| env | condition | seeds | steps | final return | max average return |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['env']} | {r['condition']} | {r['seeds']} | {r['steps']:,} | "
            f"{r['final_mean']:.1f} ± {r['final_std']:.1f} | "
            f"{r['max_mean']:.1f} ± {r['max_std']:.1f} |"
        )
    return "\n".join(lines)

"""Learning fidelity: our SAC vs Stable-Baselines3 SAC with identical hyperparameters.

Fully observable Hopper-v4 by default, 3 seeds x 100,000 steps: batch 100, Adam 1e-3,
[256, 256], gamma 0.99, tau 0.005, fixed alpha 0.2, 10,000 uniform-random steps and the
first update after them (SB3 cannot separate the two, so ours uses --update-after 10000
here too), 50 gradient steps every 50 env steps, deterministic evaluation every 10,000
steps for 10 episodes on a separate environment. Each (package, seed) writes its
evaluation curve to ``OUT/<package>-seed<k>.csv`` as it goes; finished ones are skipped
on a rerun. ``--jobs 2`` runs two at a time (one per core).

    python benchmarks/fidelity.py --out results/fidelity --seeds 0 1 2 --steps 100000
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

EVAL_EVERY, EVAL_EPISODES, START = 10_000, 10, 10_000


def run_sb3(env_id: str, seed: int, steps: int, out: Path) -> None:
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    eval_env = gym.make(env_id)

    class Evaluate(BaseCallback):
        def __init__(self):
            super().__init__()
            self.rows = []

        def _on_step(self) -> bool:
            if self.num_timesteps % EVAL_EVERY == 0:
                rets = []
                for k in range(EVAL_EPISODES):
                    obs, _ = eval_env.reset(seed=10_000 * seed + self.num_timesteps + k)
                    done, total = False, 0.0
                    while not done:
                        a, _ = self.model.predict(obs, deterministic=True)
                        obs, r, term, trunc, _ = eval_env.step(a)
                        total += float(r)
                        done = term or trunc
                    rets.append(total)
                self.rows.append((self.num_timesteps, float(np.mean(rets))))
            return True

    model = SAC(
        "MlpPolicy",
        gym.make(env_id),
        learning_rate=1e-3,
        buffer_size=1_000_000,
        learning_starts=START,
        batch_size=100,
        tau=0.005,
        gamma=0.99,
        train_freq=50,
        gradient_steps=50,
        ent_coef=0.2,
        policy_kwargs=dict(net_arch=[256, 256]),
        seed=seed,
        device="cpu",
        verbose=0,
    )
    cb = Evaluate()
    model.learn(steps, callback=cb)
    write(out, cb.rows)


def run_ours(env_id: str, seed: int, steps: int, out: Path) -> None:
    from guidedrl.config import TrainConfig
    from guidedrl.envs.ids import env_dir
    from guidedrl.training import train

    observability = "partial" if env_id.startswith("guidedrl/POMDP-") else "full"
    run = out.parent / f"{env_dir(env_id)}-{observability}" / "sac" / f"seed{seed}"  # layout
    cfg = TrainConfig(
        algo="sac",
        env=env_id,
        steps=steps,
        seed=seed,
        out=str(run),
        overwrite=True,
        start_steps=START,
        update_after=START,
        eval_every=EVAL_EVERY,
        eval_episodes=EVAL_EPISODES,
        progress=False,
    )
    train(cfg)
    rows = list(csv.DictReader(open(run / "progress.csv")))
    write(out, [(int(r["step"]), float(r["eval_return_mean"])) for r in rows])


def write(out: Path, rows) -> None:
    tmp = out.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "eval_return_mean"])
        w.writerows(rows)
    tmp.replace(out)


def summary(out_dir: Path, seeds) -> str:
    lines = [
        "| package | seeds | final return (mean ± std) | max average return (mean ± std) |",
        "|---|---|---|---|",
    ]
    for package in ("guidedrl", "sb3"):
        finals, maxes = [], []
        for s in seeds:
            f = out_dir / f"{package}-seed{s}.csv"
            if f.is_file():
                r = np.array([float(x["eval_return_mean"]) for x in csv.DictReader(open(f))])
                finals.append(r[-1])
                maxes.append(r.max())
        if finals:
            lines.append(
                f"| {package} | {len(finals)} | {np.mean(finals):.1f} ± "
                f"{np.std(finals):.1f} | {np.mean(maxes):.1f} ± {np.std(maxes):.1f} |"
            )
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="Hopper-v4")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--out", default="results/fidelity")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--only", default=None, help=argparse.SUPPRESS)
    a = p.parse_args()
    out_dir = Path(a.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if a.only:
        package, seed = a.only.split(":")
        target = out_dir / f"{package}-seed{seed}.csv"
        (run_ours if package == "guidedrl" else run_sb3)(a.env, int(seed), a.steps, target)
        return
    todo = [
        (pkg, s)
        for s in a.seeds
        for pkg in ("sb3", "guidedrl")
        if not (out_dir / f"{pkg}-seed{s}.csv").is_file()
    ]

    def one(job):
        pkg, s = job
        cmd = [
            sys.executable,
            __file__,
            "--env",
            a.env,
            "--steps",
            str(a.steps),
            "--out",
            str(out_dir),
            "--only",
            f"{pkg}:{s}",
        ]
        rc = subprocess.run(cmd).returncode
        print(f"{pkg} seed {s}: {'done' if rc == 0 else f'failed ({rc})'}", flush=True)

    with ThreadPoolExecutor(a.jobs) as pool:
        list(pool.map(one, todo))
    table = summary(out_dir, a.seeds)
    (out_dir / "summary.md").write_text(
        f"{a.env}, {a.steps:,} steps, seeds {a.seeds}; command: python benchmarks/fidelity.py "
        f"--env {a.env} --steps {a.steps} --seeds {' '.join(map(str, a.seeds))}\n\n{table}\n"
    )
    print(table)


if __name__ == "__main__":
    main()

"""End-to-end training throughput: guidedrl vs Stable-Baselines3 (and sbx if installed).

Every contender trains on the same task with the same hyperparameters (Spinning Up's:
batch 100, Adam 1e-3, [256, 256], gamma 0.99, tau 0.005, 1M buffer, 50 gradient steps
every 50 environment steps, learning from step 1,000) and is timed over the same window
of environment steps after a warm-up that covers compilation and the first updates.
Each contender runs in its own subprocess, one after the other, so none competes with
another for the two cores. Prints env-steps/s and the ratios to SB3. Guided SAC (two
actors, one critic on history + state, H = 4) runs on the POMDP version of the task and
is compared with plain SB3 SAC.

    python benchmarks/throughput.py --env HalfCheetah-v4 --warmup 2000 --measure 5000
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time

HYPER = dict(
    batch_size=100,
    lr=1e-3,
    gamma=0.99,
    tau=0.005,
    buffer_size=1_000_000,
    learning_starts=1_000,
    every=50,
)


def run_sb3(algo: str, env_id: str, warmup: int, measure: int, package: str) -> float:
    import gymnasium as gym

    if package == "sbx":
        from sbx import SAC, TD3
    else:
        from stable_baselines3 import SAC, TD3
    from stable_baselines3.common.callbacks import BaseCallback

    class Clock(BaseCallback):
        def __init__(self):
            super().__init__()
            self.marks: dict[int, float] = {}

        def _on_step(self) -> bool:
            if self.num_timesteps in (warmup, warmup + measure):
                self.marks[self.num_timesteps] = time.perf_counter()
            return True

    cls = {"sac": SAC, "td3": TD3}[algo]
    kwargs = dict(
        learning_rate=HYPER["lr"],
        buffer_size=HYPER["buffer_size"],
        learning_starts=HYPER["learning_starts"],
        batch_size=HYPER["batch_size"],
        tau=HYPER["tau"],
        gamma=HYPER["gamma"],
        train_freq=HYPER["every"],
        gradient_steps=HYPER["every"],
        policy_kwargs=dict(net_arch=[256, 256]),
        seed=0,
        verbose=0,
    )
    if algo == "sac":
        kwargs["ent_coef"] = 0.2
    else:
        import numpy as np
        from stable_baselines3.common.noise import NormalActionNoise

        kwargs["action_noise"] = NormalActionNoise(np.zeros(6), 0.1 * np.ones(6))
        kwargs["policy_delay"] = 2
    if package == "sb3":
        kwargs["device"] = "cpu"
    model = cls("MlpPolicy", gym.make(env_id), **kwargs)
    clock = Clock()
    model.learn(warmup + measure, callback=clock)
    return measure / (clock.marks[warmup + measure] - clock.marks[warmup])


def run_ours(algo: str, env_id: str, warmup: int, measure: int, threads: int) -> float:
    import csv

    from guidedrl.config import TrainConfig
    from guidedrl.training import train

    if algo == "guided-sac" and not env_id.startswith("guidedrl/"):
        env_id = f"guidedrl/POMDP-{env_id}"  # same sizes, plus the privileged state
    with tempfile.TemporaryDirectory() as d:
        cfg = TrainConfig(
            algo=algo,
            env=env_id,
            steps=warmup + measure,
            seed=0,
            out=d,
            overwrite=True,
            start_steps=HYPER["learning_starts"],
            update_after=HYPER["learning_starts"],
            update_every=HYPER["every"],
            batch_size=HYPER["batch_size"],
            eval_every=warmup,
            eval_episodes=1,
            progress=False,
            tensorboard=False,
            threads=threads,
        )
        run = train(cfg)
        rows = list(csv.DictReader(open(run / "progress.csv")))
    # Row 2 covers steps warmup..warmup+measure, including one evaluation episode.
    return float(rows[1]["steps_per_second"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="HalfCheetah-v4")
    p.add_argument("--warmup", type=int, default=2000)
    p.add_argument("--measure", type=int, default=5000)
    p.add_argument("--algos", nargs="+", default=["sac", "td3", "guided-sac"])
    p.add_argument("--only", default=None, help=argparse.SUPPRESS)  # subprocess entry
    a = p.parse_args()
    if a.only:
        package, algo, threads = a.only.split(":")
        if package == "guidedrl":
            sps = run_ours(algo, a.env, a.warmup, a.measure, int(threads))
        else:
            sps = run_sb3(algo, a.env, a.warmup, a.measure, package)
        print(json.dumps({"sps": sps}))
        return

    import importlib.util

    contenders = []
    for algo in a.algos:
        if algo == "guided-sac":  # no SB3 twin: compared with plain SB3 SAC below
            contenders.append(("guidedrl", algo, 1))
            continue
        contenders += [("guidedrl", algo, 1), ("sb3", algo, 0)]
        if importlib.util.find_spec("sbx") is not None:
            contenders.append(("sbx", algo, 0))
    results: dict[tuple[str, str], float] = {}
    for package, algo, threads in contenders:
        cmd = [
            sys.executable,
            __file__,
            "--env",
            a.env,
            "--warmup",
            str(a.warmup),
            "--measure",
            str(a.measure),
            "--only",
            f"{package}:{algo}:{threads}",
        ]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            print(f"{package} {algo}: failed\n{out.stderr[-2000:]}", file=sys.stderr)
            continue
        results[(package, algo)] = json.loads(out.stdout.strip().splitlines()[-1])["sps"]
        note = " (1 XLA thread)" if package == "guidedrl" else " (default threads)"
        print(f"{package:>9} {algo}: {results[(package, algo)]:7.1f} env-steps/s{note}", flush=True)
    if "sbx" not in {p for p, _ in results}:
        print("      sbx: not installed (pip install sbx-rl) - skipped")
    print(f"\n{a.env}, steps {a.warmup}..{a.warmup + a.measure}, same hyperparameters")
    for algo in a.algos:
        ours = results.get(("guidedrl", algo))
        twin = "sac" if algo == "guided-sac" else algo
        for peer in ("sb3", "sbx"):
            if ours and (peer, twin) in results:
                ratio = ours / results[(peer, twin)]
                print(f"{algo}: guidedrl {algo} / {peer} {twin} = {ratio:.2f}x")


if __name__ == "__main__":
    main()

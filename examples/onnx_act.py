"""Act with an exported guidedrl policy through onnxruntime, nothing of guidedrl's own:
the model, its layout JSON (``guidedrl export RUN --format onnx --out policy.onnx``) and
NumPy. guidedrl is imported only to make the simulator (a masked MuJoCo task).

    python examples/onnx_act.py policy.onnx [--seed 7]

For a policy with a history (H > 0); a recurrent one feeds ``carry`` as docs/deploy.md shows.
"""

import argparse
import json

import numpy as np
import onnxruntime as ort

args = argparse.ArgumentParser()
args.add_argument("model")
args.add_argument("--seed", type=int, default=0)
ns = args.parse_args()
layout = json.load(open(ns.model.removesuffix(".onnx") + ".json"))
session = ort.InferenceSession(ns.model, providers=["CPUExecutionProvider"])

import guidedrl  # noqa: E402  (the simulator only)

env = guidedrl.make(layout["env"])
obs, _ = env.reset(seed=ns.seed)
H, slot = layout["history"], layout["obs_dim"] + layout["act_dim"] * layout["history_actions"] + 1
past, total, done = [np.zeros(slot, np.float32)] * H, 0.0, False  # zero padding, oldest first
while not done:
    x = np.concatenate([*(past[len(past) - H :] if H else []), obs]).astype(np.float32)
    action, unit = session.run(["action", "action_unit"], {"input": x[None]})
    slot_now = [obs, unit[0]] if layout["history_actions"] else [obs]
    past.append(np.concatenate([*slot_now, [1.0]]).astype(np.float32))
    obs, reward, terminated, truncated, _ = env.step(action[0])
    total, done = total + float(reward), terminated or truncated
print(f"episode return {total:.6f}")

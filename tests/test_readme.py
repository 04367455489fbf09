"""The README's two commands stay true: the scripts they name exist and the main job runs."""

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_starts_with_the_two_commands():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```(?:bash|sh)\n(.*?)```", text, re.S)
    assert blocks[0].strip() == "bash scripts/quickstart.sh"
    assert blocks[1].strip() == "bash scripts/test.sh"
    ci = (ROOT / ".ci" / "run").read_text()
    assert "bash scripts/test.sh" in ci


def test_readme_counts_the_registered_ids():
    import gymnasium as gym

    from guidedrl.envs import DRIVING_IDS, MEMORY_ID, POMDP_IDS

    text = (ROOT / "README.md").read_text()
    words = {"ten": 10, "twelve": 12, "fourteen": 14, "fifteen": 15, "sixteen": 16, "seventeen": 17}
    (count,) = re.findall(r"Importing `guidedrl` registers (\w+) Gymnasium ids", text)
    ours = [i for i in gym.registry if i.startswith("guidedrl/")]
    assert words[count] == len(POMDP_IDS) + len(DRIVING_IDS) + 1 == len(ours)
    assert MEMORY_ID in ours
    (pomdp,) = re.findall(r"registers \w+ Gymnasium ids: the (\w+) below", text)
    assert words[pomdp] == len(POMDP_IDS)


def test_quickstart_main_job_runs(tmp_path):
    env = dict(
        os.environ,
        SKIP_INSTALL="1",
        STEPS="1200",
        EVAL_EVERY="600",
        OUT=str(tmp_path / "qs"),
        PYTHON=sys.executable,
    )
    r = subprocess.run(
        ["bash", str(ROOT / "scripts" / "quickstart.sh")],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "mean return" in r.stdout
    assert (tmp_path / "qs" / "curve.png").stat().st_size > 1000
    assert (tmp_path / "qs" / "policy.safetensors").is_file()

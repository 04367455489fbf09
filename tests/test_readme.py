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
    from guidedrl.envs import DRIVING_IDS, POMDP_IDS

    text = (ROOT / "README.md").read_text()
    words = {"ten": 10, "eleven": 11, "twelve": 12, "thirteen": 13, "fourteen": 14}
    (count,) = re.findall(r"Importing `guidedrl` registers (\w+) Gymnasium ids", text)
    assert words[count] == len(POMDP_IDS) + len(DRIVING_IDS)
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

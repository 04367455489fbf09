#!/usr/bin/env bash
# Set up a fresh environment and run the whole test suite (what CI runs).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
pip install -q --upgrade pip
# torch first, pinned: it comes from a local CPU wheel; stable-baselines3 would
# otherwise pull a multi-GB CUDA build.
pip install -q torch==2.13.0
# constraints.txt: the library versions the golden outputs were recorded with
pip install -q -e ".[test]" -c constraints.txt
ruff check guidedrl tests benchmarks scripts
ruff format --check guidedrl tests benchmarks scripts
# Every test, the slow learning checks included (a plain `pytest` skips them: see
# pyproject.toml, which also has pytest list the 15 slowest), in one pytest-xdist worker
# per core (at most 4); tests that start Ray share one worker (xdist_group "ray").
python -m pytest -q -p no:cacheprovider -m "slow or not slow" -n auto --maxprocesses 4 --dist loadgroup

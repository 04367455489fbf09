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
# pyproject.toml, which also has pytest list the 15 slowest), in two pytest calls. First
# every test but those that start Ray, one pytest-xdist worker per core (at most 4; the
# tests of one xdist_group in one worker). Then the Ray tests (mark "ray", which
# tests/conftest.py gives the xdist_group "ray") alone, one after another: their simulated
# cluster nodes train in processes of their own, and beside another xdist worker on 2
# cores they ran over 3 times slower (1,270 s against 364 s, session 36). Both calls run
# whatever the first's outcome; the script fails if either does.
status=0
python -m pytest -q -p no:cacheprovider -m "(slow or not slow) and not ray" -n auto --maxprocesses 4 --dist loadgroup || status=$?
python -m pytest -q -p no:cacheprovider -m ray || status=$?
exit "$status"

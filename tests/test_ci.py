"""What CI runs: every test, the slow ones included, with the slowest listed; and a
``slow`` mark always sits on a test (a mark on a helper marks nothing)."""

import ast
import shlex
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_plain_pytest_skips_slow_tests_and_ci_runs_them():
    opts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]
    addopts = shlex.split(opts["ini_options"]["addopts"])
    assert addopts[addopts.index("-m") + 1] == "not slow"
    assert any(a.startswith("--durations=") for a in addopts)
    assert "bash scripts/test.sh" in (ROOT / ".ci" / "run").read_text()
    (line,) = [x for x in (ROOT / "scripts" / "test.sh").read_text().splitlines() if "pytest" in x
               and not x.startswith("#")]  # fmt: skip
    args = shlex.split(line)
    args = args[args.index("pytest") :]  # after `python -m pytest`
    assert args[args.index("-m") + 1] == "slow or not slow"  # overrides the default
    assert args[args.index("--dist") + 1] == "loadgroup"  # xdist groups are kept whole


RAY = ('backend="ray"', '"--backend", "ray"', "cluster_utils")
RAY_GROUP = "pytest.mark.xdist_group('ray')"  # as ast.unparse writes it


def test_every_test_that_starts_ray_is_in_the_ray_group():
    """Two Ray instances at once on one machine would let ``--address auto`` (and
    ``ray.init()``) find the wrong one: CI's xdist workers run these tests one after
    another in one worker."""
    grouped = []
    for path in sorted((ROOT / "tests").glob("test_*.py")):
        text = path.read_text()
        module_group = any(
            isinstance(n, ast.Assign) and n.targets[0].id == "pytestmark"
            and RAY_GROUP in ast.unparse(n.value)
            for n in ast.parse(text).body if isinstance(n, ast.Assign)
            and isinstance(n.targets[0], ast.Name)
        )  # fmt: skip
        for node in ast.walk(ast.parse(text)):
            if not isinstance(node, ast.FunctionDef) or not node.name.startswith("test_"):
                continue
            if any(s in ast.get_source_segment(text, node) for s in RAY):
                marks = [ast.unparse(d) for d in node.decorator_list]
                assert module_group or RAY_GROUP in marks, f"{path.name}: {node.name}"
                grouped.append(node.name)
    assert "test_a_node_lost_mid_study_costs_nothing" in grouped


def _is_slow(decorator: ast.expr) -> bool:
    return ast.unparse(decorator).startswith("pytest.mark.slow")


def test_slow_marks_are_on_tests():
    marked = []
    for path in sorted((ROOT / "tests").glob("test_*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and any(map(_is_slow, node.decorator_list)):
                assert node.name.startswith("test_"), f"{path.name}: {node.name} is not a test"
                marked.append(node.name)
    assert "test_sac_learns_pendulum_within_15000_steps" in marked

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

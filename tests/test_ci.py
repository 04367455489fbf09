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
    lines = [x for x in (ROOT / "scripts" / "test.sh").read_text().splitlines() if "pytest" in x
             and not x.startswith("#")]  # fmt: skip
    calls = [shlex.split(line) for line in lines]
    calls = [args[args.index("pytest") :] for args in calls]  # after `python -m pytest`
    marks = [args[args.index("-m") + 1] for args in calls]  # each overrides the default
    # every test, slow or not: all but the Ray tests in xdist workers, then those alone
    assert marks == ["(slow or not slow) and not ray", "ray"]
    assert calls[0][calls[0].index("--dist") + 1] == "loadgroup"  # xdist groups kept whole
    assert "-n" not in calls[1]
    assert all(line.endswith("|| status=$?") for line in lines)  # the second runs anyway
    assert 'exit "$status"' in (ROOT / "scripts" / "test.sh").read_text()


def test_the_ray_mark_is_the_ray_group():
    """What CI's second pytest call selects (``-m ray``): exactly the tests of the xdist
    group "ray", in the modules that have some."""
    import subprocess
    import sys

    files = ["tests/test_cluster.py", "tests/test_own_env.py", "tests/test_study.py"]
    cmd = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider"]
    ids = lambda m: {  # noqa: E731
        line for line in subprocess.run(
            [*cmd, "-m", m, *files], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.splitlines() if "::" in line
    }  # fmt: skip
    ray = ids("ray")
    assert "tests/test_cluster.py::test_a_node_lost_mid_study_costs_nothing" in ray
    assert "tests/test_own_env.py::test_ray_workers_import_the_users_module" in ray
    assert "tests/test_study.py::test_ray_backend_without_ray_says_how_to_install_it" in ray
    assert not ray & ids("(slow or not slow) and not ray")
    assert {i for i in ids("slow or not slow") if i.startswith("tests/test_cluster.py")} <= ray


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

"""docs/architecture.md tells a newcomer where a new algorithm, a new driving reward term
and a new report column go: every file it cites exists, and every ``name`` it cites in a
walkthrough is defined in the Python file that walkthrough step names."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOC = (ROOT / "docs" / "architecture.md").read_text()


def defined(path: Path) -> set[str]:
    """Every class, function, method, assignment target and field name in ``path``."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def test_every_file_the_architecture_doc_cites_exists():
    cited = set(re.findall(r"`((?:guidedrl|tests|benchmarks|scripts|docs)/[\w/.]*)`", DOC))
    assert len(cited) > 10
    examples = {p for p in cited if "/my_" in p}  # the walkthrough's own new module
    missing = sorted(p for p in cited - examples if not (ROOT / p).exists())
    assert not missing, f"docs/architecture.md cites missing paths: {missing}"


@pytest.mark.parametrize(
    "section", ["A new algorithm", "A new driving reward term", "A new report column"]
)
def test_each_walkthrough_names_what_its_files_define(section):
    text = DOC.split(f"## {section}")[1].split("\n## ")[0]  # its numbered steps and notes
    steps = re.split(r"\n\d\. ", text)
    cited = re.findall(r"`((?:guidedrl|tests)/[\w/]+\.py)`", text)
    every = [ROOT / p for p in cited if "/my_" not in p]
    in_section = set().union(*(defined(f) for f in every))
    checked = 0
    for step in steps:
        found = re.findall(r"`(guidedrl/[\w/]+\.py)`", step)
        files = [ROOT / p for p in found if "/my_" not in p]
        if not files:
            continue
        names = set().union(*(defined(f) for f in files)) | in_section
        for name in re.findall(r"`([A-Za-z_][\w.]*)`", step):
            leaf = name.rsplit(".", 1)[-1]
            if "/" in name or leaf in {"gaussian", "deterministic"} or not leaf[0].isalpha():
                continue
            if (
                re.fullmatch(r"[A-Z][A-Za-z0-9]*|[A-Z][A-Z0-9_]*|[a-z_][a-z0-9_]*", leaf)
                and leaf in names
            ):
                checked += 1
            elif leaf[0].isupper() or "_" in leaf or leaf in {"sample", "policy", "init", "update"}:
                pytest.fail(f"{section}: `{name}` is not defined in {[f.name for f in files]}")
    assert checked >= 2


def test_no_function_in_the_package_is_over_80_lines():
    long = []
    for path in sorted((ROOT / "guidedrl").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > 80:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, f"functions over 80 lines: {long}"

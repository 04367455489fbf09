"""docs/architecture.md tells a newcomer where a new algorithm, a new training signal, a
new driving reward term and a new report column go: every file it cites exists, and every
``name`` it cites in a walkthrough is defined in the Python file that walkthrough step
names."""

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
    "section",
    [
        "A new algorithm",
        "A new training signal",
        "A new driving reward term",
        "A new report column",
    ],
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


# --- the floors: no import runs back up one, and no module imports another that imports it


def floor_table() -> list[tuple[str, list[str]]]:
    """The floor table of docs/architecture.md, bottom floor first: ``(floor, rooms)``,
    a room being a module file (``guidedrl/errors.py``) or a folder (``guidedrl/envs/``)."""
    lines = DOC.splitlines()
    start = lines.index("| floor | rooms | job |") + 2  # after the header and its rule
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        floor, rooms, _ = (cell.strip() for cell in line.strip("|").split("|", 2))
        rows.append((floor, re.findall(r"`(guidedrl/[\w/.]*)`", rooms)))
    return rows


def module_name(path: Path) -> str:
    """``guidedrl/envs/ids.py`` -> ``guidedrl.envs.ids``; a package's ``__init__.py`` is
    the package."""
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(name: str, is_package: bool, source: str, modules: set[str]) -> set[str]:
    """The modules of ``modules`` that module ``name`` imports anywhere (at the top,
    inside a function, under ``TYPE_CHECKING``), relative imports resolved: ``from a
    import b`` is module ``a.b`` when that is a module, else ``a``; an import of ``a.b.c``
    counts as ``a.b.c`` only (its parent packages run first, but a package's
    ``__init__`` re-exporting its modules is no circle)."""
    package = name if is_package else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                base = f"{base}.{node.module}" if node.module else base
            else:
                base = node.module or ""
            targets = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names
            ]
        else:
            continue
        for target in targets:
            while target and target not in modules:  # guidedrl.envs.make -> guidedrl.envs
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def package_graph() -> dict[str, set[str]]:
    """Every module of the package -> the package's modules it imports."""
    files = {module_name(p): p for p in sorted((ROOT / "guidedrl").rglob("*.py"))}
    return {
        name: imported(name, path.name == "__init__.py", path.read_text(), set(files))
        for name, path in files.items()
    }


def floor_of(module: str, rows: list[tuple[str, list[str]]]) -> tuple[int, str]:
    """``(height, room)`` of a module: the most specific room of the table holding it."""
    path = module.replace(".", "/")
    held = []
    for height, (_, rooms) in enumerate(rows):
        for room in rooms:
            is_file = room.endswith(".py")
            if (
                (is_file and room in (f"{path}.py", f"{path}/__init__.py"))
                or (not is_file and f"{path}/".startswith(room))
            ):  # fmt: skip
                held.append((len(room), height, room))
    assert held, f"{module} is in no room of docs/architecture.md's floor table"
    _, height, room = max(held)
    return height, room


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected sets of more than one module (Tarjan): each holds a circle."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            members = []
            while True:
                w = stack.pop()
                members.append(w)
                if w == v:
                    break
            if len(members) > 1:
                found.append(sorted(members))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


# Circles not broken yet, each with what breaks it. The test fails once one is gone, so
# that its entry goes with it (docs/architecture.md names it too).
KNOWN_CIRCLES: set[tuple[str, str]] = set()


def test_the_floor_table_names_every_module_once_and_only_real_rooms():
    rows = floor_table()
    names = [floor for floor, _ in rows]
    assert names == [
        "base", "tasks", "data", "acting", "learning", "training", "experiments", "front",
    ], names  # fmt: skip
    rooms = [room for _, rs in rows for room in rs]
    assert len(rooms) == len(set(rooms)), f"a room on two floors: {rooms}"
    assert not [r for r in rooms if not (ROOT / r).exists()]
    for module in package_graph():
        floor_of(module, rows)  # every module is in a room


def test_no_import_runs_back_up_a_floor():
    rows = floor_table()
    up = []
    for module, targets in package_graph().items():
        height, room = floor_of(module, rows)
        for target in sorted(targets):
            their, theirs = floor_of(target, rows)
            if their > height:
                up.append(
                    f"{module} ({rows[height][0]}: {room}) imports {target} "
                    f"({rows[their][0]}: {theirs})"
                )
    assert not up, "imports that run back up a floor of docs/architecture.md:\n" + "\n".join(up)


def test_no_two_modules_import_each_other():
    found = {tuple(c) for c in circles(package_graph())}
    assert found <= KNOWN_CIRCLES, f"import circles: {sorted(found - KNOWN_CIRCLES)}"
    assert KNOWN_CIRCLES <= found, (
        f"{sorted(KNOWN_CIRCLES - found)} no longer import each other: drop them from "
        "KNOWN_CIRCLES and from docs/architecture.md"
    )


def test_the_import_reader_sees_every_form(tmp_path):
    modules = {"pkg", "pkg.a", "pkg.a.b", "pkg.a.c", "pkg.d"}
    source = """
import pkg.d
from . import c
from .. import d
from ..a.b import thing
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pkg.a.c import Type


def late():
    from pkg.a import helper
    import numpy
"""
    assert imported("pkg.a.x", False, source, modules) == {"pkg.d", "pkg.a.c", "pkg.a.b", "pkg.a"}
    assert imported("pkg.a.x", False, "from ..a.b import f", modules) == {"pkg.a.b"}
    assert imported("pkg.a", True, "from . import b\nfrom .c import y", modules) == {
        "pkg.a.b",
        "pkg.a.c",
    }
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert circles(graph) == [["a", "b", "c"]]


def test_scripts_holds_only_entry_points():
    """Package logic lives in the package: scripts/ keeps the README's two commands, the
    goldens' recorder and this machine's training lanes, which only call ``guidedrl
    study`` (a pilot, a study's order, a diagnostic are study features or CLI options:
    issue 42)."""
    root = Path(__file__).resolve().parents[1]
    held = sorted(p.name for p in (root / "scripts").iterdir() if p.name != "__pycache__")
    assert held == ["lanes.sh", "quickstart.sh", "record_goldens.py", "test.sh"]
    lanes = (root / "scripts" / "lanes.sh").read_text()
    assert "python" not in lanes  # guidedrl's CLI only

"""The house rules of hapticli/, checked on its source: every layer imports only the layers below it (the
table of docs/architecture.md), no module is longer than 400 lines and no function longer than 60.

Every import counts: at the top of a module, inside a function (the CLI's lazy ones), under TYPE_CHECKING.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "hapticli"
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60

# Top to bottom; the layers in one row are peers and must not import each other.
LAYERS: list[tuple[str, ...]] = [
    ("__main__",),
    ("cli",),
    ("study",),
    ("plots",),
    ("record",),
    ("detection", "evaluation"),
    ("reconstruction",),
    ("reconstruction_options",),  # the options without the numerical stack (`reconstruct --help`)
    ("gpis", "meshing"),
    ("session",),
    ("sim",),
    ("hardware", "kinematics"),
    ("config", "io", "arms", "memory", "forked"),
    ("samples", "errors", "hapticli"),  # hapticli: the package's own __init__ (its version)
]
RANK = {layer: rank for rank, row in enumerate(LAYERS) for layer in row}


def layer_of(module: str) -> str:
    """'hapticli.record.motion' -> 'record'; 'hapticli.samples' -> 'samples'; 'hapticli' -> 'hapticli'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def sources() -> Iterator[tuple[Path, ast.Module]]:
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path, ast.parse(path.read_text(), str(path))


def imported(path: Path, tree: ast.Module) -> Iterator[tuple[int, str]]:
    """(line, module) of every hapticli module that `tree` imports, relative imports resolved."""
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from ((node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "hapticli")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "hapticli":
                yield node.lineno, target


def test_every_layer_is_placed_in_the_table() -> None:
    found = {layer_of(module_name(path)) for path, _ in sources()}
    assert found <= set(RANK), f"layers missing from LAYERS (place them): {sorted(found - set(RANK))}"


def test_layers_import_only_downward() -> None:
    wrong = []
    for path, tree in sources():
        here = layer_of(module_name(path))
        for line, target in imported(path, tree):
            there = layer_of(target)
            if there != here and RANK.get(there, -1) <= RANK[here]:
                wrong.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {here} imports {target}")
    assert not wrong, "imports that do not go down the layers:\n" + "\n".join(wrong)


def test_modules_and_functions_are_short() -> None:
    long = []
    for path, tree in sources():
        where = path.relative_to(PACKAGE.parent)
        lines = len(path.read_text().splitlines())
        if lines > MAX_MODULE_LINES:
            long.append(f"{where}: {lines} lines (module)")
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long.append(f"{where}:{node.lineno}: {node.name} has {length} lines")
    assert not long, f"over {MAX_MODULE_LINES} lines a module or {MAX_FUNCTION_LINES} a function:\n" + "\n".join(long)


@pytest.mark.parametrize(
    "source, wrong",
    [
        ("from hapticli.record.plan import Plan", True),  # detection -> record: up
        ("from hapticli.evaluation import metrics", True),  # detection -> evaluation: a peer
        ("from hapticli.kinematics.chain import forward", False),
        ("def f():\n    from hapticli.cli import main", True),  # a lazy import counts as well
        ("from . import channels", False),
        ("from ..record import plan", True),
    ],
)
def test_the_layer_check_sees_every_kind_of_import(source: str, wrong: bool) -> None:
    path = PACKAGE / "detection" / "example.py"
    targets = [target for _, target in imported(path, ast.parse(source))]
    assert len(targets) == 1
    assert (RANK[layer_of(targets[0])] <= RANK["detection"] and layer_of(targets[0]) != "detection") == wrong

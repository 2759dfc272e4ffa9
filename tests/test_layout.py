"""The layout docs/design.md draws, kept: no package imports one on a higher floor (at
the top of a module, inside a function, or for type checking only), and sitl and gcs
never import each other."""

from __future__ import annotations

import ast

from tests.bench.code_measures import ROOT, sources

#: what each product package may import of ours (docs/design.md, "Floors")
MAY_IMPORT = {
    "mission": {"mission"},
    "sitl": {"mission", "sitl"},
    "gcs": {"mission", "gcs"},
    "concord": {"mission", "sitl", "gcs", "concord"},
}


def imported(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, top-level package) of every absolute import in ``tree``, wherever it stands."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name.split(".")[0]) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module.split(".")[0]))
    return found


def test_no_package_imports_one_on_a_higher_floor_or_its_neighbour():
    wrong = []
    for path in sources():
        package = path.parts[0]
        for line, name in imported(ast.parse((ROOT / path).read_text())):
            if name in MAY_IMPORT and name not in MAY_IMPORT[package]:
                wrong.append(f"{path}:{line} imports {name}")
    assert wrong == []


def test_the_rule_sees_an_upward_import():
    tree = ast.parse("def f():\n    from gcs.link import GcsLink\nimport concord.cli\n")
    assert sorted(imported(tree)) == [(2, "gcs"), (3, "concord")]


#: the largest a hand-written module (lines) and a class (from ``class`` to its last line) may be
MODULE_LINES, CLASS_LINES = 500, 400


def test_no_module_over_500_lines_and_no_class_over_400():
    """Big units are split by concept (issue 31); this keeps them from growing back. The
    generated dialect (mission/dialect/concord.py) is not counted."""
    too_big = []
    for path in sources():
        text = (ROOT / path).read_text()
        if len(text.splitlines()) > MODULE_LINES:
            too_big.append(f"{path}: {len(text.splitlines())} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef) and node.end_lineno - node.lineno + 1 > CLASS_LINES:
                too_big.append(f"{path}:{node.lineno} class {node.name}: {node.end_lineno - node.lineno + 1} lines")
    assert too_big == []

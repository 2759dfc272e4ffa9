"""Measures of the code's shape, to compare before and after a restructuring (prints numbers).

    .venv/bin/python -m tests.bench.code_measures [--top 8]

Over the product packages (``concord``, ``gcs``, ``mission``, ``sitl``; the generated
dialect left out):

- the largest modules (lines that are not blank) and classes (lines from ``class`` to
  its last statement);
- repeated blocks: runs of six or more lines, the same to the letter once stripped
  (blank lines, comments and imports passed over), that stand in two or more places;
- the places that compare a value with a coordinator state, a vehicle kind or a
  protocol written as a string literal (``state == "running"``, ``kind in ("quad",)``);
- per package, the lines of code that name ``Any`` (imports aside), and how many of them
  say why (a comment naming ``Any`` on the line or just above it, as ``# Any: JSON's values``).
"""

from __future__ import annotations

import argparse
import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("concord", "gcs", "mission", "sitl")
GENERATED = {Path("mission/dialect/concord.py")}
WINDOW = 6

STATES = {"idle", "preparing", "ready", "starting", "running", "paused", "done", "expired", "aborted", "failed"}
KINDS = {"quad", "rover"}
PROTOCOLS = {"sampled-first-order", "sampled-second-order", "event-triggered", "heterogeneous-lqr",
             "heterogeneous-ismc"}
VOCABULARY = {"states": STATES, "kinds": KINDS, "protocols": PROTOCOLS}


def sources() -> list[Path]:
    """The product modules, relative to the repository."""
    files = [p.relative_to(ROOT) for package in PACKAGES for p in sorted((ROOT / package).rglob("*.py"))]
    return [p for p in files if p not in GENERATED]


def _literals(node: ast.AST) -> set[str]:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return {node.value}
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return set().union(*(_literals(e) for e in node.elts)) if node.elts else set()
    return set()


def string_comparisons(tree: ast.AST) -> dict[str, int]:
    """Comparisons (==, !=, in, not in) with a literal of each vocabulary."""
    found: dict[str, int] = defaultdict(int)
    for node in ast.walk(tree):
        if not isinstance(node, ast.Compare):
            continue
        if not all(isinstance(op, (ast.Eq, ast.NotEq, ast.In, ast.NotIn)) for op in node.ops):
            continue
        words = set().union(*(_literals(n) for n in [node.left, *node.comparators]))
        for name, vocabulary in VOCABULARY.items():
            if words & vocabulary:
                found[name] += 1
    return found


def any_lines(text: str) -> tuple[int, int]:
    """(lines of code that use ``Any``, those of them that say why: a comment naming ``Any`` on
    the line, or in the comment lines just above it, decorators passed over)."""
    import io
    import tokenize

    used: set[int] = set()
    said: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.NAME and tok.string == "Any":
            used.add(tok.start[0])
        elif tok.type == tokenize.COMMENT and "Any" in tok.string:
            said.add(tok.start[0])
    lines = text.splitlines()
    imports = {n for n, line in enumerate(lines, 1) if line.lstrip().startswith(("from ", "import "))}
    used -= imports

    def explained(n: int) -> bool:
        if n in said:
            return True
        above = n - 1
        while above >= 1 and lines[above - 1].lstrip().startswith("@"):
            above -= 1
        while above >= 1 and lines[above - 1].lstrip().startswith("#"):
            if above in said:
                return True
            above -= 1
        return False

    return len(used), sum(1 for n in used if explained(n))


def code_lines(text: str) -> list[tuple[int, str]]:
    """(line number, stripped text) of the lines that count for repeats."""
    out = []
    for number, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#") or s.startswith(("import ", "from ")) or s in ("(", ")", "[", "]", "{", "}"):
            continue
        out.append((number, s))
    return out


def repeated_blocks(texts: dict[Path, str]) -> list[list[tuple[Path, int]]]:
    """Groups of places that share a run of :data:`WINDOW` lines, one group per run
    (overlapping windows of one longer run are folded into its first)."""
    places: dict[tuple[str, ...], list[tuple[Path, int]]] = defaultdict(list)
    for path, text in texts.items():
        lines = code_lines(text)
        for i in range(len(lines) - WINDOW + 1):
            key = tuple(s for _, s in lines[i:i + WINDOW])
            places[key].append((path, lines[i][0]))
    groups = [sorted(set(p)) for p in places.values() if len(set(p)) > 1]
    groups.sort()
    folded: list[list[tuple[Path, int]]] = []
    for group in groups:
        if folded and len(group) == len(folded[-1]) and all(
                a[0] == b[0] and 0 < a[1] - b[1] <= 2 * WINDOW for a, b in zip(group, folded[-1])):
            folded[-1] = group  # the same run, one line further on
            continue
        folded.append(group)
    return folded


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=8, help="how many modules and classes to list")
    args = parser.parse_args()
    texts = {p: (ROOT / p).read_text() for p in sources()}
    modules, classes, compared = [], [], defaultdict(int)
    anys: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    places: dict[str, list[str]] = defaultdict(list)
    for path, text in texts.items():
        modules.append((sum(1 for line in text.splitlines() if line.strip()), str(path)))
        tree = ast.parse(text)
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                classes.append((node.end_lineno - node.lineno + 1, f"{path}:{node.name}"))
        used, said = any_lines(text)
        anys[path.parts[0]][0] += used
        anys[path.parts[0]][1] += said
        for name, n in string_comparisons(tree).items():
            compared[name] += n
            places[name].append(str(path))
    print(f"{len(texts)} modules, {sum(n for n, _ in modules)} non-blank lines")
    print("largest modules:  " + ", ".join(f"{p} {n}" for n, p in sorted(modules, reverse=True)[:args.top]))
    print("largest classes:  " + ", ".join(f"{p} {n}" for n, p in sorted(classes, reverse=True)[:args.top]))
    groups = repeated_blocks(texts)
    print(f"repeated blocks of {WINDOW}+ lines: {len(groups)} runs in {sum(len(g) for g in groups)} places")
    for name in VOCABULARY:
        print(f"string comparisons with {name}: {compared[name]} in {len(set(places[name]))} modules")
    per_package = ", ".join(f"{p} {anys[p][0]} ({anys[p][1]})" for p in PACKAGES)
    print(f"lines using Any (saying why): {per_package}; in all {sum(a[0] for a in anys.values())}")


if __name__ == "__main__":
    main()

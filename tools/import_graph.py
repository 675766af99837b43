"""Import circles and function-level imports among the project's modules.

``python tools/import_graph.py`` prints every cycle of module-level imports between the project's
modules and every import of a project module placed inside a function outside the CLI (whose
``run`` functions import on use so that ``--help`` is instant), and exits 1 if there is either.
A package's ``__init__`` counts as a module; the edge from a module to the packages that contain it
is not counted (Python initialises those first, whatever the module imports). Third-party imports
inside functions (matplotlib, OpenCV, scipy, …) are start-up choices, not circles, and are not listed.
``tests/test_architecture.py`` runs it.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mocap", "retarget", "render")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _targets(node: ast.AST, current: str, is_package: bool, modules: dict[str, Path]) -> list[str]:
    names: list[str] = []
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:
            pkg = current.split(".") if is_package else current.split(".")[:-1]
            pkg = pkg[: len(pkg) - node.level + 1]
            base = ".".join(pkg + ([base] if base else []))
        names = [base] + [f"{base}.{a.name}" for a in node.names]
    own = current.split(".")
    ancestors = {".".join(own[:k]) for k in range(1, len(own))}
    out = []
    for n in names:
        # importing a.b.c imports a and a.b first
        parts = n.split(".")
        for k in range(1, len(parts) + 1):
            cand = ".".join(parts[:k])
            if cand in modules and cand != current and cand not in ancestors:
                out.append(cand)
    return out


def graph(modules: dict[str, Path]) -> tuple[dict[str, set[str]], list[tuple[str, int, str]]]:
    edges: dict[str, set[str]] = {m: set() for m in modules}
    inner: list[tuple[str, int, str]] = []
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        is_package = path.name == "__init__.py"
        lines = path.read_text(encoding="utf-8").splitlines()
        for node in tree.body:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                edges[name].update(_targets(node, name, is_package, modules))
            elif isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
        if name.startswith("retarget.cli"):
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for sub in ast.walk(node):
                    if isinstance(sub, (ast.Import, ast.ImportFrom)) and (
                            _targets(sub, name, is_package, modules) or (
                                isinstance(sub, ast.ImportFrom) and sub.level)):
                        inner.append((name, sub.lineno, lines[sub.lineno - 1].strip()))
    return edges, inner


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in edges:
        if v not in index:
            visit(v)
    return out


def main() -> int:
    modules = project_modules()
    edges, inner = graph(modules)
    found = cycles(edges)
    for comp in found:
        print("cycle:", " <-> ".join(comp))
    for name, line, text in inner:
        print(f"inside a function: {name}:{line}: {text}")
    print(f"{len(modules)} modules, {len(found)} import cycle(s), {len(inner)} project import(s) inside "
          "functions outside the CLI")
    return 1 if found or inner else 0


if __name__ == "__main__":
    sys.exit(main())

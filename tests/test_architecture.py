"""The architecture as stated in docs/ARCHITECTURE.md: no import cycles, no project import hidden in a
function outside the CLI, modules of at most 500 lines and functions of at most 120."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mocap", "retarget", "render")
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 120


def test_no_import_cycles_and_no_hidden_imports():
    run = subprocess.run([sys.executable, str(ROOT / "tools" / "import_graph.py")], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "0 import cycle(s), 0 project import(s)" in run.stdout


def test_modules_and_functions_stay_small():
    too_long = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            rel = path.relative_to(ROOT)
            if text.count("\n") > MAX_MODULE_LINES:
                too_long.append(f"{rel}: {text.count(chr(10))} lines")
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = node.end_lineno - node.lineno + 1
                    if n > MAX_FUNCTION_LINES:
                        too_long.append(f"{rel}:{node.lineno} {node.name}(): {n} lines")
    assert not too_long, "\n".join(too_long)


def test_retarget_top_level_is_the_stage_subpackages():
    top = sorted(p.name for p in (ROOT / "retarget").iterdir() if p.suffix == ".py")
    assert len(top) <= 8, top
    for sub in ("ik", "calibration", "motion_transfer", "keyframes", "pipeline", "cli"):
        assert (ROOT / "retarget" / sub / "__init__.py").is_file(), sub

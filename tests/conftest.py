"""Fixtures shared by the test modules."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BLENDER_SCRIPT = Path(__file__).parent / "blender" / "dump_heads.py"


def _blender_python() -> tuple[Path | None, str]:
    """The Python of the Blender virtualenv (``./dev.sh setup`` makes it), or None and why not."""
    venv = Path(os.environ.get("BLENDER_VENV", REPO / ".venv-blender"))
    py = venv / "bin" / "python"
    if not py.exists():
        return None, (f"Blender (PyPI's bpy) is not installed in {venv}: ./dev.sh setup installs it where a "
                      "Python 3.13 or 3.11 exists and PyPI serves bpy")
    proc = subprocess.run([str(py), "-c", "import bpy"], check=False, capture_output=True,
                          text=True, timeout=120)
    if proc.returncode:
        return None, f"bpy does not import in {venv}: {proc.stderr.strip().splitlines()[-1:]}"
    return py, ""


class Blender:
    """Runs ``tests/blender/dump_heads.py`` in the Blender virtualenv: Blender's importers, defaults."""

    def __init__(self, python: Path):
        self.python = python

    def dump(self, path: Path, names, times=None, *, timeout: float = 600) -> dict:
        """Joint world positions as Blender plays ``path`` (see the script); raises on an import error."""
        req = path.with_suffix(path.suffix + ".request.json")
        out = path.with_suffix(path.suffix + ".blender.json")
        req.write_text(json.dumps({"file": str(path), "names": list(names),
                                   "times": [float(t) for t in times] if times is not None else None}))
        proc = subprocess.run([str(self.python), str(BLENDER_SCRIPT), str(req), str(out)],
                              check=False, capture_output=True, text=True, timeout=timeout)
        if proc.returncode:
            raise RuntimeError(f"Blender failed on {path.name}:\n{proc.stderr[-3000:]}")
        return json.loads(out.read_text())


@pytest.fixture(scope="session")
def blender() -> Blender:
    py, why = _blender_python()
    if py is None:
        pytest.skip(why)
    return Blender(py)

"""The repository passes its own linter and type checker with zero findings.

``ruff check`` runs on the whole repository (the packages, tests, benches, tools and the notebook) with
the rules of ``[tool.ruff]`` in pyproject.toml; ``mypy`` checks ``mocap``, ``retarget`` and ``render``
with ``[tool.mypy]``. Both run as ``python -m …`` of the interpreter running the tests, from the
repository root, so they read the repository's configuration and see its sources, not an installed copy.

Both are marked slow: mypy takes about a minute of CPU on a clean clone (it builds its cache in
``.mypy_cache``; later runs take seconds), and neither says anything about the behaviour the other
tests check.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=1200)


@pytest.mark.slow
def test_ruff_finds_nothing() -> None:
    result = _run("ruff", "check", "--no-fix", "--output-format", "concise")
    assert result.returncode == 0, f"ruff check reported findings:\n{result.stdout}{result.stderr}"
    assert "All checks passed" in result.stdout


@pytest.mark.slow
def test_mypy_finds_nothing() -> None:
    result = _run("mypy")
    assert result.returncode == 0, f"mypy reported findings:\n{result.stdout}{result.stderr}"
    assert result.stdout.startswith("Success: no issues found")

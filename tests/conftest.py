"""Fixtures shared by several test modules."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _shared_data() -> Path | None:
    """``../shared/data`` relative to the repository root (a git worktree one level deeper looks one up)."""
    for base in (ROOT.parent, ROOT.parent.parent):
        if (base / "shared" / "data").is_dir():
            return base / "shared" / "data"
    return None


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared real-data folder (corpora, OpenSim trials); skips the test, saying so, when it is absent."""
    path = _shared_data()
    if path is None:
        pytest.skip("the shared data folder ../shared/data (next to the repository) is not on this machine")
    return path

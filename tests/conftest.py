"""Fixtures shared by several test modules."""

import pytest


@pytest.fixture(scope="session")
def written_samples() -> dict[str, bytes]:
    """Small files as the project writes them (C3D, TRC, BVH, MOT, glTF, GLB), by name; ~3 s to make."""
    from mocap.io.fuzzing import written_samples

    return written_samples()

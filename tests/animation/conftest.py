"""Fixtures for the animation tests: the real sandboxed executor and real captures in the canonical frame."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.executor import FieldExecutor
from pvfx_mcp.scene import load_ply
from pvfx_mcp.scene.frame import rotate_cloud, rotation_for_up


@pytest.fixture(scope="module")
def executor():
    ex = FieldExecutor(timeout_s=10.0)
    yield ex
    ex.close()


def canonical(path, every: int = 1):
    """A capture (up = -y in the file) turned to the canonical frame, keeping every k-th Gaussian."""
    cloud = load_ply(path)
    if every > 1:
        cloud = cloud.subset(np.arange(0, cloud.n, every))
    return rotate_cloud(cloud, rotation_for_up("-y"), np.zeros(3))


@pytest.fixture(scope="session")
def load_canonical():
    return canonical


@pytest.fixture(scope="module")
def plant(scenes_dir):
    return canonical(scenes_dir / "plant.ply")

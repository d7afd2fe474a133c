"""Fixtures for the view-layer tests: real captures in the canonical frame and the real sandboxed executor."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.executor import FieldExecutor
from pvfx_mcp.scene import load_scene_file


def psnr(a, b) -> float:
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    mse = float(((a - b) ** 2).mean())
    return float("inf") if mse == 0 else 10 * np.log10(1.0 / mse)


@pytest.fixture(scope="session")
def plant(scenes_dir):
    return load_scene_file(scenes_dir / "plant.ply", up="-y")


@pytest.fixture(scope="session")
def playbot(scenes_dir):
    """playbot_lod2 (125k, SH degree 2: view-dependent colour matters)."""
    return load_scene_file(scenes_dir / "extra" / "playbot_lod2.ply", up="-y")


@pytest.fixture(scope="module")
def executor():
    ex = FieldExecutor(timeout_s=10.0)
    yield ex
    ex.close()

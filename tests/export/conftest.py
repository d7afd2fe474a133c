import numpy as np
import pytest


@pytest.fixture(scope="session")
def small_plant(scenes_dir):
    """Every 25th Gaussian of the real plant capture (fast to render and write)."""
    from pvfx_mcp.scene import load_ply

    cloud = load_ply(scenes_dir / "plant.ply")
    return cloud.subset(np.arange(0, cloud.n, 25))

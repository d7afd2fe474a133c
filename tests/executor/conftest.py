import numpy as np
import pytest

from pvfx_mcp.executor import FieldExecutor


@pytest.fixture(scope="session")
def executor():
    with FieldExecutor(timeout_s=2.0) as ex:
        yield ex


def synthetic_points(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    xyz = (rng.normal(size=(n, 3)) * [0.3, 0.3, 0.5] + [0.0, 0.0, 0.5]).astype(np.float32)
    rgb = rng.random((n, 3), dtype=np.float32)
    alpha = rng.random(n, dtype=np.float32)
    return xyz, rgb, alpha

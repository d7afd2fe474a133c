"""Shared fixtures.

Real captures and the field corpus live in ../shared (beside the project
root), never in the repository. Where ../shared is absent (a user's clone)
the tests that need it skip with a reason; CI sets PVFX_REQUIRE_SHARED=1,
which turns that skip into a failure.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("PVFX_SHARED_DIR", ROOT.parent / "shared"))


def _require_shared(sub: str) -> Path:
    path = SHARED / sub
    if path.exists():
        return path
    msg = f"{path} is absent: real captures / corpus come from ../shared beside the project root"
    if os.environ.get("PVFX_REQUIRE_SHARED") == "1":
        pytest.fail(msg + " (PVFX_REQUIRE_SHARED=1 makes this mandatory)")
    pytest.skip(msg)


@pytest.fixture(scope="session")
def scenes_dir() -> Path:
    """../shared/data/scenes (plant.ply, academic_tarot_cards.ply, extra/, originals/)."""
    return _require_shared("data/scenes")


@pytest.fixture(scope="session")
def corpus_dir() -> Path:
    """../shared/corpus (benign/ and hostile/ field functions)."""
    return _require_shared("corpus")


@pytest.fixture
def anyio_backend():
    return "asyncio"


def _require_ray():
    """Skip where ray is absent (it comes with the test extra), unless PVFX_REQUIRE_RAY=1 (CI)."""
    try:
        import ray  # noqa: F401
    except ImportError:
        if os.environ.get("PVFX_REQUIRE_RAY") == "1":
            pytest.fail("ray is not installed but PVFX_REQUIRE_RAY=1 (pip install -e '.[test]' installs it)")
        pytest.skip("ray is not installed (pip install 'pvfx[ray]'; the test extra has it)")


@pytest.fixture(scope="session")
def local_ray():
    """One local Ray instance (2 CPUs) for the whole session, as a RayFrames; starting Ray costs seconds."""
    _require_ray()
    from pvfx_mcp.export.ray_frames import RayFrames

    # Each worker installs the test track kind that adds Gaussians (tests/export/track_kind_sparks.py).
    rf = RayFrames("local", num_cpus=2, chunk_frames=2,
                   runtime_env={"worker_process_setup_hook": "tests.export.track_kind_sparks.register",
                                "env_vars": {"PYTHONPATH": str(ROOT)}})
    rf.connect()
    yield rf
    rf.shutdown()

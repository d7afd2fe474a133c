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

"""Scenes shared by the selection tests (loaded once per session)."""

from __future__ import annotations

import pytest

from pvfx_mcp.scene import load_default_scene, load_ply, load_scene_file


@pytest.fixture(scope="session")
def tabletop():
    return load_default_scene()


@pytest.fixture(scope="session")
def tarot(scenes_dir):
    """(canonical scene, file-frame cloud) of academic_tarot_cards.ply (up = -y)."""
    path = scenes_dir / "academic_tarot_cards.ply"
    return load_scene_file(path, up="-y"), load_ply(path)


@pytest.fixture(scope="session")
def plant(scenes_dir):
    return load_scene_file(scenes_dir / "plant.ply", up="-y")

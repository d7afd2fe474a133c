"""A Studio over a fresh workspace, driven directly (no MCP): the core API the server calls."""

from __future__ import annotations

import pytest

from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace
from tests.server.common import PHASES, RISE_AND_FADE


@pytest.fixture
def make_studio(tmp_path):
    made = []

    def make(root=None):
        ws = Workspace(root or tmp_path / "workspace")
        studio = Studio(ws, policy=AllowedRoots.of([tmp_path]))
        made.append(studio)
        return studio

    yield make
    for s in made:
        s.close()


@pytest.fixture
def studio(make_studio):
    return make_studio()


def start(studio, label: str = "ball", code: str | None = RISE_AND_FADE):
    """Tabletop, one labelled object, the rise-and-fade plan, optionally version 1 of hypothesis A."""
    scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    sel = studio.select(scene, label=label, preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene, "rise", phases=PHASES, selection_id=sel)["animation_id"]
    if code is not None:
        studio.set_field(anim, code)
    return scene, sel, anim

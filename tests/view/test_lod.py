"""Level of detail against the full render: every simplified cell, not only the one the plan measured."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.executor import compile_field
from pvfx_mcp.view import lod
from pvfx_mcp.view.snapshots import animation_frames

from .conftest import psnr
from .test_snapshots import BEND, SWAY_GOLD

pytestmark = pytest.mark.shared_data


@pytest.fixture
def small_scene_lod(monkeypatch):
    """LOD is for large scenes; on the 125k capture at a small cell size it has as much to merge."""
    monkeypatch.setattr(lod, "MIN_GAUSSIANS", 0)
    with lod._PLANS_LOCK:
        lod._PLANS.clear()
    yield
    with lod._PLANS_LOCK:
        lod._PLANS.clear()


@pytest.mark.parametrize("src,kind", [(SWAY_GOLD, "rigid: merged once, placed by its pose"),
                                      (BEND, "per-Gaussian maps: merged again every frame")])
def test_simplified_cells_hold_the_bound_against_the_full_render(playbot, executor, small_scene_lod, src, kind):
    scene = playbot
    mask = np.zeros(scene.cloud.n, bool)
    mask[scene.cloud.means[:, 2] > np.quantile(scene.cloud.means[:, 2], 0.4)] = True
    prog = compile_field(src)
    args = (scene, mask, [("A v1", prog)], executor, [0.0, 0.7, 1.4], ["front", "left"], 96, 2.0, 7)
    simple = animation_frames(*args, lod=True)
    full = animation_frames(*args, lod=False)
    rep = simple.facts["simplified"]
    assert rep["drawn"] < 0.8 * rep["gaussians"], (kind, rep)  # it did simplify (else this test means nothing)
    assert rep["psnr_db"] >= lod.MIN_PSNR_DB and "each of its 2 views" in rep["measured_on"], rep
    for key, img in simple.cells.items():
        if key[2] == 0:  # the check's own full renders are the first cells
            assert np.array_equal(img, full.cells[key]), key
            continue
        db = psnr(img / 255.0, full.cells[key] / 255.0)
        # checked on the first frame of every view; later frames of the same views stay near the bound
        assert db >= lod.MIN_PSNR_DB - 2.0, (kind, key, db)
    assert "merged" in rep["what"] and rep["threshold_db"] == lod.MIN_PSNR_DB


def test_small_scenes_are_never_simplified(playbot, executor):
    mask = np.ones(playbot.cloud.n, bool)
    frames = animation_frames(playbot, mask, [("A v1", compile_field(BEND))], executor, [0.5], ["front"], 96, 2.0, 7)
    assert "simplified" not in frames.facts  # below MIN_GAUSSIANS: every Gaussian drawn, nothing reported


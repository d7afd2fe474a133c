"""Level of detail against the full render: every simplified cell, not only the one the plan measured."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.executor import compile_field
from pvfx_mcp.view import lod, visibility
from pvfx_mcp.view.canvas import view_for
from pvfx_mcp.view.snapshots import animation_frames, scene_overview

from .conftest import psnr
from .test_snapshots import BEND, SWAY_GOLD

pytestmark = pytest.mark.shared_data


ROTATE = """
def centers(t, xyz, ctx):
    # the whole selection turns about the vertical through its base centre: a rigid pose per frame
    a = {amp} * np.sin(2.0 * t)
    px, py = ctx.center[0], ctx.center[1]
    dx, dy = xyz[:, 0] - px, xyz[:, 1] - py
    out = xyz.copy()
    out[:, 0] = px + np.cos(a) * dx - np.sin(a) * dy
    out[:, 1] = py + np.sin(a) * dx + np.cos(a) * dy
    return out

def colors(t, rgb, ctx):
    return lerp(rgb, {tint}, smoothstep(0.0, 2.0, t))
"""


def _forget(scene):
    with lod._PLANS_LOCK:
        lod._PLANS.clear()
    view_for(scene)._seen = None  # what earlier tests' renders recorded


@pytest.fixture
def small_scene_lod(monkeypatch, playbot):
    """LOD is for large scenes; on the 125k capture at a small cell size it has as much to simplify."""
    monkeypatch.setattr(visibility, "MIN_GAUSSIANS", 0)
    _forget(playbot)
    yield
    _forget(playbot)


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
    times = args[4]
    exact = {(label, times.index(t)) for label, t in rep["full_detail"]}
    # one hypothesis alone is checked at two frames: where it is farthest from rest, then where it is
    # farthest from rest and from that (never the rest pose itself)
    assert len(exact) == 2 and ("A v1", 0) not in exact, rep["full_detail"]
    for key, img in simple.cells.items():
        if (key[0], key[2]) in exact:  # the check's own full renders are these cells
            assert np.array_equal(img, full.cells[key]), key
            continue
        db = psnr(img / 255.0, full.cells[key] / 255.0)
        # the frames between those checked stay near the bound
        assert db >= lod.MIN_PSNR_DB - 2.0, (kind, key, db)
    assert "merged" in rep["what"] and rep["threshold_db"] == lod.MIN_PSNR_DB


@pytest.mark.parametrize("src,kind", [(ROTATE, "rigid: drawn at its rest pose through moved cameras"),
                                      (BEND.replace("0.4 * t", "{amp} * t").replace("{tint}", ""),
                                       "per-Gaussian maps")])
def test_unseen_gaussians_are_left_out_within_the_bound_in_every_cell(playbot, executor, small_scene_lod, src,
                                                                       kind, monkeypatch):
    # One capture of 125k hides less than a room of millions (a 3M scene leaves out 57%, here 17-26%):
    # leaving out is the only candidate, and worth it from 5%.
    monkeypatch.setattr(lod, "LEVELS", ())
    monkeypatch.setattr(lod, "MIN_GAIN", 0.95)
    monkeypatch.setattr(lod, "PRUNE_PX", (0.003, 0.001))
    scene = playbot
    scene_overview(scene)  # as load_scene does: three full renders record what each Gaussian adds
    mask = np.ones(scene.cloud.n, bool)  # the whole capture moves: nothing static to fall back on
    progs = [("A v1", compile_field(src.format(amp=0.3, tint="[1.0, 0.8, 0.2]"))),
             ("B v1", compile_field(src.format(amp=-0.5, tint="[0.2, 0.5, 1.0]")))]
    args = (scene, mask, progs, executor, [0.1, 0.6, 1.1, 1.6], ["front", "left"], 160, 2.0, 7)
    simple = animation_frames(*args, lod=True)
    full = animation_frames(*args, lod=False)
    rep = simple.facts["simplified"]
    assert "left out" in rep["what"] and rep["drawn"] < lod.MIN_GAIN * rep["gaussians"], (kind, rep)
    assert rep["psnr_db"] >= lod.MIN_PSNR_DB and "A v1 t=" in rep["measured_on"] and "B v1 t=" in rep["measured_on"], rep
    assert set(simple.cells) == set(full.cells)
    times = args[4]
    exact = {(label, times.index(t)) for label, t in rep["full_detail"]}
    # every hypothesis is checked where it is farthest from rest: the turn's largest |sin 2t| (t=0.6), the
    # bend's last time (it grows with t)
    farthest = 1 if "rigid" in kind else 3
    assert exact == {("A v1", farthest), ("B v1", farthest)}, rep["full_detail"]
    for key, img in simple.cells.items():
        if (key[0], key[2]) in exact:  # the check's own full renders are these cells
            assert np.array_equal(img, full.cells[key]), key
            continue
        db = psnr(img / 255.0, full.cells[key] / 255.0)
        # the frames between those checked stay near the bound
        assert db >= lod.MIN_PSNR_DB - 2.0, (kind, key, db)


def test_small_scenes_are_never_simplified(playbot, executor):
    mask = np.ones(playbot.cloud.n, bool)
    frames = animation_frames(playbot, mask, [("A v1", compile_field(BEND))], executor, [0.5], ["front"], 96, 2.0, 7)
    assert "simplified" not in frames.facts  # below visibility.MIN_GAUSSIANS: every Gaussian drawn, nothing reported


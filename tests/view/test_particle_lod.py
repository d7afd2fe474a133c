"""A sheet of a moving selection plus an emitter: the selection may be simplified (level of detail), the
particles are drawn in full over it, and every cell stays within the bound of the full render."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.animation.timeline import SelectionTrack, Timeline
from pvfx_mcp.animation.track_kinds.emitter import EmitterTrack
from pvfx_mcp.executor import compile_field
from pvfx_mcp.view import lod
from pvfx_mcp.view.snapshots import timeline_frames

from .conftest import psnr
from .test_lod import small_scene_lod  # noqa: F401 (fixture)
from .test_snapshots import SWAY_GOLD

pytestmark = pytest.mark.shared_data

SPARKS = """
PARTICLES = 8000

def particle_centers(t, ctx):
    age, frac, alive = particle_life(t, ctx, start=-0.5, end=2.0, lifetime=1.0)
    src = ctx.xyz[(ctx.pid * 7919) % ctx.n]
    return src + 0.0 * age[:, None]  # on the source's rest points: the framing stays the selection's

def particle_colors(t, ctx):
    age, frac, alive = particle_life(t, ctx, start=-0.5, end=2.0, lifetime=1.0)
    return fire_ramp(frac)

def particle_opacities(t, ctx):
    age, frac, alive = particle_life(t, ctx, start=-0.5, end=2.0, lifetime=1.0)
    return alive * 1.0

def particle_sizes(t, ctx):
    return np.full(ctx.k, 0.015 * ctx.extent.max())
"""


def test_particles_over_a_simplified_selection_hold_the_bound(playbot, executor, small_scene_lod):  # noqa: F811
    scene = playbot
    idx = np.flatnonzero(scene.cloud.means[:, 2] > np.quantile(scene.cloud.means[:, 2], 0.4))
    window = (0.0, 2.0)
    sel = SelectionTrack("main", scene.cloud, idx, compile_field(SWAY_GOLD), executor, window, 7)
    fx = EmitterTrack("fx", scene.cloud, scene.cloud.means[idx].astype(np.float32),
                      scene.cloud.base_rgb()[idx].astype(np.float32), compile_field(SPARKS), executor, window, 7)
    times, views = [0.0, 0.7, 1.4], ["front", "left"]
    with_fx = Timeline(scene.cloud, [sel, fx])
    simple = timeline_frames(scene, [("A v1", with_fx)], times, views, 96, lod=True)
    full = timeline_frames(scene, [("A v1", with_fx)], times, views, 96, lod=False)
    bare = timeline_frames(scene, [("A v1", Timeline(scene.cloud, [sel]))], times, views, 96, lod=False)
    rep = simple.facts["simplified"]
    assert rep["drawn"] < 0.8 * rep["gaussians"], rep  # it did simplify, with the emitter there
    assert simple.facts["gaussians_per_frame"]["max"] > scene.cloud.n
    for key, img in simple.cells.items():
        db = psnr(img / 255.0, full.cells[key] / 255.0)
        assert db >= lod.MIN_PSNR_DB - 2.0, (key, db)
        # the particles are in every cell (the check's first cells too): far closer than the sheet without them
        assert psnr(full.cells[key] / 255.0, bare.cells[key] / 255.0) < db - 3.0, (key, db)

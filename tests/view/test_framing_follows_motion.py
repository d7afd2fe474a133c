"""Framing that follows the motion, on real captures: the card box tipping over, the plant rising, smoke.

Every cell of a row shares its view's camera, and that camera keeps the moved
selection (its 2-98th percentile box at every time of the clip, not only the
rendered ones) inside the image; stray debris does not shrink the object.
"""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.executor import compile_field
from pvfx_mcp.scene import load_scene_file
from pvfx_mcp.view.framing import framing_margin, motion_bounds
from pvfx_mcp.view.snapshots import animation_frames, clip_path

pytestmark = pytest.mark.shared_data

TIP_OVER = """\
def centers(t, xyz, ctx):
    a = 1.5 * smoothstep(0.0, 2.0, t)  # tips over about its front bottom edge
    px, pz = ctx.bbox_max[0], ctx.bbox_min[2]
    dx, dz = xyz[:, 0] - px, xyz[:, 2] - pz
    out = xyz.copy()
    out[:, 0] = px + dx * np.cos(a) + dz * np.sin(a)
    out[:, 2] = pz - dx * np.sin(a) + dz * np.cos(a)
    return out
"""
RISE = """\
def centers(t, xyz, ctx):
    out = xyz.copy()
    out[:, 2] += 1.5 * ctx.extent[2] * smoothstep(0.0, 3.0, t)
    return out
"""
SMOKE = """\
def centers(t, xyz, ctx):
    r = ctx.rng.normal(size=(ctx.n, 3))
    s = smoothstep(0.0, 3.0, t)
    out = xyz + 0.6 * ctx.extent * r * s
    out[:, 2] += 2.0 * ctx.extent[2] * s
    return out
"""


def _inside_share(cam, pts) -> float:
    h = np.c_[pts, np.ones(len(pts))] @ cam.viewmat.T
    z = h[:, 2]
    u, v = cam.fx * h[:, 0] / z + cam.cx, cam.fy * h[:, 1] / z + cam.cy
    ok = (z > 0) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
    return float(ok.mean())


@pytest.fixture(scope="module")
def tarot(scenes_dir):
    return load_scene_file(scenes_dir / "academic_tarot_cards.ply", up="-y")


@pytest.fixture(scope="module")
def plant_scene(scenes_dir):
    return load_scene_file(scenes_dir / "plant.ply", up="-y")


@pytest.mark.parametrize("case", ["tarot box tips over", "plant rises", "plant turns to smoke"])
def test_every_time_of_the_clip_stays_in_frame(case, tarot, plant_scene, executor):
    if case.startswith("tarot"):
        scene, src = tarot, TIP_OVER
        mask = scene.cloud.means[:, 2] > -0.44  # the card box (the mat is below)
    else:
        scene, src = plant_scene, RISE if "rises" in case else SMOKE
        mask = scene.cloud.means[:, 2] > -0.13  # the foliage
    prog = compile_field(src)
    # only the rest pose is rendered: the cameras still frame the whole clip
    frames = animation_frames(scene, mask, [("A v1", prog)], executor, [0.0], ["front", "left"], 96, 4.0, 7,
                              lod=False)
    from pvfx_mcp.animation.motion import RestPose

    path = clip_path(RestPose(scene.cloud, mask), prog, executor, 4.0, 7)
    assert len(path) >= 9
    for view, cam in frames.cameras.items():
        for t, pts in zip(np.linspace(0, 4, len(path)), path):
            assert _inside_share(cam, pts) >= 0.97, (case, view, t)


def test_far_debris_does_not_shrink_the_object():
    rng = np.random.default_rng(0)
    obj = rng.normal(size=(5000, 3)) * 0.1
    moved = obj.copy()
    moved[:20] += 50.0  # a few pieces flung far
    lo, hi = motion_bounds(obj, [moved])
    assert np.all(hi - lo < 1.0)


def test_margin_and_zoom():
    assert framing_margin() == pytest.approx(1.2)
    assert framing_margin(0.5, 2.0) == pytest.approx(0.75)
    for bad in ({"margin": -1}, {"zoom": 0.0}, {"zoom": float("nan")}):
        with pytest.raises(InvalidArgument):
            framing_margin(**bad)

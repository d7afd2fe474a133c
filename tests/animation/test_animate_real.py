"""Applying real field programs to real captures: faithful covariances, SH recolouring, selection only."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pvfx_mcp.animation.apply import animate_frames
from pvfx_mcp.executor import compile_field
from pvfx_mcp.scene.frame import rotate_cloud
from pvfx_mcp.scene.model import SH_C0
from pvfx_mcp.renderer import named_view_camera, render

SPIN_90 = """
def centers(t, xyz, ctx):
    ang = 0.5 * np.pi * t / ctx.duration
    c, s = np.cos(ang), np.sin(ang)
    x = xyz[:, 0] - ctx.center[0]
    y = xyz[:, 1] - ctx.center[1]
    out = xyz.copy()
    out[:, 0] = ctx.center[0] + c * x - s * y
    out[:, 1] = ctx.center[1] + s * x + c * y
    return out
"""


def draw(cloud, cam):
    return render(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh, cam).rgb.numpy()


def square_camera(cloud, size=96):
    lo, hi = cloud.bbox()
    ctr, r = (lo + hi) / 2, float(np.max(hi - lo)) / 2
    return named_view_camera("front", ctr - r, ctr + r, size, size), ctr


def test_spin_90_renders_like_the_capture_rotated_at_load(scenes_dir, executor, load_canonical):
    cloud = load_canonical(scenes_dir / "plant.ply", every=6)
    cam, ctr = square_camera(cloud)
    R = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    bbox_ctr = (cloud.means.min(0) + cloud.means.max(0)) / 2  # ctx.center is the bbox centre
    reference = draw(rotate_cloud(cloud, R, bbox_ctr - R @ bbox_ctr), cam)
    mask = np.ones(cloud.n, bool)
    prog = compile_field(SPIN_90)
    faithful = animate_frames(cloud, mask, prog, executor, [1.0], 1.0, 0)[0]
    plain = animate_frames(cloud, mask, prog, executor, [1.0], 1.0, 0, faithful=False)[0]
    err_faithful = np.abs(draw(faithful, cam) - reference).mean()
    err_plain = np.abs(draw(plain, cam) - reference).mean()
    assert err_faithful < 1e-3, err_faithful
    assert err_plain > 10 * err_faithful and err_plain > 2e-3, (err_plain, err_faithful)


def test_gold_on_sh2_scene_drops_the_old_highlights(scenes_dir, executor, load_canonical):
    cloud = load_canonical(scenes_dir / "extra" / "playbot_lod2.ply", every=6)
    assert cloud.sh_degree == 2
    gold = [1.0, 0.78, 0.2]
    prog = compile_field(f"def colors(t, rgb, ctx):\n    return lerp(rgb, {gold}, smoothstep(0.0, 1.0, t))\n")
    frame = animate_frames(cloud, np.ones(cloud.n, bool), prog, executor, [1.0], 1.0, 0)[0]
    # the oracle: the same splats painted flat gold (no view-dependent bands at all)
    flat = cloud.copy()
    flat.sh[:, 0] = (np.asarray(gold, np.float32) - 0.5) / SH_C0
    flat.sh[:, 1:] = 0.0
    # only the DC term replaced: the old texture's highlights stay
    dc_only = flat.copy()
    dc_only.sh[:, 1:] = cloud.sh[:, 1:]
    cam, _ = square_camera(cloud)
    want = draw(flat, cam)
    err = np.abs(draw(frame, cam) - want).mean()
    err_dc_only = np.abs(draw(dc_only, cam) - want).mean()
    assert err < 0.5 * err_dc_only, (err, err_dc_only)
    assert err < 0.01, err
    # half-way, the colour moved less: the bands are damped, not removed
    half = animate_frames(cloud, np.ones(cloud.n, bool), prog, executor, [0.5], 1.0, 0)[0]
    ratio = np.abs(half.sh[:, 1:]).sum() / np.abs(cloud.sh[:, 1:]).sum()
    assert 0.0 < ratio < 1.0


def test_only_the_selection_moves_and_fields_see_it_alone(scenes_dir, executor, load_canonical):
    cloud = load_canonical(scenes_dir / "academic_tarot_cards.ply", every=4)
    box = cloud.means[:, 2] > -0.44  # file y < 0.44: the card box without the mat under it
    prog = compile_field(
        "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] = out[:, 2] + t * ctx.extent[2]\n    return out\n"
        "def opacities(t, alpha, ctx):\n    return alpha * 0.5\n"
    )
    f = animate_frames(cloud, box, prog, executor, [1.0], 2.0, 0)[0]
    np.testing.assert_array_equal(f.means[~box], cloud.means[~box])
    np.testing.assert_array_equal(f.opacities[~box], cloud.opacities[~box])
    np.testing.assert_array_equal(f.scales[~box], cloud.scales[~box])
    box_height = np.ptp(cloud.means[box, 2])  # ctx.extent is the selection's, not the scene's
    np.testing.assert_allclose(f.means[box, 2] - cloud.means[box, 2], box_height, rtol=1e-4)
    np.testing.assert_allclose(f.opacities[box], cloud.opacities[box] * 0.5, rtol=1e-6)
    # a pure translation leaves every splat's shape alone
    np.testing.assert_array_equal(f.scales[box], cloud.scales[box])
    np.testing.assert_array_equal(f.quats[box], cloud.quats[box])


def test_field_moving_ctx_xyz_keeps_splat_shapes(plant, executor):
    # it ignores its xyz argument: J = 0, so the guard keeps the rest shape instead of collapsing the splats
    prog = compile_field("def centers(t, xyz, ctx):\n    return ctx.xyz * (1.0 + t)\n")
    sel = np.arange(0, plant.n, 10)
    f = animate_frames(plant, sel, prog, executor, [0.5], 1.0, 0)[0]
    np.testing.assert_allclose(f.means[sel], plant.means[sel] * 1.5, rtol=1e-5)
    np.testing.assert_allclose(f.scales[sel], plant.scales[sel], rtol=1e-3)
    assert np.isfinite(f.quats).all()


@pytest.mark.parametrize("name", ["b12_bounce_squash", "b15_twist", "b04_powder_keg"])
def test_corpus_motion_fields_give_finite_bounded_splats(corpus_dir, plant, executor, name):
    prog = compile_field((corpus_dir / "benign" / f"{name}.py").read_bytes())
    sel = np.arange(0, plant.n, 8)
    frames = animate_frames(plant, sel, prog, executor, [0.0, 1.3, 2.9], 4.0, 7)
    for f in frames:
        assert np.isfinite(f.means).all() and np.isfinite(f.scales).all() and np.isfinite(f.quats).all()
        assert (f.scales[sel] <= 20.0 * plant.scales[sel].max(axis=1, keepdims=True) + 1e-6).all()


EXPLODE_RANDOM = """
def centers(t, xyz, ctx):
    d = xyz - ctx.center
    dirs = d / (np.linalg.norm(d, axis=1)[:, None] + 1e-6)
    speed = (1.0 + 3.0 * ctx.rng.random(size=ctx.n)) * np.max(ctx.extent)
    return xyz + dirs * (speed * t)[:, None]
"""

GROW_UNIFORM = """
def centers(t, xyz, ctx):
    return ctx.center + (xyz - ctx.center) * (1.0 + 0.5 * t)
"""


def test_tearing_motion_keeps_splat_shapes_while_solid_motion_deforms_them(plant, executor):
    """An explosion with per-Gaussian speeds must not inflate splats into a balloon; a uniform growth must."""
    from pvfx_mcp.executor import compile_field
    from pvfx_mcp.animation import animate_frames

    sub = plant.subset(np.arange(0, plant.n, 8))
    mask = np.ones(sub.n, bool)
    ratio = {}
    for name, src in (("explode", EXPLODE_RANDOM), ("grow", GROW_UNIFORM)):
        (frame,) = animate_frames(sub, mask, compile_field(src), executor, [1.0], duration=2.0, seed=7)
        ratio[name] = float(np.median(frame.scales.max(axis=1) / sub.scales.max(axis=1)))
    assert ratio["grow"] == pytest.approx(1.5, rel=0.05)  # J of a uniform 1.5x growth is applied
    assert ratio["explode"] < 1.3  # torn apart: each piece keeps (about) its rest shape

"""A large render drawn in bands of rows equals the whole render (real captures).

Bands are drawn only for large scenes (``bands.MIN_GAUSSIANS``); these tests lower that bar to draw
the 113k and 125k captures in bands. Not bit for bit: a band's tiles share the compositor's batched
matrix products differently (rounding, under 1e-4), and which of two Gaussians at the same depth goes
first or a last-bit difference across the 1/255 or T < 1e-4 thresholds may change a handful of pixels.
"""

from __future__ import annotations

import numpy as np
import pytest
from pvfx_mcp.renderer import render
from pvfx_mcp.view import Layer, SceneView, bands, robust_bounds, sh_transform, view_camera, visibility

from .conftest import psnr


def same_image(a, b) -> None:
    """As test_static_moving's, with rounding-level differences (under 1e-4: a band's tiles batch
    differently in the compositor's matrix products) let through."""
    d = (a.rgb - b.rgb).abs().amax(-1)
    assert float(d.max()) < 1e-2, float(d.max())
    assert float((d > 1e-4).float().mean()) < 2e-3
    assert psnr(a.rgb.numpy(), b.rgb.numpy()) > 70.0

pytestmark = pytest.mark.shared_data


def _camera(scene, view="front", size=256):
    lo, hi = robust_bounds(scene.cloud.means)
    return view_camera(view, lo, hi, size)


def _render(scene, cam):
    c = scene.cloud
    return render(c.means, c.quats, c.scales, c.opacities, c.sh, cam, background=(1.0, 1.0, 1.0),
                  sh_dir_transform=sh_transform(scene), need_top=True)


def test_a_band_of_a_camera_renders_those_rows_of_the_whole_image(plant):
    cam = _camera(plant)
    whole = _render(plant, cam)
    parts = [_render(plant, cam.band(a, b)) for a, b in ((0, 96), (96, 200), (200, 256))]
    assert [p.rgb.shape[0] for p in parts] == [96, 104, 56]
    stitched = bands.stitch(parts)
    same_image(stitched, whole)
    assert float((stitched.top_id == whole.top_id).float().mean()) > 0.999
    assert float((stitched.alpha - whole.alpha).abs().max()) < 1e-2
    with pytest.raises(ValueError, match="not inside"):
        cam.band(200, 300)


def test_a_band_clamps_the_projection_as_the_whole_image_does(plant):
    """The EWA Jacobian is clamped to 1.3x the field of view: a band keeps the whole image's bounds (a band
    camera made only by shifting cy and cutting the height clamps at its own, narrower ones)."""
    cam = _camera(plant)
    band = cam.band(0, 64)
    assert band.jacobian_limits == cam.jacobian_limits
    lone = band.__class__(band.fx, band.fy, band.cx, band.cy, band.width, band.height, band.viewmat)
    assert lone.jacobian_limits[3] < cam.jacobian_limits[3]  # its own bound below is far tighter


@pytest.fixture
def banded(monkeypatch):
    """Bands for any scene size, on two render threads, counted."""
    monkeypatch.setattr(bands, "MIN_GAUSSIANS", 0)
    monkeypatch.setenv("PVFX_RENDER_THREADS", "2")
    calls = []
    real = bands.render_bands

    def counting(draw, count):
        calls.append(count)
        return real(draw, count)

    monkeypatch.setattr(bands, "render_bands", counting)
    return calls


def _whole(monkeypatch):
    monkeypatch.setattr(bands, "rows_for", lambda *a: None)


def test_a_scene_render_in_bands_is_the_whole_render_and_records_what_each_gaussian_added(
        playbot, banded, monkeypatch):
    monkeypatch.setattr(visibility, "MIN_GAUSSIANS", 0)
    cam = _camera(playbot, "front-left", 192)
    split = SceneView(playbot.cloud, sh_transform(playbot))
    out = split.render(cam, need_top=True)
    assert banded == [1, 2, 2]  # one slice projected, two bands gathered, two composited
    ref = _render(playbot, cam)
    same_image(out, ref)
    assert float((out.top_id == ref.top_id).float().mean()) > 0.999
    _whole(monkeypatch)
    whole = SceneView(playbot.cloud, sh_transform(playbot))
    whole.render(cam)
    # what each Gaussian added: a Gaussian across the cut added to both bands, and its figure is the sum
    assert split.seen.renders == whole.seen.renders == 1
    np.testing.assert_allclose(split.seen.world.numpy(), whole.seen.world.numpy(), rtol=1e-3, atol=1e-9)
    assert float(whole.seen.world.max()) > 0


def test_a_frame_with_every_gaussian_moving_in_bands_is_the_whole_render(plant, banded):
    cloud = plant.cloud
    cam = _camera(plant, "left", 160)
    every = np.arange(cloud.n)
    shifted = cloud.means + np.float32(0.02)
    sv = SceneView(cloud, sh_transform(plant))
    out = sv.render(cam, [Layer(every, shifted, cloud.opacities, cloud.sh, cloud.quats, cloud.scales)])
    assert banded == [1, 2, 2]
    moved = cloud.copy()
    moved.means[:] = shifted
    ref = render(moved.means, moved.quats, moved.scales, moved.opacities, moved.sh, cam, background=(1.0, 1.0, 1.0),
                 sh_dir_transform=sh_transform(plant))
    same_image(out, ref)


def test_cuts_fall_on_tile_rows_and_share_the_centres_out(playbot):
    cam = _camera(playbot, "front", 256)
    for k in (2, 3, 4):
        cuts = bands._balanced_cuts(cam, playbot.cloud.means, k)
        edges = [0] + cuts + [cam.height]
        assert len(cuts) == k - 1 and all(c % bands.ROW_STEP == 0 for c in cuts)
        assert all(b - a >= bands.MIN_ROWS for a, b in zip(edges[:-1], edges[1:])), edges
        v = cam.viewmat
        p = playbot.cloud.means.astype(np.float64) @ v[:3, :3].T + v[:3, 3]
        y = cam.fy * p[:, 1] / p[:, 2] + cam.cy
        y = y[(p[:, 2] > 0) & (y >= 0) & (y < cam.height)]
        if k == 2:  # as many centres on either side: the nearest tile row to their median
            assert abs(cuts[0] - np.median(y)) <= bands.ROW_STEP, (cuts, np.median(y))
        # (with more bands, the robot's centres lie within 40 rows: bands MIN_ROWS high take the cuts apart)
    # a camera that sees nothing still gets valid bands (equal rows)
    away = cam.band(0, cam.height)
    away.viewmat = away.viewmat.copy()
    away.viewmat[2, 3] -= 1e6
    cuts = bands._balanced_cuts(away, playbot.cloud.means, 2)
    assert cuts == [128]


def test_on_a_render_thread_or_with_one_thread_a_render_is_drawn_whole(plant, monkeypatch):
    monkeypatch.setattr(bands, "MIN_GAUSSIANS", 0)
    cam = _camera(plant)
    monkeypatch.setenv("PVFX_RENDER_THREADS", "1")
    assert bands.rows_for(cam, plant.cloud.means, plant.cloud.n) is None
    monkeypatch.setenv("PVFX_RENDER_THREADS", "2")
    assert bands.rows_for(cam, plant.cloud.means, plant.cloud.n) is not None
    from pvfx_mcp.view.parallel import render_each

    inside = render_each(lambda _: bands.rows_for(cam, plant.cloud.means, plant.cloud.n), [0, 1])
    assert inside == [None, None]


def test_a_plain_render_of_arrays_in_bands_is_the_whole_render(plant, banded):
    """Tinted copies (selection previews, numbered marks) go through ``render_gaussians``: banded too."""
    from pvfx_mcp.view import render_gaussians

    c = plant.cloud
    cam = _camera(plant, "front-left", 200)
    out = render_gaussians(c.means, c.quats, c.scales, c.opacities, c.sh, cam, need_top=True)
    assert banded == [1, 2, 2]  # projected once, composited in two bands
    ref = render(c.means, c.quats, c.scales, c.opacities, c.sh, cam, background=(1.0, 1.0, 1.0), need_top=True)
    same_image(out, ref)
    assert float((out.top_id == ref.top_id).float().mean()) > 0.999


def _turn(deg: float) -> np.ndarray:
    a = np.radians(deg)
    pose = np.eye(4)
    pose[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    pose[:3, 3] = [0.01, 0.0, -0.02]
    return pose


def test_a_frame_split_in_slices_and_bands_is_the_whole_render_and_records_what_moved(plant, banded, monkeypatch):
    """Nothing static, several slices (one set turned by a pose, one moved plainly) and two bands: the same
    image as the whole render, and what the moved Gaussians added recorded as the whole render records it."""
    from pvfx_mcp.renderer import split

    monkeypatch.setattr(split, "MIN_SLICE", 20_000)
    monkeypatch.setattr(visibility, "MIN_GAUSSIANS", 0)
    cloud = plant.cloud
    cam = _camera(plant, "front", 160)
    half = cloud.n // 2
    a, b = np.arange(half), np.arange(half, cloud.n)
    pose = _turn(20.0)
    layers = [Layer(a, cloud.means[a], cloud.opacities[a], cloud.sh[a], cloud.quats[a], cloud.scales[a], pose=pose),
              Layer(b, cloud.means[b] + np.float32(0.02), cloud.opacities[b], cloud.sh[b], cloud.quats[b],
                    cloud.scales[b])]
    sv = SceneView(cloud, sh_transform(plant))
    out = sv.render(cam, layers, need_top=True, record_moved=True)
    assert banded == [4, 2, 2]  # each set in two slices
    _whole(monkeypatch)
    ref_view = SceneView(cloud, sh_transform(plant))
    ref = ref_view.render(cam, layers, need_top=True, record_moved=True)
    same_image(out, ref)
    assert float((out.top_id == ref.top_id).float().mean()) > 0.999
    assert sv.seen.renders == ref_view.seen.renders == 1
    np.testing.assert_allclose(sv.seen.world.numpy(), ref_view.seen.world.numpy(), rtol=1e-3, atol=1e-9)
    assert float((ref_view.seen.world[:half] > 0).float().mean()) > 0.05  # the posed set was seen too
    # the turned set really is turned: drawn unposed, the picture differs
    plain = SceneView(cloud, sh_transform(plant)).render(
        cam, [Layer(a, cloud.means[a], cloud.opacities[a], cloud.sh[a], cloud.quats[a], cloud.scales[a]), layers[1]])
    assert psnr(plain.rgb.numpy(), out.rgb.numpy()) < 30.0


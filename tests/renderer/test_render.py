"""The renderer against closed forms, gsplat's torch reference, and a brute-force compositor."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import torch

try:  # tests/renderer is a package in this repo; keep working if it is collected as a plain directory too
    from .renderer_oracle import brute_force_render, gsplat_colors, gsplat_project
except ImportError:
    from renderer_oracle import brute_force_render, gsplat_colors, gsplat_project

from pvfx_mcp.renderer import Camera, look_at, orbit_camera, render, to_uint8
from pvfx_mcp.renderer.projection import project, quat_scale_to_covar
from pvfx_mcp.renderer.sh import sh_to_rgb
from pvfx_mcp.renderer import binning
from pvfx_mcp.renderer.binning import TILES, bin_gaussians, choose_tile

SCENES = ["plant.ply", "academic_tarot_cards.ply", "extra/playbot_lod2.ply"]


@pytest.fixture(autouse=True)
def _eager(monkeypatch):
    # Correctness of the eager path; the compiled kernel is exercised in test_compiled_matches_eager.
    monkeypatch.setenv("PVFX_RENDER_COMPILE", "0")


_CACHE: dict = {}


def _load(scenes_dir, name):
    from pvfx_mcp.scene import load_ply

    key = str(scenes_dir / name)
    if key not in _CACHE:
        _CACHE[key] = load_ply(scenes_dir / name)
    return _CACHE[key]


def _test_camera(cloud, az, el, size):
    lo, hi = cloud.bbox()
    centre = (lo + hi) / 2
    return orbit_camera(centre, az, el, 2.2 * float(np.linalg.norm(hi - lo)) / 2 / math.sin(math.radians(20)) / 2,
                        up=(0, -1, 0), width=size, height=size, fov_deg=40)


def _subset(cloud, n_dense=1500, n_random=700, seed=0):
    """A dense clump (saturates pixels: early termination) plus a random sprinkle."""
    rng = np.random.default_rng(seed)
    anchor = cloud.means[rng.integers(cloud.n)]
    near = np.argsort(np.linalg.norm(cloud.means - anchor, axis=1))[:n_dense]
    rest = rng.choice(cloud.n, n_random, replace=False)
    return cloud.subset(np.unique(np.concatenate([near, rest])))


def _render_cloud(cloud, cam, **kw):
    return render(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh, cam, **kw)


# --- closed form ---------------------------------------------------------------------------------------------

def test_single_gaussian_closed_form():
    W, H, f, z, s, o = 48, 40, 60.0, 2.0, 0.05, 0.8
    cam = Camera(f, f, W / 2, H / 2, W, H, np.eye(4))
    colour = np.array([0.9, 0.4, 0.1])
    sh = ((colour - 0.5) / 0.28209479177387814)[None, None, :]
    bg = np.array([0.1, 0.2, 0.3])
    out = render(np.array([[0.0, 0.0, z]]), np.array([[2.0, 0, 0, 0]]), np.full((1, 3), s), np.array([o]), sh,
                 cam, background=bg)
    var = (f * s / z) ** 2 + 0.3  # EWA on the optical axis plus the 0.3 px^2 dilation
    ys, xs = np.mgrid[0:H, 0:W] + 0.5
    alpha = np.minimum(0.99, o * np.exp(-0.5 * ((xs - W / 2) ** 2 + (ys - H / 2) ** 2) / var))
    alpha = np.where(alpha >= 1 / 255, alpha, 0.0)
    expected = alpha[..., None] * colour + (1 - alpha[..., None]) * bg
    np.testing.assert_allclose(out.rgb.numpy(), expected, atol=2e-5)
    np.testing.assert_allclose(out.alpha.numpy(), alpha, atol=2e-5)
    np.testing.assert_allclose(out.depth.numpy()[alpha > 0], z, rtol=1e-5)
    assert np.all(out.depth.numpy()[alpha == 0] == 0)
    assert np.all(out.top_id.numpy()[alpha > 0] == 0) and np.all(out.top_id.numpy()[alpha == 0] == -1)


def test_empty_scene_is_background():
    cam = look_at((3, 0, 0), (0, 0, 0), width=20, height=10)
    out = render(np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 1, 3)), cam,
                 background=(0.2, 0.4, 0.6))
    assert out.rgb.shape == (10, 20, 3)
    np.testing.assert_allclose(out.rgb.numpy(), np.broadcast_to([0.2, 0.4, 0.6], (10, 20, 3)), atol=1e-7)
    assert float(out.alpha.abs().max()) == 0 and int(out.top_id.max()) == -1
    assert to_uint8(out.rgb).dtype == np.uint8 and to_uint8(out.rgb)[0, 0, 2] == 153


def test_bad_shapes_raise():
    cam = look_at((3, 0, 0), (0, 0, 0), width=8, height=8)
    with pytest.raises(ValueError, match="sh"):
        render(np.zeros((2, 3)), np.zeros((2, 4)), np.ones((2, 3)), np.ones(2), np.zeros((2, 5, 3)), cam)
    with pytest.raises(ValueError, match="quats"):
        render(np.zeros((2, 3)), np.zeros((3, 4)), np.ones((2, 3)), np.ones(2), np.zeros((2, 1, 3)), cam)


# --- brute-force oracle on real captures ---------------------------------------------------------------------

@pytest.mark.shared_data
@pytest.mark.parametrize("tile", TILES)
@pytest.mark.parametrize("name", SCENES)
def test_matches_brute_force_on_real_captures(scenes_dir, name, tile, monkeypatch):
    monkeypatch.setattr(binning, "choose_tile", lambda *a, **k: tile)  # each tile edge against the oracle
    cloud = _subset(_load(scenes_dir, name))
    cam = _test_camera(cloud, 30, 20, 64)
    bg = (0.3, 0.5, 0.7)
    out = _render_cloud(cloud, cam, background=bg)
    rgb, alpha, depth, top = brute_force_render(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh,
                                                cam, background=bg)
    assert float(alpha.max()) > 0.999, "the oracle view should saturate some pixels (early termination)"
    assert float((alpha > 0.01).float().mean()) > 0.1
    diff = (out.rgb - rgb).abs()
    assert float(diff.mean()) <= 0.5 / 255, float(diff.mean()) * 255
    assert float(diff.max()) <= 4 / 255, float(diff.max()) * 255
    assert float((out.alpha - alpha).abs().max()) <= 4 / 255
    covered = alpha > 0.5
    rel = ((out.depth - depth).abs() / depth.clamp_min(1e-6))[covered]
    assert float(rel.mean()) < 1e-3
    assert float((out.top_id == top)[alpha > 0.05].float().mean()) > 0.98


@pytest.mark.shared_data
def test_sh_dir_transform_and_covars_are_exact(scenes_dir):
    """Rotating the scene (means, covariances, camera) with sh_dir_transform = R^T gives the same image."""
    cloud = _subset(_load(scenes_dir, "extra/playbot_lod2.ply"), 1500, 1500, seed=3)
    cam = _test_camera(cloud, 200, 15, 48)
    ref = _render_cloud(cloud, cam)
    ang = 0.7
    R = np.array([[math.cos(ang), -math.sin(ang), 0], [math.sin(ang), math.cos(ang), 0], [0, 0, 1]]) @ \
        np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    cov = quat_scale_to_covar(torch.as_tensor(cloud.quats), torch.as_tensor(cloud.scales)).double().numpy()
    cov_rot = R @ cov @ R.T
    vm = cam.viewmat.copy()
    vm[:3, :3] = cam.viewmat[:3, :3] @ R.T
    cam_rot = Camera(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height, vm)
    out = render(cloud.means @ R.T, None, None, cloud.opacities, cloud.sh, cam_rot, covars=cov_rot,
                 sh_dir_transform=R.T)
    assert float(ref.alpha.mean()) > 0.05
    assert float((out.rgb - ref.rgb).abs().max()) < 2e-3
    # Without the transform the view-dependent colour is wrong (degree-2 SH matters in this capture).
    wrong = render(cloud.means @ R.T, None, None, cloud.opacities, cloud.sh, cam_rot, covars=cov_rot)
    assert float((wrong.rgb - ref.rgb).abs().max()) > 1e-2


# --- projection and SH vs gsplat ------------------------------------------------------------------------------

@pytest.mark.shared_data
@pytest.mark.parametrize("name", SCENES[:2])
def test_projection_matches_gsplat(scenes_dir, name):
    full = _load(scenes_dir, name)
    cloud = full.subset(np.random.default_rng(1).choice(full.n, 20000, replace=False))
    cam = _test_camera(full, 120, 30, 256)
    t = lambda a: torch.as_tensor(a)  # noqa: E731
    means, quats, scales, opac = t(cloud.means), t(cloud.quats), t(cloud.scales), t(cloud.opacities)
    p = project(means, opac, torch.as_tensor(cam.viewmat).float(), torch.as_tensor(cam.K).float(), 256, 256,
                quats=quats, scales=scales)
    radii, m2d, depths, conics = gsplat_project(means, quats / quats.norm(dim=-1, keepdim=True), scales, cam)
    i = p.index
    assert i.numel() > 0.5 * cloud.n
    torch.testing.assert_close(p.means2d, m2d[i], rtol=1e-5, atol=1e-3)
    torch.testing.assert_close(p.depth, depths[i], rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(p.conic, conics[i], rtol=2e-3, atol=1e-4)
    # Everything we bin lies inside gsplat's (looser, 3.33-sigma) screen footprint.
    bins = bin_gaussians(p.means2d, p.cov2d, p.conic, p.q_max, p.depth, 256, 256)
    binned = i[torch.unique(bins.pair_gauss)]
    assert bool((radii[binned] > 0).all(-1).all())
    assert binned.numel() > 0.3 * cloud.n


@pytest.mark.shared_data
def test_projection_from_kept_world_covariances_is_the_same(scenes_dir):
    """``cov6`` (world covariances a caller keeps across cameras) projects like quats + scales."""
    from pvfx_mcp.renderer.projection import covariance6

    full = _load(scenes_dir, "plant.ply")
    t = lambda a: torch.as_tensor(a)  # noqa: E731
    means, quats, scales, opac = t(full.means), t(full.quats), t(full.scales), t(full.opacities)
    for az, el in ((30, 20), (200, -10)):
        cam = _test_camera(full, az, el, 128)
        vm, K = torch.as_tensor(cam.viewmat).float(), torch.as_tensor(cam.K).float()
        a = project(means, opac, vm, K, 128, 128, quats=quats, scales=scales)
        b = project(means, opac, vm, K, 128, 128, quats=quats, scales=scales, cov6=covariance6(quats, scales))
        assert torch.equal(a.index, b.index) and a.index.numel() > 0.5 * full.n
        torch.testing.assert_close(b.cov2d, a.cov2d, rtol=1e-4, atol=1e-5)
        torch.testing.assert_close(b.conic, a.conic, rtol=2e-3, atol=1e-4)


def test_tile_edge_follows_the_splat_size():
    """Sub-tile splats (a large scene at preview size) get 4-px tiles, big ones 8-px tiles."""
    q_max = torch.full((1000,), 2.0 * math.log(255.0))
    px = lambda edge: torch.full((1000, 3), (edge / 2) ** 2 / float(q_max[0])) * torch.tensor([1.0, 0.0, 1.0])  # noqa: E731
    assert choose_tile(px(3.0), q_max) == 4
    assert choose_tile(px(16.0), q_max) == 8
    assert choose_tile(torch.zeros(0, 3), torch.zeros(0)) in TILES


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_sh_matches_gsplat(degree):
    g = torch.Generator().manual_seed(degree)
    n = 500
    means = torch.randn(n, 3, generator=g)
    sh = torch.randn(n, (degree + 1) ** 2, 3, generator=g) * 0.5
    cam = look_at((4.0, 1.0, 2.0), (0, 0, 0))
    dirs = torch.nn.functional.normalize(means - torch.as_tensor(cam.position, dtype=torch.float32), dim=-1)
    torch.testing.assert_close(sh_to_rgb(sh, dirs), gsplat_colors(means, sh, cam), rtol=1e-5, atol=1e-5)


@pytest.mark.shared_data
def test_sh_on_real_degree2_capture(scenes_dir):
    full = _load(scenes_dir, "extra/playbot_lod2.ply")
    cloud = full.subset(np.arange(0, full.n, 5))
    cam = _test_camera(full, 60, 10, 64)
    means, sh = torch.as_tensor(cloud.means), torch.as_tensor(cloud.sh)
    dirs = torch.nn.functional.normalize(means - torch.as_tensor(cam.position, dtype=torch.float32), dim=-1)
    torch.testing.assert_close(sh_to_rgb(sh, dirs), gsplat_colors(means, sh, cam), rtol=1e-5, atol=1e-5)


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("PVFX_TEST_COMPILE") != "1",
                    reason="torch.compile's first call takes ~15-40 s here; set PVFX_TEST_COMPILE=1 to run")
def test_compiled_matches_eager():
    rng = np.random.default_rng(5)
    n = 3000
    means = rng.uniform(-1, 1, (n, 3))
    quats = rng.normal(size=(n, 4))
    scales = np.exp(rng.normal(np.log(0.04), 0.5, (n, 3)))
    opac = rng.uniform(0.05, 1, n)
    sh = rng.normal(0, 0.5, (n, 4, 3))
    cam = orbit_camera((0, 0, 0), 30, 20, 3.5, width=64, height=64)
    eager = render(means, quats, scales, opac, sh, cam, compile=False)
    compiled = render(means, quats, scales, opac, sh, cam, compile=True)
    assert float((compiled.rgb - eager.rgb).abs().max()) < 1e-4
    assert float((compiled.top_id == eager.top_id).float().mean()) > 0.999


def test_read_only_numpy_inputs_render_without_warning():
    rng = np.random.default_rng(2)
    n = 200
    arrays = [rng.uniform(-1, 1, (n, 3)), rng.normal(size=(n, 4)), np.exp(rng.normal(np.log(0.05), 0.3, (n, 3))),
              rng.uniform(0.1, 1, n), rng.normal(0, 0.5, (n, 4, 3))]
    arrays = [a.astype(np.float32) for a in arrays]
    cam = orbit_camera((0, 0, 0), 30, 20, 3.5, width=32, height=32)
    ref = render(*arrays, cam)
    views = []
    for a in arrays:
        v = a.view()
        v.flags.writeable = False
        views.append(v)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = render(*views, cam)
    assert float(ref.alpha.max()) > 0.5
    assert torch.equal(out.rgb, ref.rgb)


@pytest.mark.shared_data
@pytest.mark.parametrize("tile", TILES)
def test_contributions_add_up_to_the_image_alpha(scenes_dir, tile, monkeypatch):
    """What each Gaussian adds (its weight summed over the pixels) sums to the image's coverage, and the
    static pass of layered rendering records the same figures as a plain render."""
    from pvfx_mcp.renderer.layers import static_pass
    from pvfx_mcp.renderer.splats import gaussian_inputs

    monkeypatch.setattr(binning, "choose_tile", lambda *a, **k: tile)
    cloud = _subset(_load(scenes_dir, "extra/playbot_lod2.ply"))
    cam = _test_camera(cloud, 30, 20, 64)
    got = torch.zeros(cloud.n)
    out = _render_cloud(cloud, cam, contribution=got)
    total = float(out.alpha.sum())
    assert total > 100 and float(got.min()) >= 0.0
    assert abs(float(got.sum()) - total) <= 1e-4 * total, (float(got.sum()), total)
    assert float((got > 1e-3).float().mean()) < 0.9  # some are hidden behind the clump: they add ~nothing
    again = torch.zeros(cloud.n)
    g = gaussian_inputs(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh)
    static_pass(g, cam, need_top=False, contribution=again)
    assert torch.allclose(again, got, rtol=1e-4, atol=1e-6)

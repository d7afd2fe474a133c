"""Cached static passes with moving Gaussians merged in equal the full render (real captures).

Not always bit for bit: a tile's log-alpha is one batched matrix product, whose rounding can depend
on how many tiles share the batch, and a last-bit difference may flip a pair across the 1/255 or
T < 1e-4 thresholds. So: identical but for a handful of pixels, by less than 1e-2.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pvfx_mcp.animation.apply import frame_cloud, recolour_sh
from pvfx_mcp.renderer import render
from pvfx_mcp.view import Layer, SceneView, robust_bounds, sh_transform, view_camera
from pvfx_mcp.view.layer import mapped_covariances

from .conftest import psnr

pytestmark = pytest.mark.shared_data


def _camera(scene, view="front-left", size=160):
    lo, hi = robust_bounds(scene.cloud.means)
    return view_camera(view, lo, hi, size)


def _full(scene, cloud, cam, background=(1.0, 1.0, 1.0)):
    return render(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh, cam, background=background,
                  sh_dir_transform=sh_transform(scene))


def _top_part(scene, frac=0.25):
    z = scene.cloud.means[:, 2]
    return np.flatnonzero(z > np.quantile(z, 1 - frac))


def same_image(a, b) -> None:
    d = (a.rgb - b.rgb).abs().amax(-1)
    assert float(d.max()) < 1e-2, float(d.max())
    assert float((d > 1e-6).float().mean()) < 2e-3
    assert psnr(a.rgb.numpy(), b.rgb.numpy()) > 70.0


@pytest.mark.parametrize("name", ["plant", "playbot"])
def test_translated_selection_is_the_full_render(request, name):
    scene = request.getfixturevalue(name)
    cloud, ids = scene.cloud, _top_part(scene)
    cam = _camera(scene)
    sv = SceneView(cloud, sh_transform(scene))
    moved = cloud.copy()
    moved.means[ids] += np.array([0.03, -0.02, 0.05], np.float32)
    layer = Layer(ids, moved.means[ids], cloud.opacities[ids], cloud.sh[ids], cloud.quats[ids], cloud.scales[ids])
    for _ in range(2):  # the second frame reuses the cached static pass
        out = sv.render(cam, [layer], need_top=True)
        ref = _full(scene, moved, cam)
        same_image(out, ref)
        assert float((out.alpha - ref.alpha).abs().max()) < 1e-2
        assert float((out.top_id == ref.top_id).float().mean()) > 0.999
    assert len(sv._cache) == 1
    # the moving part changed pixels, and not only its own (it now covers static ones)
    still = sv.render(cam)
    assert float((still.rgb - out.rgb).abs().amax(-1).gt(0.05).float().mean()) > 0.01


def test_rotated_and_recoloured_selection_matches_the_export_frame(playbot):
    """Covariances through J and the recolour rule as render inputs give the image of the frame cloud
    that exports write (quats/scales from the eigen-decomposition, SH blocks rebuilt)."""
    scene, cloud = playbot, playbot.cloud
    ids = _top_part(scene, 0.4)
    cam = _camera(scene, "front", 192)
    R = Rotation.from_euler("z", 35, degrees=True).as_matrix()
    ctr = cloud.means[ids].mean(0)
    centers = ((cloud.means[ids] - ctr) @ R.T + ctr).astype(np.float32)
    gold = np.broadcast_to(np.array([1.0, 0.78, 0.2], np.float32), (len(ids), 3))
    rest_rgb = cloud.base_rgb()[ids]
    new_rgb = (0.5 * rest_rgb + 0.5 * gold).astype(np.float32)
    export = frame_cloud(cloud, ids, {"centers": centers, "colors": new_rgb}, R, rest_rgb=rest_rgb)
    from pvfx_mcp.animation.apply import dc_colours, render_colours

    base, gain = render_colours(dc_colours(cloud.sh[ids]), rest_rgb, new_rgb)
    layer = Layer(ids, centers, cloud.opacities[ids], cloud.sh[ids], base_rgb=base, band_gain=gain,
                  covars=mapped_covariances(cloud.quats[ids], cloud.scales[ids], R))
    out = SceneView(cloud, sh_transform(scene)).render(cam, [layer])
    ref = _full(scene, export, cam)
    assert float(ref.alpha.mean()) > 0.1
    assert psnr(out.rgb.numpy(), ref.rgb.numpy()) > 60.0
    # and the recolouring is visible: against the un-recoloured frame the image differs
    plain = frame_cloud(cloud, ids, {"centers": centers}, R)
    assert psnr(_full(scene, plain, cam).rgb.numpy(), ref.rgb.numpy()) < 40.0
    assert np.allclose(recolour_sh(cloud.sh[ids], rest_rgb, new_rgb)[:, 1:], export.sh[ids, 1:])


def test_everything_moving_and_added_gaussians(plant):
    cloud = plant.cloud
    cam = _camera(plant, "left", 128)
    sv = SceneView(cloud, sh_transform(plant))
    every = np.arange(cloud.n)
    shifted = cloud.means + np.float32(0.02)
    out = sv.render(cam, [Layer(every, shifted, cloud.opacities, cloud.sh, cloud.quats, cloud.scales)])
    moved = cloud.copy()
    moved.means[:] = shifted
    same_image(out, _full(plant, moved, cam))
    # added Gaussians (ids past the scene) are drawn over the whole, untouched scene
    extra_ids = np.arange(cloud.n, cloud.n + 500)
    pick = np.arange(0, cloud.n, cloud.n // 500)[:500]
    added = Layer(extra_ids, cloud.means[pick] + np.float32(0.1), cloud.opacities[pick], cloud.sh[pick],
                  cloud.quats[pick], cloud.scales[pick], replaces=False)
    out = sv.render(cam, [added], need_top=True)
    both = cloud.subset(np.concatenate([every, pick]))
    both.means[cloud.n:] += np.float32(0.1)
    ref = _full(plant, both, cam)
    same_image(out, ref)
    tops = out.top_id.numpy()
    assert (tops >= cloud.n).any() and (tops < cloud.n + 500).all()
    assert float((out.top_id == ref.top_id).float().mean()) > 0.999


def test_rigidly_moved_layer_is_its_rest_pose_through_a_moved_camera(playbot):
    """A layer placed by a pose (rotation + translation) renders as the moved Gaussians do, SH
    included: view directions are turned back into the world's frame."""
    scene, cloud = playbot, playbot.cloud
    ids = _top_part(scene, 0.5)
    cam = _camera(scene, "front-right", 160)
    R = Rotation.from_euler("zyx", [40, 15, -10], degrees=True).as_matrix()
    t = np.array([0.05, -0.1, 0.02])
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = R, t
    layer = Layer(ids, cloud.means[ids], cloud.opacities[ids], cloud.sh[ids], cloud.quats[ids], cloud.scales[ids],
                  pose=pose)
    out = SceneView(cloud, sh_transform(scene)).render(cam, [layer])
    centers = (cloud.means[ids].astype(np.float64) @ R.T + t).astype(np.float32)
    ref = _full(scene, frame_cloud(cloud, ids, {"centers": centers}, R), cam)
    assert float(ref.alpha.mean()) > 0.05
    assert psnr(out.rgb.numpy(), ref.rgb.numpy()) > 55.0
    with pytest.raises(ValueError, match="rigid"):
        bad = pose.copy()
        bad[:3, :3] *= 1.5
        SceneView(cloud, sh_transform(scene)).render(cam, [Layer(ids, cloud.means[ids], cloud.opacities[ids],
                                                                 cloud.sh[ids], cloud.quats[ids],
                                                                 cloud.scales[ids], pose=bad)])


def test_threads_needing_one_static_pass_make_it_once(plant, monkeypatch):
    """Two hypotheses' first cells in one view ask for the same pass at once: one thread makes it, the
    other waits for it (making it twice cost plant's one-part sheet a second)."""
    import threading
    import time

    from pvfx_mcp.view import canvas

    made = []
    real = canvas.static_pass

    def slow_pass(*a, **k):
        made.append(1)
        time.sleep(0.3)  # long enough for the second thread to arrive while it is being made
        return real(*a, **k)

    monkeypatch.setattr(canvas, "static_pass", slow_pass)
    sv = SceneView(plant.cloud, sh_transform(plant))
    cam = _camera(plant, size=96)
    hidden = np.arange(0, plant.cloud.n, 7)
    got = []
    threads = [threading.Thread(target=lambda: got.append(sv.static_pass(cam, hidden))) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(made) == 1 and len(got) == 3 and all(p is got[0] for p in got)
    sv.static_pass(view_camera("left", *robust_bounds(plant.cloud.means), 96), hidden)
    assert len(made) == 2  # another camera is another pass

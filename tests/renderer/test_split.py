"""A render projected once in slices and composited in bands (``renderer.split``) against the plain render."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from pvfx_mcp.renderer import orbit_camera, render
from pvfx_mcp.renderer.split import Source, render_split
from pvfx_mcp.renderer.splats import gaussian_inputs


def _in_order(fn, items):  # the caller's parallel map, run in order here
    return [fn(i) for i in items]


def _camera(cloud, size=128):
    lo, hi = cloud.bbox()
    return orbit_camera((lo + hi) / 2, 30.0, 20.0, 1.6 * float(np.linalg.norm(hi - lo)) / 2 / math.sin(math.radians(20)),
                        up=(0, -1, 0), width=size, height=size, fov_deg=40)


@pytest.mark.shared_data
def test_slices_and_bands_give_the_whole_render_of_a_real_capture(scenes_dir, monkeypatch):
    from pvfx_mcp.renderer import split
    from pvfx_mcp.scene import load_ply

    monkeypatch.setattr(split, "MIN_SLICE", 10_000)
    cloud = load_ply(scenes_dir / "plant.ply")
    cam = _camera(cloud)
    g = gaussian_inputs(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh)
    rows = [(0, 40), (40, 96), (96, 128)]
    calls = []

    def counted(fn, items):
        calls.append(len(items))
        return _in_order(fn, items)

    out, drawn = render_split([Source(g, cam)], cam, rows, counted, background=(1.0, 1.0, 1.0), need_top=True,
                              weights=True)
    assert calls == [3, 3, 3]  # three slices, three bands gathered, three composited
    px = torch.zeros(cloud.n)
    ref = render(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh, cam, background=(1.0, 1.0, 1.0),
                 need_top=True, contribution=px)
    d = (out.rgb - ref.rgb).abs().amax(-1)
    assert float(d.max()) < 1e-2 and float((d > 1e-4).float().mean()) < 2e-3, float(d.max())
    assert float((out.top_id == ref.top_id).float().mean()) > 0.999
    assert float((out.alpha - ref.alpha).abs().max()) < 1e-2
    # what each Gaussian added, summed over the bands it reached: the whole render's figure
    got = torch.zeros(cloud.n)
    for part in drawn:
        got.index_add_(0, part.ids, part.weight)
    assert float(px.sum()) > 100.0
    np.testing.assert_allclose(got.numpy(), px.numpy(), rtol=1e-3, atol=1e-6)


def test_a_band_no_splat_reaches_is_the_background():
    """Three Gaussians in the top rows: the lower band draws nothing and is exactly the background."""
    means = np.array([[0.0, -0.3, 2.0], [0.1, -0.32, 2.1], [-0.1, -0.28, 1.9]], np.float32)
    quats = np.tile(np.array([1.0, 0, 0, 0], np.float32), (3, 1))
    scales = np.full((3, 3), 0.01, np.float32)
    opac = np.full(3, 0.9, np.float32)
    sh = np.full((3, 1, 3), 0.5, np.float32)
    from pvfx_mcp.renderer import Camera

    cam = Camera(100.0, 100.0, 32.0, 32.0, 64, 64, np.eye(4))
    g = gaussian_inputs(means, quats, scales, opac, sh)
    out, drawn = render_split([Source(g, cam, ids=torch.tensor([7, 8, 9]))], cam, [(0, 32), (32, 64)], _in_order,
                              background=(0.2, 0.4, 0.6), need_top=True, weights=True)
    ref = render(means, quats, scales, opac, sh, cam, background=(0.2, 0.4, 0.6), need_top=True)
    assert torch.equal(out.rgb[32:], ref.rgb[32:])
    assert torch.allclose(out.rgb[32:], torch.tensor([0.2, 0.4, 0.6]))
    assert float((out.rgb - ref.rgb).abs().max()) < 1e-5
    assert set(out.top_id[out.top_id >= 0].tolist()) == {7, 8, 9}  # the sources' own ids
    assert drawn[1].ids.numel() == 0 and drawn[0].ids.numel() == 3

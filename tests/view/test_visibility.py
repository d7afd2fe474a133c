"""What each Gaussian was seen to add: recorded by full renders, read back in any camera's pixels."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pvfx_mcp.view import visibility
from pvfx_mcp.view.canvas import SceneView
from pvfx_mcp.view.framing import robust_bounds, view_camera

pytestmark = pytest.mark.shared_data


def test_figures_follow_the_camera_and_only_large_scenes_record(playbot, monkeypatch):
    cloud = playbot.cloud
    assert SceneView(cloud).seen is None  # below visibility.MIN_GAUSSIANS: nothing is recorded
    monkeypatch.setattr(visibility, "MIN_GAUSSIANS", 0)
    lo, hi = robust_bounds(cloud.means)
    small, large = (view_camera("front", lo, hi, s) for s in (128, 256))
    a, b = SceneView(cloud), SceneView(cloud)
    a.image(small)
    b.image(large)
    assert a.seen.renders == 1
    # recorded at 128 px, read at 256 px: four times the pixels; close to what a 256 px render records
    from_small = a.seen.pixels(cloud.means, [large])
    from_large = b.seen.pixels(cloud.means, [large])
    seen = from_large > 0.05
    ratio = np.median(from_small[seen] / from_large[seen])
    assert 0.8 < ratio < 1.25, ratio
    assert np.abs(a.seen.pixels(cloud.means, [small]) * 4 - from_small).max() <= 1e-3 * from_small.max()
    # the largest figure over renders is kept; a static pass of the scene records like a plain render
    a.static_pass(large, np.zeros(0, np.int64))
    assert a.seen.renders == 2
    assert torch.allclose(a.seen.world, torch.maximum(torch.as_tensor(a.seen.world), b.seen.world))
    # simplified copies drawn by level of detail record nothing
    assert SceneView(cloud, record_seen=False).seen is None

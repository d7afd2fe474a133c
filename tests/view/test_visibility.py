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


def test_a_moved_frame_records_what_it_uncovers_where_it_was_drawn(playbot, monkeypatch):
    monkeypatch.setattr(visibility, "MIN_GAUSSIANS", 0)
    from pvfx_mcp.view.layer import cloud_layer

    cloud = playbot.cloud
    lo, hi = robust_bounds(cloud.means)
    cam = view_camera("front", lo, hi, 160)
    still, moved = SceneView(cloud), SceneView(cloud)
    still.image(cam)
    # the whole capture as a moving layer at rest, posed by the identity: the same figures as a plain render
    layer = cloud_layer(cloud, replaces=True)
    layer.pose = np.eye(4)
    moved.render(cam, [layer], record_moved=True)
    assert moved.seen.renders == 1
    assert torch.allclose(moved.seen.world, still.seen.world, rtol=1e-3, atol=1e-9)
    # turned half-way round, it shows its other side: what the still front view never saw is recorded
    turn = np.eye(4)
    c = (lo + hi) / 2
    turn[:3, :3] = [[-1, 0, 0], [0, -1, 0], [0, 0, 1]]  # 180 degrees about the vertical through its centre
    turn[:3, 3] = c - turn[:3, :3] @ c
    layer.pose = turn
    moved.render(cam, [layer], record_moved=True)
    back = (moved.seen.world > 10 * still.seen.world.clamp_min(1e-12)) & (moved.seen.world > 0)
    assert int(back.sum()) > 0.05 * cloud.n, int(back.sum())
    # a render that does not ask records nothing of its layers
    before = moved.seen.renders
    moved.render(cam, [layer])
    assert moved.seen.renders == before

"""Renders side by side: results in order, the same images as one after another, failures and
cancellation, and the memory bound on how many run at once."""

import threading
import time

import numpy as np
import pytest

from pvfx_mcp.errors import RenderCancelled
from pvfx_mcp.view import parallel
from pvfx_mcp.view.parallel import render_each, side_by_side


@pytest.mark.shared_data
def test_results_come_back_in_order_and_match_a_serial_render(plant, monkeypatch):
    monkeypatch.setenv("PVFX_RENDER_THREADS", "2")
    from pvfx_mcp.view.canvas import SceneView
    from pvfx_mcp.view.framing import robust_bounds, view_camera

    cloud = plant.cloud
    lo, hi = robust_bounds(cloud.means)
    cams = [view_camera(v, lo, hi, 64) for v in ("front", "left", "top", "back")]
    sv = SceneView(cloud)
    serial = [sv.image(c) for c in cams]
    seen = []
    together = render_each(sv.image, cams, done=seen.append)
    for a, b in zip(serial, together):
        np.testing.assert_array_equal(a, b)
    assert seen == [1, 2, 3, 4]


def test_a_failure_is_raised_and_a_stop_stops_the_rest(monkeypatch):
    monkeypatch.setenv("PVFX_RENDER_THREADS", "2")

    def fn(i):
        if i == 3:
            raise ValueError("bad cell 3")
        time.sleep(0.01)
        return i

    assert render_each(lambda i: i * i, range(6)) == [0, 1, 4, 9, 16, 25]
    with pytest.raises(ValueError, match="bad cell 3"):
        render_each(fn, range(8))
    started = []
    lock = threading.Lock()

    def count(i):
        with lock:
            started.append(i)
        time.sleep(0.05)
        return i

    checks = iter(range(100))
    with pytest.raises(RenderCancelled, match="cancelled after [0-3] of 20 cells"):
        render_each(count, range(20), should_stop=lambda: next(checks) >= 3, what="cells")
    assert len(started) <= 3  # nothing starts once a check has said stop


def test_large_renders_run_one_at_a_time(monkeypatch):
    monkeypatch.setenv("PVFX_RENDER_THREADS", "4")
    assert side_by_side(None) == 4 and side_by_side(100_000) == 4
    assert side_by_side(3_000_000) == 1  # a 3M render's temporaries alone are most of the budget
    running, peak = [0], [0]
    lock = threading.Lock()

    def fn(i):
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        time.sleep(0.02)
        with lock:
            running[0] -= 1
        return i

    monkeypatch.setenv("PVFX_RENDER_MEMORY_GB", str(2 * 1000 * parallel.BYTES_PER_GAUSSIAN / (1 << 30)))
    assert render_each(fn, range(8), gaussians=1000) == list(range(8)) and peak[0] <= 2
    for bad in ("lots", "-1", "nan", "0"):  # ignored, as the other PVFX_ sizes are: the default holds
        monkeypatch.setenv("PVFX_RENDER_MEMORY_GB", bad)
        assert parallel.render_memory_bytes() == int(parallel.RENDER_MEMORY_GB * (1 << 30))

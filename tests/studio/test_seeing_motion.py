"""Seeing motion: default render times where the motion is, diagnostics that report it, the difference overlay.

A one-phase sway of period 2 s crosses rest at every whole second: the old
defaults (phase bounds topped up evenly: 0, 1, 2, 3, 4 s) rendered it at rest
in every cell and the summary said "moved mean 0.000".
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from pvfx_mcp.animation.key_times import interior_times, merged

SWAY = """\
def centers(t, xyz, ctx):
    a = 0.35 * np.sin(np.pi * t)
    h = xyz[:, 2] - ctx.bbox_min[2]
    out = xyz.copy()
    out[:, 0] = ctx.center[0] + (xyz[:, 0] - ctx.center[0]) * np.cos(a) + h * np.sin(a)
    out[:, 2] = ctx.bbox_min[2] + h * np.cos(a) - (xyz[:, 0] - ctx.center[0]) * np.sin(a)
    return out
"""
ONE_PHASE = [{"start": 0.0, "end": 4.0, "title": "sway", "centers": "sway back and forth, period 2 s"}]


def _sway(studio):
    scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    sel = studio.select(scene, label="plant", preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene, "the plant sways", duration=4.0, phases=ONE_PHASE,
                                 selection_id=sel)["animation_id"]
    return scene, anim, studio.set_field(anim, SWAY)


def _decode(img):
    return np.asarray(Image.open(io.BytesIO(img.data)).convert("RGB"))


def test_one_phase_sway_is_rendered_and_reported_where_it_moves(studio):
    scene, anim, out = _sway(studio)
    d = studio.diagnose(anim)["diagnostics"]
    c = d["overall"]["centers"]
    assert c["moved_from_rest_mean_end"] < 1e-3  # it ends at rest ...
    assert c["moved_from_rest_mean_peak"] > 0.02  # ... but moves in between, and the summary says so
    assert abs(((c["moved_from_rest_peak_time"] + 0.5) % 1.0) - 0.5) > 0.25  # near an extreme, not a crossing
    assert "peak mean" in out["summary"] and "key times" in out["summary"]
    # the key times are the extremes of the sway (sin(pi t) = +-1 at 0.5, 1.5, ...), never only the crossings
    info, images = studio.render_snapshots(anim, size=160)
    times = info["times"]
    assert times[0] == 0.0 and len(times) == 5
    swing = [abs(np.sin(np.pi * t)) for t in times[1:]]
    assert min(swing) > 0.3 and sorted(swing)[-2] > 0.95, times  # no zero crossing; both extremes
    # both directions of the sway are shown
    assert {np.sign(np.sin(np.pi * t)) for t in times[1:]} == {-1.0, 1.0}, times
    # refine renders at the same key times (not whole seconds)
    r, _ = studio.refine(anim, views=["front"], size=128)
    assert r["frames"]["times"] == times


SWAY_TO_ORANGE = SWAY + """
def colors(t, rgb, ctx):
    k = t / ctx.duration
    return rgb * (1.0 - k) + np.array([1.0, 0.5, 0.1]) * k
"""


def test_the_default_times_show_the_end_where_it_differs_from_the_start(studio):
    """A sway back to rest ends where it began: its end is not one of the key times (above). Glowing orange
    "by the end" ends unlike any time before it, so the default sheet shows t = duration."""
    scene, anim, _ = _sway(studio)
    studio.set_field(anim, SWAY_TO_ORANGE)
    info, _ = studio.render_snapshots(anim, size=96)
    assert info["times"][0] == 0.0 and 4.0 in info["times"] and len(info["times"]) == 5, info["times"]
    assert {np.sign(np.sin(np.pi * t)) for t in info["times"] if 0 < t < 4} == {-1.0, 1.0}, info["times"]


def test_difference_overlay_marks_only_what_moved(studio):
    scene, anim, _ = _sway(studio)
    plain, [img] = studio.render_snapshots(anim, times=[0.0, 0.5], size=160)
    info, [diff] = studio.render_snapshots(anim, times=[0.0, 0.5], size=160, overlay="difference")
    assert info["overlay"].startswith("magenta")
    a, b = _decode(img), _decode(diff)
    assert a.shape[1] == b.shape[1]  # the same cells side by side (the overlay's longer captions may wrap)
    magenta = (b[..., 0] > 180) & (b[..., 1] < 120) & (b[..., 2] > 150)
    half = a.shape[1] // 2  # two cells side by side: t = 0 (rest, nothing tinted) and t = 0.5 (swung)
    assert magenta[:, half:].sum() > 100
    assert magenta[:, :half].sum() < 0.05 * magenta[:, half:].sum()
    onion, _ = studio.render_snapshots(anim, times=[0.0, 0.5, 1.5], size=128, overlay="onion")
    assert onion["cells"] == 4 and "ghosted" in onion["layout"]


def test_times_without_diagnostics_lie_inside_phases():
    class P:
        def __init__(self, a, b):
            self.start, self.end = a, b

    ts = interior_times(4.0, [P(0.0, 4.0)], 5)
    assert ts[0] == 0.0 and len(ts) == 5 and 2.0 in ts
    assert any(0.0 < t < 4.0 for t in ts[1:])
    ts = interior_times(3.0, [P(0.0, 2.0), P(2.0, 3.0)], 3)
    assert sorted(ts) == [0.0, 1.0, 2.5]
    assert merged([[0.0, 0.5, 1.5], [0.0, 2.0]], 4) == [0.0, 0.5, 1.5, 2.0]

"""Particles and contact on real scenes, through the Studio (the core the MCP tools call).

The issue's measured checks: the powder keg's (the mug's) debris lands on the table top or the floor
(no centre below the support under it at any sampled time, >= 90% at rest by the end, its mean height
shows a bounce), the smoke from the mug rises (mean height up >= 2x the mug's height) and thins (alive
opacity down >= 50% from its peak); the same on a real capture (the tarot box on its mat). The
programs are the worked examples served to models (prompts/particles.md).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from pvfx_mcp.animation.contact import contact_report
from pvfx_mcp.executor import compile_field
from pvfx_mcp.layout.support_map import support_map_of

EXAMPLES = Path(__file__).resolve().parents[2] / "prompts" / "particles.md"
PHASES = [{"title": "still", "start": 0.0, "end": 1.0}, {"title": "explode", "start": 1.0, "end": 4.0}]
TIMES = np.round(np.linspace(0.0, 4.0, 81), 4).tolist()


def example(name: str) -> str:
    md = EXAMPLES.read_text()
    m = re.search(rf"^## {name}:.*?```python\n(.*?)```", md, re.S | re.M)
    assert m, name
    return m.group(1)


def keg(studio, scene_id: str, select: dict):
    sel = studio.select(scene_id, preview=False, **select)[0]["selection_id"]
    anim = studio.propose_phases(scene_id, "the powder keg explodes", phases=PHASES, selection_id=sel,
                                 duration=4.0)["animation_id"]
    debris = studio.set_field(anim, example("powder_keg_debris"))
    studio.propose_phases(None, "smoke", animation_id=anim, track="smoke", track_kind="emitter", selection_id=sel)
    smoke = studio.set_field(anim, example("powder_keg_smoke"), track="smoke")
    return sel, anim, debris, smoke


def debris_checks(studio, scene_id: str, sel: str):
    """Measured on the debris program's own centres (the real executor, the scene's support maps)."""
    mask = studio.resolve_selection(scene_id, sel)
    cloud = studio.scene(scene_id).cloud
    xyz = cloud.means[mask]
    code = example("powder_keg_debris")
    program = compile_field(code)
    with studio.field_scope(scene_id, "local", None, code=code):
        frames = studio.executor.evaluate(program, xyz, cloud.base_rgb()[mask], cloud.opacities[mask], TIMES, 4.0, 7,
                                          functions=["centers"])
    centers = np.stack([f["centers"] for f in frames])
    smap = support_map_of(studio.scene_layout(scene_id))
    scale = float(np.max(xyz.max(axis=0) - xyz.min(axis=0)))
    report = contact_report(TIMES, centers, xyz, smap, 0.01 * scale)
    assert report["checked"] and report["below_count_max"] == 0, report  # never below a support
    step = np.linalg.norm(centers[-1] - centers[-2], axis=1)
    at_rest = float((step <= 1e-4 * scale).mean())
    assert at_rest >= 0.9, at_rest
    end = centers[-1].astype(np.float64)
    on = np.abs(end[:, 2] - smap.height_under(end, end[:, 2] + 0.01 * scale)) <= 0.02 * scale
    assert on.mean() >= 0.9, on.mean()  # they end on a support surface, not in mid-air
    mean_z = centers[:, :, 2].mean(axis=1)
    after = np.asarray(TIMES) > 1.0
    z = mean_z[after]
    lows = [i for i in range(1, len(z) - 1) if z[i] < z[i - 1] and z[i] <= z[i + 1]]
    rises = [z[i + 1:].max() - z[i] for i in lows]
    assert lows and max(rises) > 0.02 * scale, (z, lows)  # came down, went up again: a bounce
    return report, at_rest


def smoke_checks(smoke: dict, source_height: float):
    p = smoke["particles"]
    h = [x for x in p["mean_height"] if x is not None]
    assert h[-1] - h[0] >= 2.0 * source_height, (h[0], h[-1], source_height)
    op = [x for x in p["alive_opacity"] if x is not None]
    assert op[-1] <= 0.5 * max(op), op
    assert smoke["contact"]["checked"] and smoke["contact"]["below_share_max"] == 0.0


def test_powder_keg_lands_bounces_rests_and_smokes_on_the_builtin_scene(studio):
    scene_id = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    sel, anim, debris, smoke = keg(studio, scene_id, {"label": "mug"})
    assert "contact: nothing passes through a support" in debris["summary"], debris["summary"]
    report, at_rest = debris_checks(studio, scene_id, sel)
    assert "where" not in report  # nothing below a support, so nowhere to name
    mug = studio.scene(scene_id).cloud.means[studio.resolve_selection(scene_id, sel)]
    smoke_checks(smoke, float(mug[:, 2].max() - mug[:, 2].min()))
    # both ends: some debris on the table top (0.75), some on the floor (0)
    a = studio.animation(anim)
    frames = studio.timeline(a, a.hypothesis("A").current_version()).frames([0.0, 1.5, 4.0])
    n = studio.scene(scene_id).cloud.n
    assert frames[0].n == n and frames[1].n > n + 10_000 and n < frames[2].n < frames[1].n  # live particles only
    end = frames[2].means[:n][studio.resolve_selection(scene_id, sel)]
    assert (np.abs(end[:, 2] - 0.75) < 0.02).mean() > 0.2 and (end[:, 2] < 0.02).mean() > 0.05


def test_smoke_from_the_mug_rises_and_thins(studio):
    scene_id = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    sel = studio.select(scene_id, label="mug", preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene_id, "the mug steams", phases=PHASES, selection_id=sel,
                                 duration=4.0)["animation_id"]
    studio.propose_phases(None, "smoke", animation_id=anim, track="smoke", track_kind="emitter", selection_id=sel)
    smoke = studio.set_field(anim, example("smoke_mug"), track="smoke")
    mug = studio.scene(scene_id).cloud.means[studio.resolve_selection(scene_id, sel)]
    smoke_checks(smoke, float(mug[:, 2].max() - mug[:, 2].min()))


def test_a_sinking_object_is_reported_below_the_support(studio):
    scene_id = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    sel = studio.select(scene_id, label="mug", preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene_id, "sink", phases=[{"title": "sink", "start": 0, "end": 4}],
                                 constraints=[{"kind": "floor"}], selection_id=sel, duration=4.0)["animation_id"]
    out = studio.set_field(anim, "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] -= 0.1 * t\n"
                                 "    return out\n")
    (floor,) = out["checks"]["constraints"]
    assert not floor["passed"] and "below the support under them" in floor["message"]
    diag = studio.animation(anim).hypothesis("A").current_version().diagnostics
    assert diag["contact"]["where"]["support"] == "support 2"  # the table top, not the floor
    assert diag["contact"]["below_share_end"] > 0.9  # still inside the table at the end



def test_an_emitter_whose_particles_fall_through_the_table_says_why_it_is_not_ok(studio):
    """An emitter's verdict is its particles' contact: the checks say so, not a bare ``ok: false`` (a user
    test's sparks came back with ``ok: false`` and no constraint, flicker or reason beside it)."""
    scene_id = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    sel = studio.select(scene_id, label="mug", preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene_id, "sparks", phases=PHASES, selection_id=sel, duration=4.0)["animation_id"]
    studio.propose_phases(None, "sparks", animation_id=anim, track="sparks", track_kind="emitter", selection_id=sel)
    sinking = ("PARTICLES = 500\n"
               "def particle_centers(t, ctx):\n"
               "    src = ctx.xyz[ctx.pid % ctx.n]\n"
               "    return src - np.array([0.0, 0.0, 0.2]) * t\n"
               "def particle_colors(t, ctx):\n"
               "    return np.full((ctx.k, 3), 0.9)\n"
               "def particle_opacities(t, ctx):\n"
               "    return np.full(ctx.k, 0.8)\n")
    out = studio.set_field(anim, sinking, track="sparks")
    checks = out["checks"]
    assert checks["ok"] is False and checks["constraints"] == []
    assert checks["contact"]["passed"] is False
    assert "below the support under them" in checks["contact"]["message"], checks
    rising = sinking.replace("src - np.array", "src + np.array")
    ok = studio.set_field(anim, rising, track="sparks")["checks"]
    assert ok["ok"] is True and ok["contact"] == {"passed": True, "message": ok["contact"]["message"]}
    assert "nothing passes through a support" in ok["contact"]["message"]

@pytest.mark.shared_data
def test_powder_keg_on_a_real_capture(make_studio, scenes_dir, tmp_path):
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    path = scenes_dir / "academic_tarot_cards.ply"
    studio = Studio(Workspace(tmp_path / "ws_real"), policy=AllowedRoots.of([scenes_dir]))
    scene_id = studio.load_scene(str(path), up="-y", overview=False)[0]["scene_id"]
    sel, anim, debris, smoke = keg(studio, scene_id, {"candidate": 1})
    debris_checks(studio, scene_id, sel)
    box = studio.scene(scene_id).cloud.means[studio.resolve_selection(scene_id, sel)]
    try:
        smoke_checks(smoke, float(box[:, 2].max() - box[:, 2].min()))
    finally:
        studio.close()


def test_emitter_sources_without_a_selection():
    from pvfx_mcp.animation.track_kinds.emitter import source_points
    from pvfx_mcp.errors import InvalidArgument
    from pvfx_mcp.scene import load_default_scene

    cloud = load_default_scene().cloud
    xyz, rgb = source_points(cloud, None, {"box": [[0.0, 0.0, 1.0], [0.2, 0.1, 1.5]], "color": [1, 0, 0]}, "fx")
    assert xyz.shape == (512, 3) and (xyz.min(axis=0) >= [0.0, 0.0, 1.0]).all() and (xyz.max(axis=0) <= [0.2, 0.1, 1.5]).all()
    assert (rgb == [1.0, 0.0, 0.0]).all()
    again, _ = source_points(cloud, None, {"box": [[0.0, 0.0, 1.0], [0.2, 0.1, 1.5]]}, "fx")
    np.testing.assert_array_equal(xyz, again)  # the same source every call
    one, _ = source_points(cloud, None, {"point": [0.1, 0.2, 0.9]}, "fx")
    assert one.shape == (1, 3)
    with pytest.raises(InvalidArgument, match="no source"):
        source_points(cloud, None, {}, "fx")
    with pytest.raises(InvalidArgument, match=r"point must be \[x, y, z\]"):
        source_points(cloud, None, {"point": [1, 2]}, "fx")

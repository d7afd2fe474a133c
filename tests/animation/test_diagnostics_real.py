"""Diagnostics, constraints and flicker from real field programs run by the real executor on a real capture."""

from __future__ import annotations

import json

import numpy as np

from pvfx_mcp.animation.diagnostics import compute_diagnostics
from pvfx_mcp.animation.flicker import measure_flicker
from pvfx_mcp.animation.model import parse_plan
from pvfx_mcp.executor import compile_field


def four_second_plan(constraints=()):
    return parse_plan({
        "description": "test", "duration": 4.0,
        "phases": [{"start": 0, "end": 2, "title": "first"}, {"start": 2, "end": 4, "title": "second"}],
        "constraints": list(constraints),
    })


def program(corpus_dir, name):
    return compile_field((corpus_dir / "benign" / f"{name}.py").read_bytes())


def test_flicker_flags_per_frame_noise_not_smooth_motion(corpus_dir, plant, executor):
    sel = np.arange(0, plant.n, 10)
    part = plant.subset(sel)
    args = (part.means, part.base_rgb(), part.opacities, 4.0, 7)
    noisy = measure_flicker(program(corpus_dir, "b08_shake_seeded"), executor, *args)["centers"]
    assert noisy.flagged and noisy.score > 0.5 and len(noisy.times) >= 8
    for name in ("b07_spin_360", "b05_breathe", "b03_rainbow_loop", "b01_raise_then_fade", "b12_bounce_squash", "b02_lava_melt"):
        report = measure_flicker(program(corpus_dir, name), executor, *args)
        assert report and not any(r.flagged for r in report.values()), (name, report)
    # colours re-drawn per frame flicker too
    prog = compile_field(
        "def colors(t, rgb, ctx):\n"
        "    rng = seeded_rng(ctx.seed * 1000 + int(t * 24.0))\n"
        "    return clamp01(rgb + rng.normal(0.0, 0.1, size=(ctx.n, 3)))\n"
    )
    assert measure_flicker(prog, executor, *args)["colors"].flagged


def test_lava_respects_the_floor_and_a_sinking_field_does_not(corpus_dir, plant, executor):
    mask = np.ones(plant.n, bool)
    plan = four_second_plan([{"kind": "floor"}, {"kind": "stay_within", "axes": "xy", "margin": 0.5}])
    lava = compute_diagnostics(plant, mask, program(corpus_dir, "b02_lava_melt"), executor, plan, 7, flicker=False)
    assert [c.passed for c in lava.constraints] == [True, True]
    assert lava.n_selected == plant.n and lava.n_points == 20_000  # subsampled for the statistics
    rest_top = float(plant.means[:, 2].max())
    assert lava.phases[1]["centers"]["bbox_end_max"][2] < rest_top - 0.1  # it melted down
    assert lava.overall["colors"]["change_from_rest_max"] > 0.2

    sink = compile_field(
        "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] = out[:, 2] - 0.1 * t\n    return out\n"
    )
    d = compute_diagnostics(plant, mask, sink, executor, plan, 7)
    floor = d.constraints[0]
    assert not floor.passed and floor.first_time <= 0.2 and floor.worst_time == 4.0
    assert np.isclose(d.phases[0]["centers"]["centroid_speed_max"], 0.1, rtol=1e-3)
    assert np.isclose(d.overall["centers"]["moved_from_rest_max"], 0.4, rtol=1e-3)
    assert not d.flicker["centers"].flagged and not d.ok
    text = d.summary()
    assert "BELOW FLOOR" in text and "constraint floor" in text and "FAILED" in text
    json.dumps(d.to_dict())


def test_rainbow_is_stationary_and_returns_to_rest(corpus_dir, plant, executor):
    sel = np.arange(0, plant.n, 4)
    mask = np.zeros(plant.n, bool)
    mask[sel] = True
    plan = four_second_plan([{"kind": "stationary"}, {"kind": "return_to_rest", "attributes": ["colors"]}])
    d = compute_diagnostics(plant, mask, program(corpus_dir, "b03_rainbow_loop"), executor, plan, 7)
    assert all(c.passed for c in d.constraints), d.summary()
    assert d.changed == ("colors",)
    assert d.overall["colors"]["change_from_rest_max"] > 0.1
    # the raise-then-fade program is neither stationary nor visible at the end
    plan2 = four_second_plan([{"kind": "stationary"}, {"kind": "visible_at_end"}, {"kind": "hidden_at_end"}])
    d2 = compute_diagnostics(plant, mask, program(corpus_dir, "b01_raise_then_fade"), executor, plan2, 7, flicker=False)
    assert [c.passed for c in d2.constraints] == [False, False, True]
    assert d2.phases[1]["opacities"]["visible_share_end"] == 0.0


def test_a_fast_rolling_ball_is_smooth_motion_not_flicker(executor):
    """A small ball rolling at 0.53 units/s (radius 0.055: ~10 rad/s) leaves a third-order residual above the
    absolute threshold; it is smooth motion (a fraction of each point's step), not flicker. Noise with the
    same motion on top is still flagged."""
    from pvfx_mcp.scene import load_default_scene

    scene = load_default_scene()
    ball = scene.cloud.subset(np.flatnonzero(scene.labels == 5))
    args = (ball.means, ball.base_rgb(), ball.opacities, 4.0, 7)
    roll = (
        "def centers(t, xyz, ctx):\n"
        "    r = 0.5 * ctx.extent[2]\n"
        "    a = 0.53 * t / r\n"
        "    d = xyz - ctx.center\n"
        "    out = xyz.copy()\n"
        "    out[:, 0] = ctx.center[0] + 0.53 * t + np.cos(a) * d[:, 0] + np.sin(a) * d[:, 2]\n"
        "    out[:, 2] = ctx.center[2] - np.sin(a) * d[:, 0] + np.cos(a) * d[:, 2]\n"
        "    return out\n"
    )
    assert not measure_flicker(compile_field(roll), executor, *args)["centers"].flagged
    shaky = roll.replace("    return out\n", "    rng = seeded_rng(ctx.seed * 1000 + int(t * 24.0))\n"
                                             "    return out + rng.normal(0.0, 0.01, size=(ctx.n, 3))\n")
    assert measure_flicker(compile_field(shaky), executor, *args)["centers"].flagged

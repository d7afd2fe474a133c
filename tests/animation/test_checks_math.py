"""Constraint checks, window statistics and the flicker residual on hand-made samples."""

from __future__ import annotations

import numpy as np

from pvfx_mcp.animation.constraints import check_constraints
from pvfx_mcp.animation.diagnostics import summarise_samples
from pvfx_mcp.animation.flicker import residual_norms
from pvfx_mcp.animation.model import parse_plan
from pvfx_mcp.animation.sampling import FieldSamples, sample_times


def make_samples(motion, duration=2.0, n=200, phases=None):
    """motion(t, xyz) -> (centers, colors, opacities) on a unit cube of points."""
    rng = np.random.default_rng(1)
    xyz = rng.uniform(0, 1, size=(n, 3)).astype(np.float32)
    rgb = np.full((n, 3), 0.5, np.float32)
    alpha = np.ones(n, np.float32)
    times = sample_times(duration, phases)
    cs, cols, ops = zip(*(motion(t, xyz, rgb, alpha) for t in times))
    return FieldSamples(times, duration, xyz, rgb, alpha, np.stack(cs), np.stack(cols), np.stack(ops),
                        changed=("centers", "colors", "opacities"))


def sink_and_fade(t, xyz, rgb, alpha):
    c = xyz.copy()
    c[:, 2] -= 0.5 * t  # sinks 0.5 u/s: below the floor from t > 0
    return c, rgb * 0 + [1.0, 0.8, 0.0] if t > 1 else rgb, alpha * max(0.0, 1 - t)


def plan(constraints):
    return parse_plan({
        "description": "sink", "duration": 2.0,
        "phases": [{"start": 0, "end": 1, "title": "sink"}, {"start": 1, "end": 2, "title": "gold"}],
        "constraints": constraints,
    })


def test_constraints_report_failures_with_times_and_amounts():
    s = make_samples(sink_and_fade)
    p = plan([
        {"kind": "floor"},
        {"kind": "stay_within", "axes": "xyz"},
        {"kind": "stay_within", "axes": "xy"},
        {"kind": "stationary"},
        {"kind": "max_speed", "speed": 0.4},
        {"kind": "max_speed", "speed": 0.6},
        {"kind": "return_to_rest", "attributes": ["colors"]},
        {"kind": "hidden_at_end"},
        {"kind": "visible_at_end"},
    ])
    r = {i: x for i, x in enumerate(check_constraints(p.constraints, s))}
    assert not r[0].passed and 0 < r[0].first_time < 0.2 and r[0].worst_time == 2.0
    assert "deepest point 1" in r[0].message  # 0.5 u/s for 2 s below the lowest point (~0)
    assert not r[1].passed and r[2].passed  # leaves the box downwards, never sideways
    assert not r[3].passed and np.isclose(r[3].value, 1.0, atol=1e-6)
    assert not r[4].passed and r[5].passed and np.isclose(r[4].value, 0.5, rtol=1e-4)
    assert not r[6].passed and "colors not back" in r[6].message
    assert r[7].passed and not r[8].passed
    # the messages a model reads: a share is its own unit, and nothing outside at any time is said so
    assert r[2].message.startswith("ok: share of centres outside 0 at every sampled time (limit "), r[2].message
    assert r[1].message.startswith("FAILED: share of centres outside 1 at t=2.00 s"), r[1].message
    assert r[5].message.startswith("ok: worst centroid speed 0.5 units/s at t="), r[5].message
    # the floor given by the caller (a table at z = -5) is respected
    assert check_constraints(p.constraints[:1], s, floor_z=-5.0)[0].passed


def test_summary_numbers_per_phase():
    p = plan([{"kind": "floor"}])
    s = make_samples(sink_and_fade, phases=p.phases)
    d = summarise_samples(s, p)
    ph1, ph2 = d.phases
    assert np.isclose(ph1["centers"]["centroid_speed_max"], 0.5, atol=1e-3)
    assert np.isclose(ph1["opacities"]["mean_end"], 0.0, atol=1e-6)
    assert ph2["colors"]["mean_end"] == [1.0, 0.8, 0.0]
    assert ph1["centers"]["below_floor_max"] > 0
    text = d.summary()
    assert "phase 1 0-1 s 'sink'" in text and "BELOW FLOOR" in text and "FAILED" in text
    import json

    json.dumps(d.to_dict())


def test_flicker_residual_is_zero_for_smooth_and_large_for_noise():
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(100, 3))
    smooth = lambda t: x0 + np.array([1.0, 0, 0]) * (0.3 * t + 4.9 * t * t)  # noqa: E731
    r = residual_norms(smooth(1 - 0.01), smooth(1), smooth(1 + 0.01), smooth(1 + 1 / 30), 0.01, 1 / 30)
    assert r.max() < 1e-9
    noisy = [x0 + rng.normal(0, 0.05, size=x0.shape) for _ in range(4)]
    assert np.median(residual_norms(*noisy, 0.01, 1 / 30)) > 0.05

"""Motion: one round trip per pass, the affine shortcut only where one map moves everything."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.animation.apply import fd_step, jacobians_from_differences, stabilise_jacobians
from pvfx_mcp.animation.motion import Motion, RestPose, fit_affine
from pvfx_mcp.executor import compile_field

SPIN = """
def centers(t, xyz, ctx):
    a = 0.7 * t
    d = xyz - ctx.center
    out = xyz.copy()
    out[:, 0] = ctx.center[0] + np.cos(a) * d[:, 0] - np.sin(a) * d[:, 1]
    out[:, 1] = ctx.center[1] + np.sin(a) * d[:, 0] + np.cos(a) * d[:, 1]
    out[:, 2] = ctx.center[2] + (1.0 + 0.2 * t) * d[:, 2]
    return out
"""
BEND = """
def centers(t, xyz, ctx):
    h = (xyz[:, 2] - ctx.bbox_min[2]) / ctx.extent[2]
    out = xyz.copy()
    out[:, 0] += 0.3 * t * ctx.extent[2] * h * h
    return out
"""
CTX_ONLY = "def centers(t, xyz, ctx):\n    return ctx.xyz * (1.0 + t)\n"
SLIDE = "def centers(t, xyz, ctx):\n    return xyz + 0.1 * t\n"


def _axis_fd(rest, prog, executor, t):
    """The reference: forward differences along the axes, as apply's docstring defines J."""
    h = fd_step(rest.xyz)
    base = executor.evaluate(prog, rest.xyz, rest.rgb, rest.alpha, [t], 4.0, 7)[0]["centers"]
    cols = []
    for k in range(3):
        x = rest.xyz.copy()
        x[:, k] += h
        cols.append(executor.evaluate(prog, x, rest.rgb, rest.alpha, [t], 4.0, 7, functions=["centers"],
                                      ctx_xyz=rest.xyz)[0]["centers"])
    return stabilise_jacobians(jacobians_from_differences(np.asarray(base, np.float64), cols, h))


@pytest.mark.shared_data
def test_kinds_and_maps_match_axis_differences(plant, executor):
    sub = plant.subset(np.arange(0, plant.n, 20))
    rest = RestPose(sub, np.ones(sub.n, bool))
    times = [0.0, 1.5, 3.0]
    for src, kinds in ((SPIN, ["rest", "affine", "affine"]), (BEND, ["rest", "per-gaussian", "per-gaussian"]),
                       (CTX_ONLY, ["per-gaussian"] * 3), (SLIDE, ["rest"] * 3)):
        prog = compile_field(src)
        m = Motion(rest, prog, executor, times, 4.0, 7)
        maps = m.covariance_maps()
        assert m.kinds == kinds, (src, m.kinds)
        for t, J, kind in zip(times, maps, kinds):
            if kind == "rest":
                assert J is None
                continue
            ref = _axis_fd(rest, prog, executor, t)
            if kind == "affine":
                assert J.shape == (3, 3)
                np.testing.assert_allclose(np.broadcast_to(J, ref.shape), ref, atol=2e-3)
            elif src != CTX_ONLY:  # (the tear blend applies to per-Gaussian maps; BEND is smooth: weight 1)
                np.testing.assert_allclose(J, ref, atol=5e-3)
        if src == CTX_ONLY:  # a field that ignores xyz: J = 0 -> the identity guard, rest shapes
            np.testing.assert_allclose(maps[1], np.broadcast_to(np.eye(3), maps[1].shape), atol=1e-6)


def test_fit_affine_is_exact_only_for_affine_motion():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (5000, 3)).astype(np.float32)
    A = np.array([[0.9, -0.3, 0.0], [0.3, 0.9, 0.1], [0.0, 0.0, 1.2]])
    fit = fit_affine(x, (x.astype(np.float64) @ A.T + [1, 2, 3]).astype(np.float32))
    assert fit.fits and np.allclose(fit.A, A, atol=1e-5)
    bent = x.copy()
    bent[:, 0] += 0.01 * x[:, 2] ** 2
    assert not fit_affine(x, bent).fits
    assert not fit_affine(x[:3], x[:3]).fits  # too few points to say


def test_fit_affine_on_a_sample_still_checks_every_centre(monkeypatch):
    """Past FIT_SAMPLE centres the map is solved on a sample: an exact motion far from the origin still
    fits, and one centre off the map that the sample left out is still caught."""
    from pvfx_mcp.animation import motion

    monkeypatch.setattr(motion, "FIT_SAMPLE", 500)
    rng = np.random.default_rng(1)
    x = (rng.uniform(-1, 1, (20_000, 3)) + [100.0, -40.0, 7.0]).astype(np.float32)
    c, s_ = np.cos(0.4), np.sin(0.4)
    A = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    pivot = np.array([100.5, -40.0, 7.0])
    moved = ((x.astype(np.float64) - pivot) @ A.T + pivot + [0.0, 0.0, 2.0]).astype(np.float32)
    centred = motion.CentredRest.of(x)
    assert centred.pick is not None and len(centred.pick) == 500
    fit = fit_affine(x, moved, centred)
    assert fit.fits and np.allclose(fit.A, A, atol=1e-5)
    off = np.setdiff1d(np.arange(len(x)), centred.pick)[1234]
    torn = moved.copy()
    torn[off, 1] += 1e-3  # one unsampled Gaussian 1 mm off the rotation
    assert not fit_affine(x, torn, centred).fits


def test_one_round_trip_per_pass(plant, executor, monkeypatch):
    sub = plant.subset(np.arange(0, plant.n, 50))
    rest = RestPose(sub, np.ones(sub.n, bool))
    calls = []
    real = executor.evaluate

    def counting(*a, **k):
        calls.append(len(a[4]) if len(a) > 4 else len(k["times"]))
        return real(*a, **k)

    monkeypatch.setattr(executor, "evaluate", counting)
    Motion(rest, compile_field(SPIN), executor, [0.5, 1.0, 2.0, 3.0], 4.0, 7).covariance_maps()
    assert calls == [4, 4]  # the fields at every time, then one directional derivative
    calls.clear()
    Motion(rest, compile_field(BEND), executor, [0.5, 1.0, 2.0, 3.0], 4.0, 7).covariance_maps()
    assert calls == [4, 4, 4, 4]  # plus the two other directions, each once for all times


@pytest.mark.shared_data
def test_the_derivative_check_runs_on_the_fit_sample(plant, executor, monkeypatch):
    """Past FIT_SAMPLE centres the affine shortcut's derivative check evaluates the field on the fit's sample
    alone (a small round trip), ctx reporting the whole selection's bounds: the same kinds and maps as the
    reference; a field that reads ctx.xyz still fails it; one that cannot run on a sample is checked on
    every centre instead."""
    from pvfx_mcp.animation import motion

    monkeypatch.setattr(motion, "FIT_SAMPLE", 500)
    sub = plant.subset(np.arange(0, plant.n, 20))
    rest = RestPose(sub, np.ones(sub.n, bool))
    assert rest.sample is not None and len(rest.sample.xyz) == 500
    calls = []
    real = executor.evaluate

    def counting(*a, **k):
        calls.append((len(a[4]), len(a[1])))
        return real(*a, **k)

    monkeypatch.setattr(executor, "evaluate", counting)
    times = [0.0, 1.5, 3.0]
    # SPIN turns about ctx.center: with the sample's own bounds its derivative would be off and every frame
    # would take the per-Gaussian path
    sized = SPIN.replace("    return out", f"    return out + np.zeros(({sub.n}, 3), dtype=np.float32)")
    for src, kinds, trips in ((SPIN, ["rest", "affine", "affine"], [(3, sub.n), (3, 500)]),
                              (CTX_ONLY, ["per-gaussian"] * 3, [(3, sub.n), (3, 500)] + [(3, sub.n)] * 3),
                              (sized, ["rest", "affine", "affine"], [(3, sub.n), (3, 500), (3, sub.n)])):
        calls.clear()
        prog = compile_field(src)
        m = Motion(rest, prog, executor, times, 4.0, 7)
        maps = m.covariance_maps()
        assert m.kinds == kinds and calls == trips, (src, m.kinds, calls)
        for t, J, kind in zip(times, maps, kinds):
            if kind == "affine":
                ref = _axis_fd(rest, prog, executor, t)
                np.testing.assert_allclose(np.broadcast_to(J, ref.shape), ref, atol=2e-3)


def _coherence_reference(J, rest_xyz, moved_xyz, nbr):
    """The tear test written out plainly: per Gaussian, the median over its neighbours of
    |d_new - J d_rest| / (|J d_rest| + |d_rest|), mapped to a weight."""
    from pvfx_mcp.animation.apply import TEAR_RATIO_HIGH, TEAR_RATIO_LOW

    d_rest = rest_xyz[nbr] - rest_xyz[:, None, :]
    d_new = moved_xyz[nbr] - moved_xyz[:, None, :]
    pred = np.einsum("nij,nkj->nki", J, d_rest)
    ratio = np.linalg.norm(d_new - pred, axis=2) / (np.linalg.norm(pred, axis=2) + np.linalg.norm(d_rest, axis=2)
                                                     + 1e-12)
    return np.clip((TEAR_RATIO_HIGH - np.median(ratio, axis=1)) / (TEAR_RATIO_HIGH - TEAR_RATIO_LOW), 0.0, 1.0)


def test_coherence_weights_find_the_torn_piece():
    """A solid stretch keeps weight 1; the Gaussians of a piece torn off (moved 0.5 away, J still the
    stretch) drop to 0 along its border; every weight matches the plain formula."""
    from pvfx_mcp.animation.apply import coherence_weights, rest_neighbours

    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (6000, 3)).astype(np.float32)
    S = np.diag([1.3, 0.9, 1.0])
    moved = x @ S.T
    torn = x[:, 0] > 0.6
    moved[torn] += [0.0, 0.5, 0.0]
    J = np.broadcast_to(S, (len(x), 3, 3)).copy()
    nbr = rest_neighbours(x)
    w = coherence_weights(J, x, moved.astype(np.float32), nbr)
    ref = _coherence_reference(J.astype(np.float64), x.astype(np.float64), moved.astype(np.float64), nbr)
    np.testing.assert_allclose(w, ref, atol=1e-4)
    far_from_cut = np.abs(x[:, 0] - 0.6) > 0.3
    assert (w[far_from_cut] > 0.99).all()
    border = np.abs(x[:, 0] - 0.6) < 0.03
    assert w[border].mean() < 0.6 and w[border].min() == 0.0

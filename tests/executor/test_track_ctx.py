"""Reading other tracks from field code: ctx.track_* through the real executor, and the two helpers."""

import numpy as np
import pytest

from pvfx_mcp.executor import FieldFailure, Outcome, compile_field

from .conftest import synthetic_points

N = 500
# Read track 0 moves along +x at 0.5 u/s from x = -1 (on the reading track's clock: samples from -1 s).
TIMES = np.linspace(-1.0, 3.0, 9).astype(np.float32)
PATH = np.stack([-1.0 + 0.5 * (TIMES + 1.0), np.zeros(9), np.zeros(9)], 1).astype(np.float32)
# Track 1 stays at (5, 5, 5).
CTX = {"track_rest": np.float32([[-1, 0, 0], [5, 5, 5]]), "track_size": np.float32([[0.2] * 3, [1] * 3]),
       "track_times": TIMES, "track_path": np.concatenate([PATH, np.full((9, 3), 5.0, np.float32)])}

READER = """\
def centers(t, xyz, ctx):
    p = track_at(ctx, 0, t)
    t0 = track_reaches(ctx, 0, [0.0, 0.0, 0.0], 0.25)
    t1 = track_reaches(ctx, 1, [0.0, 0.0, 0.0], 0.25)
    out = xyz * 0.0
    out[:, 0] = p[0]
    out[:, 1] = t0
    out[:, 2] = min(t1, 99.0) + ctx.track_rest[1, 0] + ctx.track_size[0, 0]
    return out
"""


def test_track_at_and_track_reaches(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field(READER)
    frames = executor.evaluate(prog, xyz, rgb, alpha, [0.0, 0.7, 5.0], 4.0, 7, ctx_extra=CTX)
    got = np.array([f["centers"][0] for f in frames])
    np.testing.assert_allclose(got[:, 0], [-0.5, -0.15, 1.0], atol=1e-6)  # linear between samples, held after
    # x reaches -0.25 (within 0.25 of the origin) at t = 0.5 exactly (between the samples 0 and 0.5 s)
    np.testing.assert_allclose(got[:, 1], 0.5, atol=1e-6)
    np.testing.assert_allclose(got[:, 2], 99.0 + 5.0 + 0.2, atol=1e-5)  # track 1 never comes near: inf


def test_reading_tracks_without_them_or_out_of_range_is_a_clear_error(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field(READER)
    with pytest.raises(FieldFailure) as info:
        executor.evaluate(prog, xyz, rgb, alpha, [1.0], 4.0, 7)
    assert info.value.outcome is Outcome.ERROR and "reads=" in info.value.message
    one = {**CTX, "track_rest": CTX["track_rest"][:1], "track_size": CTX["track_size"][:1], "track_path": PATH}
    with pytest.raises(FieldFailure) as info:
        executor.evaluate(prog, xyz, rgb, alpha, [1.0], 4.0, 7, ctx_extra=one)
    assert "track index 1 out of range: this track reads 1 track(s)" in info.value.message

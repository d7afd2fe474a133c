"""Helpers for reading other tracks from field code (``ctx.track_*``, see contract.py's CTX_REGISTRY).

A track's field code may read the tracks its ``Track.reads`` names, in that order (track 0, 1, ...):
their rest centroids and sizes, and each one's centroid path sampled over the clip on the reading
track's own clock. These are pure functions of ctx and their arguments (run in the worker).
"""

from __future__ import annotations

import numpy as np


def _path(ctx, i):
    times = np.asarray(getattr(ctx, "track_times"), np.float64)
    path = np.asarray(getattr(ctx, "track_path"), np.float64)
    s = len(times)
    count = path.shape[0] // s if s else 0
    i = int(i)
    if not 0 <= i < count:
        raise IndexError(f"track index {i} out of range: this track reads {count} track(s) (0..{count - 1})")
    return times, path[i * s:(i + 1) * s]


def track_at(ctx, i, t):
    """Where read track ``i``'s centroid is at time ``t`` of this track's clock: float64 (3,),
    linear between the samples, held at the ends."""
    times, path = _path(ctx, i)
    t = float(t)
    return np.array([np.interp(t, times, path[:, k]) for k in range(3)])


def track_reaches(ctx, i, point, radius):
    """The first time (this track's clock) read track ``i``'s centroid comes within ``radius`` of
    ``point`` (between samples, linearly), or ``inf`` if it never does; e.g. the moment the ball
    reaches this object: ``track_reaches(ctx, 0, ctx.center, 0.5 * ctx.extent.max())``."""
    times, path = _path(ctx, i)
    d = np.linalg.norm(path - np.asarray(point, np.float64).reshape(1, 3), axis=1) - float(radius)
    inside = np.flatnonzero(d <= 0)
    if not len(inside):
        return float("inf")
    k = int(inside[0])
    if k == 0:
        return float(times[0])
    w = d[k - 1] / (d[k - 1] - d[k])  # d[k-1] > 0 >= d[k]
    return float(times[k - 1] + w * (times[k] - times[k - 1]))


TRACK_HELPER_FUNCTIONS = {"track_at": track_at, "track_reaches": track_reaches}

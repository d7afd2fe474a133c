"""Times worth looking at: where the animation is most unlike what was already shown.

Phase bounds are often the rest pose (a loop starts and ends at rest, a sway
crosses rest at every half period), so a render at the bounds shows nothing
moving. From the diagnostics' samples (``sampling.FieldSamples``) this picks,
greedily, the sample time whose state (centres relative to the selection's
size, colours, opacities) is farthest from every state already chosen,
starting from t=0; then the end, unless it is the start again (a user's "by
the end" is the state it ends in); then one inside every phase, then the
extremes (local maxima of the change from rest) not shown yet, then any
sample: a sway gets both extremes, a rise its top and the way up, a colour
cycle its most different hues. ``interior_times`` is the fallback without samples (no diagnostics
yet): inside the phases, never only their bounds.
"""

from __future__ import annotations

import numpy as np

from .sampling import FieldSamples, subsample_index

STATE_POINTS = 2000  # points compared per state (a fixed subsample of the diagnostics' points)
TIME_TIE = 1e-3  # a little time spacing breaks ties when nothing moves
DEFAULT_COUNT = 5
DUPLICATE = 0.05  # an extreme this close (share of the largest change from rest) to a chosen state is not new


def _states(s: FieldSamples) -> tuple[np.ndarray, np.ndarray]:
    """(T, F) state vectors and the rest state (F,), in comparable units (mean abs difference = distance)."""
    keep = subsample_index(len(s.rest_xyz), STATE_POINTS)
    scale = s.scale
    parts = [s.centers[:, keep] / scale, s.colors[:, keep], s.opacities[:, keep, None]]
    rest = [s.rest_xyz[keep] / scale, s.rest_rgb[keep], s.rest_alpha[keep, None]]
    T = len(s.times)
    return (np.concatenate([p.reshape(T, len(keep), -1) for p in parts], axis=2).reshape(T, -1).astype(np.float64),
            np.concatenate(rest, axis=1).reshape(-1).astype(np.float64))


def key_times(s: FieldSamples, phases=(), count: int = DEFAULT_COUNT) -> list[float]:
    """Up to ``count`` sample times, most informative first (see module doc)."""
    T = len(s.times)
    if T == 0 or count <= 0:
        return []
    if len(s.rest_xyz) == 0:
        return [float(t) for t in s.times[np.linspace(0, T - 1, min(count, T)).round().astype(int)]]
    states, rest = _states(s)
    change = np.abs(states - rest[None]).mean(axis=1)
    span = max(float(s.duration), 1e-9)
    chosen: list[int] = []
    nearest = np.full(T, np.inf)

    def add(k: int) -> None:
        chosen.append(k)
        d = np.abs(states - states[k][None]).mean(axis=1) + TIME_TIE * np.abs(s.times - s.times[k]) / span
        np.minimum(nearest, d, out=nearest)

    add(int(np.argmin(np.abs(s.times))))
    same = DUPLICATE * float(change.max())
    # the state it ends in, unless that is the start again (a loop, a sway back to rest): "... by the end"
    last = int(np.argmax(s.times))
    if count > 1 and s.times[last] >= span - 1e-6 and same > 0 and \
            float(np.abs(states[last] - states[chosen[0]]).mean()) > same:
        add(last)
    # one time inside every phase (longest phases first when there are more phases than room)
    for p in sorted(phases or (), key=lambda p: p.start - p.end):
        if len(chosen) >= count:
            break
        inside = np.flatnonzero((s.times > p.start + 1e-9) & (s.times < p.end - 1e-9))
        if not len(inside) or any(p.start < s.times[c] < p.end for c in chosen):
            continue
        add(int(inside[np.argmax(nearest[inside])]))
    # then the extremes (where the change from rest peaks: both ends of a sway, the top of a rise) unless one
    # like it is shown already, then any sample; always the candidate farthest from what is chosen
    for pool, floor in ((_extremes(change), same), (np.arange(T), -1.0)):
        while len(chosen) < min(count, T):
            left = np.setdiff1d(pool, chosen)
            if not len(left) or nearest[left].max() <= floor:
                break
            add(int(left[np.argmax(nearest[left])]))
    return [round(float(s.times[k]), 3) for k in chosen]


def _extremes(change: np.ndarray) -> np.ndarray:
    """Sample indices where the change from rest peaks (a plateau by its first sample), ignoring noise."""
    if not len(change) or change.max() <= 0:
        return np.zeros(0, np.int64)
    prev = np.concatenate([[-np.inf], change[:-1]])
    nxt = np.concatenate([change[1:], [-np.inf]])
    return np.flatnonzero((change > prev) & (change >= nxt) & (change > 0.1 * change.max()))


def interior_times(duration: float, phases=(), count: int = DEFAULT_COUNT) -> list[float]:
    """Without samples: 0, then each phase's middle, then the times farthest from those (never only bounds)."""
    duration = float(duration)
    spans = [(float(p.start), float(p.end)) for p in phases] or [(0.0, duration)]
    picked = [0.0] + [round((a + b) / 2, 3) for a, b in sorted(spans, key=lambda s: s[0] - s[1])][:max(count - 1, 0)]
    grid = np.linspace(0.0, duration, 8 * max(count, 2) + 1)
    while len(picked) < count:
        d = np.min(np.abs(grid[:, None] - np.asarray(picked)[None]), axis=1)
        if d.max() <= 1e-6:
            break
        picked.append(round(float(grid[int(np.argmax(d))]), 3))
    return picked[:count]


def merged(time_lists: list[list[float]], count: int = DEFAULT_COUNT) -> list[float]:
    """Several hypotheses' key times (each most informative first) as one sorted list: taken in turn."""
    out: list[float] = []
    for rank in range(max((len(t) for t in time_lists), default=0)):
        for ts in time_lists:
            if rank < len(ts) and len(out) < count and all(abs(ts[rank] - o) > 1e-3 for o in out):
                out.append(ts[rank])
    return sorted(out)

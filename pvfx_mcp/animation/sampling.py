"""Field results at sampled times, as plain arrays: the input of diagnostics and constraint checks.

Diagnostics stay cheap: a bounded number of times (per phase and at the phase
boundaries) and, for big selections, a deterministic subsample of the
Gaussians. Note the fields then run on the subsample (``ctx.n``, ``ctx.rng``
draws and ``ctx.bbox`` follow it), which changes per-point random draws but
not the statistics reported.

Budget-aware: the times are evaluated coarse to fine (the key times first: the
clip's ends, phase boundaries, constraint times; then always the time farthest
from those done), so when the tool call's field-time budget runs out
(``FieldBudgetExceeded``) the samples already taken still cover the clip
evenly. The result then says ``partial`` and which times were skipped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pvfx_mcp.executor.budget import FieldBudgetExceeded

SAMPLES_PER_PHASE = 12
SAMPLES_WITHOUT_PLAN = 24
EVEN_GRID = 24  # steps of the even grid every clip gets (duration / 24: 1/6 s on a 4 s clip)
MAX_POINTS = 20_000
SUBSAMPLE_SEED = 0
VISIBLE_ALPHA = 0.05  # a Gaussian with opacity below this counts as invisible


@dataclass
class FieldSamples:
    """Selection attributes at ``times``; unchanged attributes are the rest values broadcast."""

    times: np.ndarray  # (T,)
    duration: float
    rest_xyz: np.ndarray  # (M, 3)
    rest_rgb: np.ndarray  # (M, 3)
    rest_alpha: np.ndarray  # (M,)
    centers: np.ndarray  # (T, M, 3)
    colors: np.ndarray  # (T, M, 3)
    opacities: np.ndarray  # (T, M)
    changed: tuple[str, ...] = ()  # which attributes a field actually returned
    skipped_times: tuple[float, ...] = ()  # asked for but not evaluated (the call's field-time budget ran out)

    @property
    def partial(self) -> bool:
        return bool(self.skipped_times)

    @property
    def extent(self) -> np.ndarray:
        if not len(self.rest_xyz):
            return np.zeros(3)
        return self.rest_xyz.max(axis=0) - self.rest_xyz.min(axis=0)

    @property
    def scale(self) -> float:
        """The selection's largest extent (the unit of relative tolerances); 1 if degenerate."""
        e = float(np.max(self.extent)) if len(self.rest_xyz) else 0.0
        return e if e > 0 else 1.0

    def index_at(self, t: float) -> int:
        return int(np.argmin(np.abs(self.times - t)))

    def in_window(self, a: float, b: float) -> np.ndarray:
        return np.flatnonzero((self.times >= a - 1e-9) & (self.times <= b + 1e-9))


def sample_times(duration: float, phases=None, extra: Sequence[float] = (), per_phase: int = SAMPLES_PER_PHASE) -> np.ndarray:
    """Sorted unique times: ``per_phase`` evenly spaced in each phase (boundaries included), an even grid over
    the clip, 0, the end, ``extra``."""
    ts = [0.0, float(duration), *map(float, extra)]
    # an even grid over the clip too: a long phase's 12 samples alone miss the extremes of a fast sway
    ts.extend(np.linspace(0.0, duration, EVEN_GRID + 1).tolist())
    if phases:
        for p in phases:
            ts.extend(np.linspace(p.start, p.end, per_phase).tolist())
    else:
        ts.extend(np.linspace(0.0, duration, SAMPLES_WITHOUT_PLAN).tolist())
    arr = np.clip(np.asarray(ts, np.float64), 0.0, duration)
    return np.unique(np.round(arr, 9))


def subsample_index(m: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Deterministic sorted subset of range(m) of at most ``max_points``."""
    if m <= max_points:
        return np.arange(m)
    return np.sort(np.random.default_rng(SUBSAMPLE_SEED).choice(m, size=max_points, replace=False))


def coarse_to_fine(times: Sequence[float], key_times: Sequence[float] = ()) -> list[int]:
    """Indices of ``times`` in an order whose every prefix covers the clip evenly: the times nearest the
    key times first, then repeatedly the time farthest from every time already chosen (ties: earliest)."""
    ts = np.asarray(times, np.float64)
    if not len(ts):
        return []
    order: list[int] = []
    for k in key_times:
        i = int(np.argmin(np.abs(ts - float(k))))
        if i not in order:
            order.append(i)
    if not order:
        order.append(0)
    gap = np.min(np.abs(ts[:, None] - ts[order][None, :]), axis=1)
    while len(order) < len(ts):
        i = int(np.argmax(gap))
        order.append(i)
        gap = np.minimum(gap, np.abs(ts - ts[i]))
        gap[order] = -1.0
    return order


def evaluate_samples(
    program, executor, xyz: np.ndarray, rgb: np.ndarray, alpha: np.ndarray, times: Sequence[float],
    duration: float, seed: int, batch: int = 16, key_times: Sequence[float] | None = None,
) -> FieldSamples:
    """Run the program at ``times`` on (xyz, rgb, alpha) and stack the results (coarse to fine; when the
    call's budget runs out, the evaluated times only, sorted, with ``skipped_times``)."""
    times = np.asarray(times, np.float64)
    order = coarse_to_fine(times, [0.0, float(duration)] if key_times is None else key_times)
    results: dict[int, dict] = {}
    for i in range(0, len(order), batch):
        idx = order[i : i + batch]
        try:
            frames = executor.evaluate(program, xyz, rgb, alpha, [float(times[j]) for j in idx], duration, seed,
                                      functions=program.functions)
        except FieldBudgetExceeded as e:
            results.update(zip(idx, e.frames))
            break
        results.update(zip(idx, frames))
    done = sorted(results, key=lambda j: times[j])
    skipped = tuple(float(times[j]) for j in range(len(times)) if j not in results)
    T, M = len(done), len(xyz)
    centers = np.broadcast_to(xyz, (T, M, 3)).copy()
    colors = np.broadcast_to(rgb, (T, M, 3)).copy()
    opac = np.broadcast_to(alpha, (T, M)).copy()
    changed: set[str] = set()
    for row, j in enumerate(done):
        fields = results[j]
        if "centers" in fields:
            centers[row] = fields["centers"]
        if "colors" in fields:
            colors[row] = fields["colors"]
        if "opacities" in fields:
            opac[row] = fields["opacities"]
        changed.update(k for k in ("centers", "colors", "opacities") if k in fields)
    return FieldSamples(
        times=times[done] if T else np.zeros(0), duration=float(duration), rest_xyz=xyz, rest_rgb=rgb,
        rest_alpha=alpha, centers=centers, colors=colors, opacities=opac,
        changed=tuple(k for k in ("centers", "colors", "opacities") if k in changed), skipped_times=skipped,
    )

"""Field results at sampled times, as plain arrays: the input of diagnostics and constraint checks.

Diagnostics stay cheap: a bounded number of times (per phase and at the phase
boundaries) and, for big selections, a deterministic subsample of the
Gaussians. Note the fields then run on the subsample (``ctx.n``, ``ctx.rng``
draws and ``ctx.bbox`` follow it), which changes per-point random draws but
not the statistics reported.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

SAMPLES_PER_PHASE = 12
SAMPLES_WITHOUT_PLAN = 24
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
    """Sorted unique times: ``per_phase`` evenly spaced in each phase (boundaries included), 0, the end, ``extra``."""
    ts = [0.0, float(duration), *map(float, extra)]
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


def evaluate_samples(
    program, executor, xyz: np.ndarray, rgb: np.ndarray, alpha: np.ndarray, times: Sequence[float],
    duration: float, seed: int, batch: int = 16,
) -> FieldSamples:
    """Run the program at ``times`` on (xyz, rgb, alpha) and stack the results."""
    times = np.asarray(times, np.float64)
    T, M = len(times), len(xyz)
    centers = np.broadcast_to(xyz, (T, M, 3)).copy()
    colors = np.broadcast_to(rgb, (T, M, 3)).copy()
    opac = np.broadcast_to(alpha, (T, M)).copy()
    changed: set[str] = set()
    for i in range(0, T, batch):
        ts = [float(t) for t in times[i : i + batch]]
        for j, fields in enumerate(executor.evaluate(program, xyz, rgb, alpha, ts, duration, seed)):
            if "centers" in fields:
                centers[i + j] = fields["centers"]
            if "colors" in fields:
                colors[i + j] = fields["colors"]
            if "opacities" in fields:
                opac[i + j] = fields["opacities"]
            changed.update(k for k in ("centers", "colors", "opacities") if k in fields)
    return FieldSamples(
        times=times, duration=float(duration), rest_xyz=xyz, rest_rgb=rgb, rest_alpha=alpha,
        centers=centers, colors=colors, opacities=opac,
        changed=tuple(k for k in ("centers", "colors", "opacities") if k in changed),
    )

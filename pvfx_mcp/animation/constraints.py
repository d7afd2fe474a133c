"""Check a plan's constraints on sampled field results.

Each check reports pass/fail, the first sampled time it failed, the worst time,
the worst value against the limit, and a one-line message a model can act on.
Relative defaults (documented on the constraint models): tolerances are a share
of the selection's largest rest extent ("scale").

``stays_on`` and ``no_overlap`` name other things in the scene: they are checked
through a ``context`` (duck-typed; ``layout.checks.PlacementContext`` is the one
the studio passes) with ``surface_gap(xyz, name) -> (gap, share_off)``,
``overlap(xyz, others, ignore) -> .share/.depth/.names``, ``contact_tolerance``
and ``overlap_tolerance``. Without a context they fail with a message saying so.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pvfx_mcp.errors import PvfxError

from .model import (
    EndsAtConstraint,
    FloorConstraint,
    HiddenAtEndConstraint,
    MaxSpeedConstraint,
    NoOverlapConstraint,
    ReturnToRestConstraint,
    StationaryConstraint,
    StaysOnConstraint,
    StayWithinConstraint,
    VisibleAtEndConstraint,
)
from .sampling import VISIBLE_ALPHA, FieldSamples

FLOOR_TOL_REL = 0.01
STATIONARY_TOL_REL = 0.005
RETURN_CENTERS_TOL_REL = 0.01
RETURN_VALUE_TOL = 0.03
ENDS_AT_TOL_REL = 0.02


@dataclass
class ConstraintResult:
    kind: str
    description: str
    passed: bool
    value: float  # the worst measured value
    limit: float
    unit: str
    first_time: float | None = None  # first sampled time it failed
    worst_time: float | None = None
    message: str = ""

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("value", "limit", "first_time", "worst_time"):
            if d[k] is not None:
                d[k] = round(float(d[k]), 4)
        return d


def _series_result(c, description, samples: FieldSamples, idx, values, limit, unit, worse_is_higher=True, what=""):
    """Common shape for per-time checks: values (len(idx),) against limit."""
    values = np.asarray(values, np.float64)
    if not len(idx):
        return ConstraintResult(c.kind, description, True, 0.0, limit, unit, message="no sampled time in the window")
    bad = values > limit if worse_is_higher else values < limit
    w = int(np.argmax(values) if worse_is_higher else np.argmin(values))
    worst_t = float(samples.times[idx[w]])
    # "share of centres outside 0.02", "max displacement 0.03 units": a share is its own unit
    shown = f"{values[w]:.4g}" + ("" if unit == "share" else f" {unit}")
    if not bad.any():
        worst = (f"{what} 0 at every sampled time" if worse_is_higher and values[w] == 0
                 else f"worst {what} {shown} at t={worst_t:.2f} s")
        return ConstraintResult(c.kind, description, True, float(values[w]), limit, unit, worst_time=worst_t,
                                message=f"ok: {worst} (limit {limit:.4g})")
    first_t = float(samples.times[idx[int(np.argmax(bad))]])
    return ConstraintResult(
        c.kind, description, False, float(values[w]), limit, unit, first_time=first_t, worst_time=worst_t,
        message=f"FAILED: {what} {shown} at t={worst_t:.2f} s (limit {limit:.4g}); first failed at t={first_t:.2f} s",
    )


def _check_floor(c: FloorConstraint, s: FieldSamples, floor_z, context=None, support_heights=None):
    tol = c.tolerance if c.tolerance is not None else FLOOR_TOL_REL * s.scale
    idx = s.in_window(*c.window(s.duration))
    smap = getattr(context, "support_map", None) if c.height is None else None
    if smap is not None and len(idx) and s.centers.size:
        # the real support under each point (table top, floor...), not one height for the whole scene
        from .contact import support_series

        known = support_heights is not None and c.tolerance is None  # computed with this very tolerance
        heights = (support_heights if known else support_series(s.centers, s.rest_xyz, smap, tol))[idx]
        z = s.centers[idx, :, 2]
        share = (z < heights - tol).mean(axis=1)
        r = _series_result(c, c.describe(), s, idx, share, c.max_share, "share",
                           what="share of centres below the support under them")
        r.message += f"; deepest point {max(float((heights - z).max()), 0.0):.4g} units below its support"
        return r
    height = c.height if c.height is not None else (floor_z if floor_z is not None else float(s.rest_xyz[:, 2].min()))
    z = s.centers[idx, :, 2]
    share = (z < height - tol).mean(axis=1) if z.size else np.zeros(len(idx))
    r = _series_result(c, c.describe(), s, idx, share, c.max_share, "share", what="share of centres below the floor")
    if len(idx) and z.size:
        depth = float(height - z.min())
        r.message += f"; deepest point {max(depth, 0.0):.4g} units below z={height:.4g}"
    return r


def _box(c: StayWithinConstraint, s: FieldSamples):
    if c.box == "rest_bbox":
        lo, hi = s.rest_xyz.min(axis=0), s.rest_xyz.max(axis=0)
    else:
        lo, hi = np.asarray(c.box[0], np.float64), np.asarray(c.box[1], np.float64)
    return lo - c.margin, hi + c.margin


def _check_stay_within(c: StayWithinConstraint, s: FieldSamples):
    lo, hi = _box(c, s)
    axes = [0, 1] if c.axes == "xy" else [0, 1, 2]
    idx = s.in_window(*c.window(s.duration))
    p = s.centers[idx][:, :, axes]
    outside_by = np.maximum(lo[axes] - p, p - hi[axes]).max(axis=2)  # >0 outside (T, M)
    share = (outside_by > 0).mean(axis=1) if p.size else np.zeros(len(idx))
    r = _series_result(c, c.describe(), s, idx, share, c.max_share, "share", what="share of centres outside")
    if p.size:
        r.message += f"; farthest {max(float(outside_by.max()), 0.0):.4g} units outside"
    return r


def _check_return(c: ReturnToRestConstraint, s: FieldSamples):
    t_end = s.duration if c.end is None else c.end
    i = s.index_at(t_end)
    parts, fails, worst_ratio, worst_val, worst_lim = [], [], 0.0, 0.0, 0.0
    for attr in c.attributes:
        if attr == "centers":
            dev = float(np.linalg.norm(s.centers[i] - s.rest_xyz, axis=1).mean()) if len(s.rest_xyz) else 0.0
            lim = c.tolerance if c.tolerance is not None else RETURN_CENTERS_TOL_REL * s.scale
        elif attr == "colors":
            dev = float(np.abs(s.colors[i] - s.rest_rgb).mean()) if len(s.rest_rgb) else 0.0
            lim = c.tolerance if c.tolerance is not None else RETURN_VALUE_TOL
        else:
            dev = float(np.abs(s.opacities[i] - s.rest_alpha).mean()) if len(s.rest_alpha) else 0.0
            lim = c.tolerance if c.tolerance is not None else RETURN_VALUE_TOL
        parts.append(f"{attr} off by {dev:.4g} (limit {lim:.4g})")
        if dev > lim:
            fails.append(attr)
        ratio = dev / lim if lim > 0 else (np.inf if dev > 0 else 0.0)
        if ratio >= worst_ratio:
            worst_ratio, worst_val, worst_lim = ratio, dev, lim
    t = float(s.times[i])
    ok = not fails
    msg = ("ok: " if ok else f"FAILED ({', '.join(fails)} not back): ") + f"at t={t:.2f} s mean " + "; ".join(parts)
    return ConstraintResult(c.kind, c.describe(), ok, worst_val, worst_lim, "mean deviation",
                            first_time=None if ok else t, worst_time=t, message=msg)


def _check_stationary(c: StationaryConstraint, s: FieldSamples):
    tol = c.tolerance if c.tolerance is not None else STATIONARY_TOL_REL * s.scale
    idx = s.in_window(*c.window(s.duration))
    d = np.linalg.norm(s.centers[idx] - s.rest_xyz[None], axis=2)
    mx = d.max(axis=1) if d.size else np.zeros(len(idx))
    return _series_result(c, c.describe(), s, idx, mx, tol, "units", what="max displacement")


def centroid_speeds(s: FieldSamples, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid speed between consecutive sampled times in idx: (speeds, idx of the later sample)."""
    if len(idx) < 2 or not len(s.rest_xyz):
        return np.zeros(0), np.zeros(0, dtype=int)
    c = s.centers[idx].mean(axis=1)
    dt = np.diff(s.times[idx])
    v = np.linalg.norm(np.diff(c, axis=0), axis=1) / np.maximum(dt, 1e-9)
    return v, idx[1:]


def _check_max_speed(c: MaxSpeedConstraint, s: FieldSamples):
    v, later = centroid_speeds(s, s.in_window(*c.window(s.duration)))
    return _series_result(c, c.describe(), s, later, v, c.speed, "units/s", what="centroid speed")


def visible_share(s: FieldSamples, i: int) -> float:
    return float((s.opacities[i] >= VISIBLE_ALPHA).mean()) if s.opacities.shape[1] else 0.0


def _check_visible(c: VisibleAtEndConstraint | HiddenAtEndConstraint, s: FieldSamples):
    i = s.index_at(s.duration if c.end is None else c.end)
    share = visible_share(s, i)
    t = float(s.times[i])
    if isinstance(c, VisibleAtEndConstraint):
        ok, lim = share >= c.min_share, c.min_share
        msg = f"{share:.1%} visible at t={t:.2f} s (need at least {lim:.0%})"
    else:
        ok, lim = share <= c.max_share, c.max_share
        msg = f"{share:.1%} still visible at t={t:.2f} s (allowed at most {lim:.0%})"
    return ConstraintResult(c.kind, c.describe(), ok, share, lim, "share", first_time=None if ok else t,
                            worst_time=t, message=("ok: " if ok else "FAILED: ") + msg)


def _reference_point(c: EndsAtConstraint, pts: np.ndarray) -> np.ndarray:
    if c.point == "centroid":
        return pts.mean(axis=0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])


def _check_ends_at(c: EndsAtConstraint, s: FieldSamples):
    i = s.index_at(s.duration if c.end is None else c.end)
    t = float(s.times[i])
    tol = c.tolerance if c.tolerance is not None else ENDS_AT_TOL_REL * s.scale
    if not len(s.rest_xyz):
        return ConstraintResult(c.kind, c.describe(), False, 0.0, tol, "units", message="FAILED: empty selection")
    ref = _reference_point(c, s.centers[i])
    off = ref - np.asarray(c.position, np.float64)
    d = float(np.linalg.norm(off))
    ok = d <= tol
    at = ", ".join(f"{v:.3f}" for v in ref)
    msg = (("ok: " if ok else "FAILED: ") + f"{c.point.replace('_', ' ')} at ({at}) at t={t:.2f} s, {d:.4g} units "
           f"from the target (limit {tol:.4g})")
    if not ok:
        msg += "; move it by (" + ", ".join(f"{-v:+.3f}" for v in off) + ")"
    return ConstraintResult(c.kind, c.describe(), ok, d, tol, "units", first_time=None if ok else t, worst_time=t,
                            message=msg)


def _not_checked(c, why: str) -> ConstraintResult:
    return ConstraintResult(c.kind, c.describe(), False, 0.0, 0.0, "", message=f"FAILED: not checked: {why}")


def _check_stays_on(c: StaysOnConstraint, s: FieldSamples, context):
    if context is None:
        return _not_checked(c, "it needs the scene's layout (run it through the studio)")
    tol = c.tolerance if c.tolerance is not None else float(context.contact_tolerance)
    idx = s.in_window(*c.window(s.duration))
    if not len(idx):
        return ConstraintResult(c.kind, c.describe(), True, 0.0, tol, "units", message="no sampled time in the window")
    try:
        measured = [context.surface_gap(s.centers[i], c.support) for i in idx]
    except PvfxError as exc:
        return _not_checked(c, str(exc))
    gaps = np.array([g for g, _ in measured])
    off = np.array([o for _, o in measured])
    bad = (np.abs(gaps) > tol) | (off > c.max_share)
    w = int(np.argmax(np.where(bad, np.abs(gaps) + off, -np.inf))) if bad.any() else int(np.argmax(np.abs(gaps)))
    t = float(s.times[idx[w]])

    def state(g: float, o: float) -> str:
        if not np.isfinite(g):
            return f"not over {c.support} at all"
        parts = []
        if g > tol:
            parts.append(f"floats {g:.4g} above {c.support}")
        elif g < -tol:
            parts.append(f"sinks {-g:.4g} into {c.support}")
        else:
            parts.append(f"rests on {c.support} (lowest point {g:+.4g})")
        if o > c.max_share:
            parts.append(f"{o:.1%} of it hangs off its edge")
        return ", ".join(parts)

    if not bad.any():
        return ConstraintResult(c.kind, c.describe(), True, float(np.abs(gaps).max()), tol, "units", worst_time=t,
                                message=f"ok: {state(gaps[w], off[w])} at every sampled time (tolerance {tol:.4g})")
    first = float(s.times[idx[int(np.argmax(bad))]])
    return ConstraintResult(c.kind, c.describe(), False, float(abs(gaps[w])), tol, "units", first_time=first,
                            worst_time=t, message=f"FAILED: at t={t:.2f} s it {state(gaps[w], off[w])} "
                                                  f"(tolerance {tol:.4g}); first failed at t={first:.2f} s")


def _check_no_overlap(c: NoOverlapConstraint, s: FieldSamples, context):
    if context is None:
        return _not_checked(c, "it needs the scene's layout (run it through the studio)")
    idx = s.in_window(*c.window(s.duration))
    try:
        found = [context.overlap(s.centers[i], c.others, c.ignore) for i in idx]
    except PvfxError as exc:
        return _not_checked(c, str(exc))
    shares = np.array([f.share for f in found])
    r = _series_result(c, c.describe(), s, idx, shares, c.max_share, "share", what="share of Gaussians inside others")
    if not r.passed:
        names = sorted({n for f in found if f.share > c.max_share for n in f.names})
        deepest = max(f.depth for f in found)
        r.message += f"; inside {', '.join(names)} (deepest {deepest:.4g} units)"
    return r


_CHECKS = {
    "floor": _check_floor,
    "stay_within": _check_stay_within,
    "return_to_rest": _check_return,
    "stationary": _check_stationary,
    "max_speed": _check_max_speed,
    "visible_at_end": _check_visible,
    "hidden_at_end": _check_visible,
    "ends_at": _check_ends_at,
}
_SCENE_CHECKS = {"stays_on": _check_stays_on, "no_overlap": _check_no_overlap}


def check_constraints(constraints, samples: FieldSamples, floor_z: float | None = None,
                      context=None, support_heights=None) -> list[ConstraintResult]:
    """One result per constraint. ``floor_z``: the scene's support height for floor constraints without one;
    ``context``: the scene's layout for the constraints that name other things (see the module doc);
    ``support_heights``: the support under each point at each sample at the default floor tolerance, where
    the caller already has it."""
    out = []
    for c in constraints:
        if c.kind == "floor":
            out.append(_check_floor(c, samples, floor_z, context, support_heights))
        elif c.kind in _SCENE_CHECKS:
            out.append(_SCENE_CHECKS[c.kind](c, samples, context))
        else:
            out.append(_CHECKS[c.kind](c, samples))
    return out


def constraint_times(constraints, duration: float) -> list[float]:
    """Times a check reads directly (window ends), so the sampler includes them."""
    ts = []
    for c in constraints:
        a, b = c.window(duration)
        ts += [a, b]
    return ts

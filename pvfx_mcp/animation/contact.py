"""Contact with the scene's supports, measured on sampled centres: what ends below a support, and where.

The support under a point at a sampled time is the highest support top under its
xy at or below where the point last was on or above its support (its rest height
at first): a point that was on the table top and is now under it passed through
it; one that slid under the table along the floor did not. ``layout.support_map``
gives the maps (the same ones field code lands on).
"""

from __future__ import annotations

import numpy as np


def support_series(centers: np.ndarray, rest_xyz: np.ndarray, smap, tolerance: float = 0.0) -> np.ndarray:
    """(T, M) the support height under each of M points at each of T samples (centres (T, M, 3)).

    The reference height is where the point last was on or above its support (its rest height at
    first): a point that went through the table top stays "under the table top" until it comes back
    above it, and one that slid under the table along the floor is on the floor. A point back where it
    rests (within ``tolerance``) is never under its support: a capture's base pokes a little into what
    it stands on, and an object that lifts off and lands back in place is where the capture had it."""
    centers = np.asarray(centers, np.float64)
    out = np.empty(centers.shape[:2])
    rest = np.asarray(rest_xyz, np.float64)
    ref = rest[:, 2].copy()
    for i in range(centers.shape[0]):
        z = centers[i, :, 2]
        out[i] = smap.height_under(centers[i], np.maximum(ref, z) if i == 0 else ref)
        at_rest = np.abs(centers[i] - rest).max(axis=1) <= tolerance
        out[i] = np.where(at_rest, np.minimum(out[i], z), out[i])
        above = z >= out[i] - tolerance
        ref = np.where(above, z, ref)
    return out


def contact_report(times, centers: np.ndarray, rest_xyz: np.ndarray, smap, tolerance: float,
                   heights: np.ndarray | None = None) -> dict:
    """How much of the selection (or of the live particles) is below the support under it, per sampled
    time: the worst share, when, how deep, and where (the support and the xy box of those points).
    ``heights``: ``support_series`` of these inputs, where the caller already has it."""
    centers = np.asarray(centers, np.float64)
    if smap is None or centers.size == 0:
        return {"checked": False, "why": "no supports found in this scene" if smap is None else "no points"}
    if heights is None:
        heights = support_series(centers, rest_xyz, smap, tolerance)
    depth = heights - centers[:, :, 2]
    below = depth > tolerance
    share = below.mean(axis=1)
    w = int(np.argmax(share))
    out = {"checked": True, "supports": list(smap.names), "tolerance": round(float(tolerance), 5),
           "below_share_max": round(float(share[w]), 4), "below_count_max": int(below.sum(axis=1).max()),
           "worst_time": round(float(times[w]), 3),
           "below_share_end": round(float(share[-1]), 4), "deepest": round(float(max(depth.max(), 0.0)), 5)}
    if below[w].any():
        pts = centers[w][below[w]]
        levels = smap.level_under(pts, pts[:, 2] + depth[w][below[w]] + 1e-6)
        named = [smap.names[i] for i in levels if i >= 0]
        out["where"] = {"support": max(set(named), key=named.count) if named else "the scene's bottom",
                        "xy_min": [round(float(v), 4) for v in pts[:, :2].min(axis=0)],
                        "xy_max": [round(float(v), 4) for v in pts[:, :2].max(axis=0)]}
    return out


def contact_line(report: dict, unit: str = "units") -> str:
    if not report.get("checked"):
        return ""
    if report["below_share_max"] <= 0:
        return f"contact: nothing passes through a support ({', '.join(report['supports'])})"
    where = report.get("where", {})
    return (f"contact: {report['below_share_max']:.1%} of the {report.get('of', 'points')} below the support "
            f"under them at t={report['worst_time']:.2f} s (under {where.get('support', '?')}, xy {where.get('xy_min')} to "
            f"{where.get('xy_max')}; deepest {report['deepest']:.4g} {unit}); {report['below_share_end']:.1%} at the end")


def particle_contact(times, frames: list[dict], smap, tolerance: float, dead: float = 1.0 / 255.0) -> dict:
    """contact_report for an emitter's live particles: a particle's support is judged from where it was
    born (its first live sample) on, like a point's from its rest pose; dead ones do not count."""
    if smap is None or not frames:
        return {"checked": False, "why": "no supports found in this scene" if smap is None else "no samples"}
    ref = np.full(len(frames[0]["particle_opacities"]), np.nan)
    worst = (0.0, 0, 0.0)  # share, sample, deepest
    shares, where = [], None
    for i, f in enumerate(frames):
        c = np.asarray(f["particle_centers"], np.float64)
        live = np.asarray(f["particle_opacities"]) > dead
        z = c[:, 2]
        r = np.where(np.isnan(ref), z, ref)
        h = smap.height_under(c, r)
        depth = np.where(live, h - z, -np.inf)
        below = depth > tolerance
        share = float(below.sum() / max(int(live.sum()), 1))
        shares.append(share)
        if share > worst[0]:
            worst = (share, i, float(depth[below].max()))
            pts = c[below]
            levels = smap.level_under(pts, h[below] + 1e-6)
            named = [smap.names[j] for j in levels if j >= 0]
            where = {"support": max(set(named), key=named.count) if named else "the scene's bottom",
                     "xy_min": [round(float(v), 4) for v in pts[:, :2].min(axis=0)],
                     "xy_max": [round(float(v), 4) for v in pts[:, :2].max(axis=0)]}
        above = live & (z >= h - tolerance)
        ref = np.where(above, z, np.where(live & np.isnan(ref), z, ref))
    out = {"checked": True, "supports": list(smap.names), "tolerance": round(float(tolerance), 5),
           "below_share_max": round(worst[0], 4), "worst_time": round(float(times[worst[1]]), 3),
           "below_share_end": round(shares[-1], 4), "deepest": round(max(worst[2], 0.0), 5), "of": "live particles"}
    if where is not None:
        out["where"] = where
    return out

"""Numbers a model can check, per phase and overall, from the field results at sampled times.

Per window (each phase, then the whole clip), from the samples inside it:
- centres: centroid at start/end, centroid path length and speed (scene
  units/s, between consecutive samples), bounding box at the window's end,
  distance of the points from their rest centres (mean and max, at the end and
  the max over the window), points below the floor (z < floor - tolerance,
  floor = the caller's ``floor_z`` (scene support height) else the selection's
  lowest rest z; tolerance 1% of the largest extent);
- colours: mean colour at the end and how far colours are from rest (mean abs
  difference over channels);
- opacities: mean opacity start/end/min and the share of Gaussians visible
  (opacity >= 0.05).
Plus the plan's constraint results and the flicker report.

``summarise_samples`` is the pure-array core; ``compute_diagnostics`` runs a
program through the executor first.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pvfx_mcp.executor.budget import FieldBudgetExceeded
from pvfx_mcp.scene.units import format_metres

from .constraints import FLOOR_TOL_REL, ConstraintResult, centroid_speeds, check_constraints, constraint_times
from .flicker import AttributeFlicker, measure_flicker
from .key_times import key_times as pick_key_times
from .sampling import MAX_POINTS, VISIBLE_ALPHA, FieldSamples, evaluate_samples, sample_times, subsample_index


def _r(x, nd=3):
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_r(v, nd) for v in np.asarray(x).tolist()]
    return round(float(x), nd)


def window_stats(s: FieldSamples, idx: np.ndarray, floor, floor_tol: float) -> dict:
    """Statistics over the samples idx (sorted by time); see module doc.

    ``floor``: one height, or (T, M) support heights under each point at each sample (contact.support_series).
    """
    if not len(idx):
        return {"samples": 0}
    i0, i1 = int(idx[0]), int(idx[-1])
    rest_centroid = s.rest_xyz.mean(axis=0)
    cen = s.centers[idx].mean(axis=1)  # (k, 3)
    speeds, _ = centroid_speeds(s, idx)
    disp = np.linalg.norm(s.centers[idx] - s.rest_xyz[None], axis=2)  # (k, M)
    disp_mean = disp.mean(axis=1)  # (k,): a loop ends at rest, so the end alone says nothing moved
    peak = int(np.argmax(disp_mean))
    ref = floor[idx] if np.ndim(floor) == 2 else floor
    below = (s.centers[idx, :, 2] < ref - floor_tol).sum(axis=1)
    col_dev = np.abs(s.colors[idx] - s.rest_rgb[None]).mean(axis=2).mean(axis=1)
    op_mean = s.opacities[idx].mean(axis=1)
    vis = (s.opacities[idx] >= VISIBLE_ALPHA).mean(axis=1)
    end_pts = s.centers[i1]
    return {
        "samples": int(len(idx)),
        "centers": {
            "centroid_start": _r(cen[0]),
            "centroid_end": _r(cen[-1]),
            "centroid_shift_from_rest_end": _r(cen[-1] - rest_centroid),
            "centroid_path_length": _r(float(np.linalg.norm(np.diff(cen, axis=0), axis=1).sum()) if len(cen) > 1 else 0.0),
            "centroid_speed_mean": _r(speeds.mean() if len(speeds) else 0.0),
            "centroid_speed_max": _r(speeds.max() if len(speeds) else 0.0),
            "bbox_end_min": _r(end_pts.min(axis=0)),
            "bbox_end_max": _r(end_pts.max(axis=0)),
            "moved_from_rest_mean_end": _r(disp[-1].mean()),
            "moved_from_rest_mean_peak": _r(disp_mean[peak]),
            "moved_from_rest_peak_time": _r(s.times[idx[peak]]),
            "moved_from_rest_max_end": _r(disp[-1].max()),
            "moved_from_rest_max": _r(disp.max()),
            "below_floor_max": int(below.max()),
            "below_floor_first_time": _r(s.times[idx[int(np.argmax(below > 0))]]) if (below > 0).any() else None,
        },
        "colors": {
            "mean_start": _r(s.colors[i0].mean(axis=0)),
            "mean_end": _r(s.colors[i1].mean(axis=0)),
            "change_from_rest_end": _r(col_dev[-1]),
            "change_from_rest_max": _r(col_dev.max()),
            "change_from_rest_peak_time": _r(s.times[idx[int(np.argmax(col_dev))]]),
        },
        "opacities": {
            "mean_start": _r(op_mean[0]),
            "mean_end": _r(op_mean[-1]),
            "mean_min": _r(op_mean.min()),
            "visible_share_start": _r(vis[0]),
            "visible_share_end": _r(vis[-1]),
            "visible_share_min": _r(vis.min()),
        },
    }


@dataclass
class Diagnostics:
    duration: float
    n_points: int  # Gaussians the statistics are computed on
    n_selected: int
    floor_z: float
    changed: tuple[str, ...]
    overall: dict
    phases: list[dict] = field(default_factory=list)  # {"index", "start", "end", "title", **window_stats}
    constraints: list[ConstraintResult] = field(default_factory=list)
    flicker: dict[str, AttributeFlicker] = field(default_factory=dict)
    skipped_times: tuple[float, ...] = ()  # the call's field-time budget ran out before these (see sampling)
    flicker_skipped: bool = False  # ... or before the flicker check
    evaluated_times: tuple[float, ...] = ()
    key_times: tuple[float, ...] = ()  # where it changes most, most informative first (``key_times``)
    contact: dict = field(default_factory=dict)  # animation.contact.contact_report where the scene has supports

    @property
    def ok(self) -> bool:
        return all(c.passed for c in self.constraints) and not any(f.flagged for f in self.flicker.values())

    def to_dict(self) -> dict:
        return {
            "duration": self.duration,
            "n_points": self.n_points,
            "n_selected": self.n_selected,
            "floor_z": _r(self.floor_z, 4),
            "visible_alpha": VISIBLE_ALPHA,
            "changed": list(self.changed),
            "overall": self.overall,
            "phases": self.phases,
            "constraints": [c.to_dict() for c in self.constraints],
            "flicker": {k: v.to_dict() for k, v in self.flicker.items()},
            "ok": self.ok,
            "key_times": list(self.key_times),
            **({"contact": self.contact} if self.contact else {}),
            "partial": bool(self.skipped_times) or self.flicker_skipped,
            "skipped_times": [round(t, 3) for t in self.skipped_times],
            **({"evaluated_times": [round(t, 3) for t in self.evaluated_times], "flicker_checked": False}
               if self.skipped_times or self.flicker_skipped else {}),
        }

    def summary(self, unit_m: float | None = None) -> str:
        """A few lines per phase, numbers rounded, for a model to read.

        ``unit_m`` (metres per scene unit, when the scene's real size was stated) adds metric lengths
        and speeds beside the scene-unit ones."""
        def fmt(v):
            return "(" + ", ".join(f"{x:.2f}" for x in v) + ")"

        def length(v: float) -> str:
            return f"{v:.3f}" + (f" ({format_metres(v * unit_m)})" if unit_m else "")

        def speeds(mean: float, top: float) -> str:
            text = f"speed mean {mean:.3f} max {top:.3f} u/s"
            return text + (f" ({format_metres(mean * unit_m)}/s, {format_metres(top * unit_m)}/s)" if unit_m else "")

        def block(name: str, st: dict) -> list[str]:
            if not st.get("samples"):
                return [f"{name}: no samples"]
            c, col, op = st["centers"], st["colors"], st["opacities"]
            lines = [f"{name}:"]
            if "centers" in self.changed:
                lines.append(
                    f"  centres: centroid {fmt(c['centroid_start'])} -> {fmt(c['centroid_end'])}, path {length(c['centroid_path_length'])},"
                    f" {speeds(c['centroid_speed_mean'], c['centroid_speed_max'])};"
                    f" points moved mean {length(c['moved_from_rest_mean_end'])} at the end,"
                    f" peak mean {length(c['moved_from_rest_mean_peak'])} at t={c['moved_from_rest_peak_time']:g} s,"
                    f" max {length(c['moved_from_rest_max'])};"
                    f" bbox end {fmt(c['bbox_end_min'])}..{fmt(c['bbox_end_max'])}"
                )
                if c["below_floor_max"]:
                    lines.append(f"  BELOW FLOOR: up to {c['below_floor_max']} points (from t={c['below_floor_first_time']} s)")
            if "colors" in self.changed:
                lines.append(
                    f"  colours: mean {fmt(col['mean_start'])} -> {fmt(col['mean_end'])}, change from rest end {col['change_from_rest_end']:.3f} max {col['change_from_rest_max']:.3f} (t={col['change_from_rest_peak_time']:g} s)"
                )
            if "opacities" in self.changed:
                lines.append(
                    f"  opacity: mean {op['mean_start']:.2f} -> {op['mean_end']:.2f} (min {op['mean_min']:.2f}),"
                    f" visible {op['visible_share_start']:.0%} -> {op['visible_share_end']:.0%} (min {op['visible_share_min']:.0%})"
                )
            return lines

        out = [f"{self.n_selected} Gaussians selected (statistics on {self.n_points}), {self.duration:g} s, "
               f"fields: {', '.join(self.changed) or 'none changed anything'}; floor z={self.floor_z:.3f}"]
        if self.skipped_times:
            out.append(f"PARTIAL: the call's field-time budget ran out; {len(self.skipped_times)} sample times not "
                       f"evaluated ({', '.join(f'{t:g}' for t in self.skipped_times[:12])}"
                       f"{', ...' if len(self.skipped_times) > 12 else ''}), flicker not checked")
        elif self.flicker_skipped:
            out.append("PARTIAL: the call's field-time budget ran out before the flicker check")
        if unit_m:
            out.append(f"scale: 1 scene unit = {format_metres(unit_m)} (lengths below in units, metres in brackets)")
        for p in self.phases:
            out += block(f"phase {p['index']} {p['start']:g}-{p['end']:g} s '{p['title']}'", p)
        out += block("overall", self.overall)
        if self.key_times:
            out.append("key times (most unlike rest and each other; render_snapshots' default): "
                       + ", ".join(f"{t:g}" for t in sorted(self.key_times)) + " s")
        for c in self.constraints:
            out.append(f"constraint {c.kind} [{c.description}]: {c.message}")
        if self.contact:
            from .contact import contact_line

            line = contact_line(self.contact)
            if line:
                out.append(line)
        for f in self.flicker.values():
            if f.flagged:
                ts = ", ".join(f"{t:.2f}" for t in f.times[:6])
                out.append(f"FLICKER in {f.attribute}: {f.score:.0%} of points jump between frames (t = {ts} s); "
                           "use ctx.rng or a fixed seeded_rng key for per-point randomness, not one keyed on the frame or t")
            else:
                out.append(f"flicker {f.attribute}: none")
        return "\n".join(out)


def summarise_samples(s: FieldSamples, plan=None, floor_z: float | None = None, n_selected: int | None = None,
                      flicker: dict | None = None, context=None) -> Diagnostics:
    """Diagnostics from sampled arrays (no executor)."""
    floor = float(floor_z) if floor_z is not None else (float(s.rest_xyz[:, 2].min()) if len(s.rest_xyz) else 0.0)
    tol = FLOOR_TOL_REL * s.scale
    smap = getattr(context, "support_map", None)
    under, heights = floor, None
    if smap is not None and len(s.times) and s.centers.size:  # "below floor" = below the support under each point
        from .contact import support_series

        under = heights = support_series(s.centers, s.rest_xyz, smap, tol)  # shared by the checks below
    phases = []
    if plan is not None:
        for i, p in enumerate(plan.phases, 1):
            phases.append({"index": i, "start": p.start, "end": p.end, "title": p.title,
                           **window_stats(s, s.in_window(p.start, p.end), under, tol)})
    overall = window_stats(s, np.arange(len(s.times)), under, tol)
    results = (check_constraints(plan.constraints, s, floor_z=floor_z, context=context, support_heights=heights)
               if plan is not None and len(s.times) else [])
    contact = {}
    if smap is not None and "centers" in s.changed and len(s.times):
        from .contact import contact_report

        contact = contact_report(s.times, s.centers, s.rest_xyz, smap, tol, heights=heights)
    return Diagnostics(
        duration=s.duration, n_points=len(s.rest_xyz), n_selected=len(s.rest_xyz) if n_selected is None else n_selected,
        floor_z=floor, changed=s.changed, overall=overall, phases=phases, constraints=results, flicker=flicker or {},
        skipped_times=s.skipped_times, evaluated_times=tuple(float(t) for t in s.times), contact=contact,
        key_times=tuple(pick_key_times(s, plan.phases if plan is not None else ())),
    )


def compute_diagnostics(
    cloud, mask, program, executor, plan, seed: int, duration: float | None = None, floor_z: float | None = None,
    max_points: int = MAX_POINTS, flicker: bool = True, context=None,
) -> Diagnostics:
    """Run ``program`` on the selection at sampled times and summarise (see module doc).

    ``duration`` defaults to the plan's; ``floor_z`` is the scene's support height if known;
    ``context`` is the scene's layout for constraints naming other things (``stays_on``, ``no_overlap``).
    """
    from .apply import frozen_inputs, selection_index

    if duration is None:
        if plan is None:
            raise ValueError("give a plan or a duration")
        duration = plan.duration
    idx = selection_index(mask, cloud.n)
    sub = idx[subsample_index(len(idx), max_points)]
    part = cloud.subset(sub)
    xyz, rgb, alpha = frozen_inputs(part)
    extra = constraint_times(plan.constraints, duration) if plan is not None else []
    times = sample_times(duration, plan.phases if plan is not None else None, extra=extra)
    bounds = [0.0, duration, *(p.end for p in plan.phases)] if plan is not None else [0.0, duration]
    samples = evaluate_samples(program, executor, xyz, rgb, alpha, times, duration, seed, key_times=[*bounds, *extra])
    fl, flicker_skipped = {}, flicker and samples.partial
    if flicker and not samples.partial:
        try:
            fl = measure_flicker(program, executor, xyz, rgb, alpha, duration, seed)
        except FieldBudgetExceeded:  # the call's field-time budget ran out here: flicker not measured
            flicker_skipped = True
    out = summarise_samples(samples, plan, floor_z=floor_z, n_selected=len(idx), flicker=fl, context=context)
    out.flicker_skipped = flicker_skipped
    return out

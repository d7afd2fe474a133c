"""Numbers about scenes and selections, rounded for a model to read."""

from __future__ import annotations

from typing import Any

import numpy as np

from pvfx_mcp.scene import GaussianCloud, Scene
from pvfx_mcp.scene.units import format_metres
from pvfx_mcp.view.words import CAMERA_SIDE, view_description

OVERVIEW_VIEWS = ("front", "front-left", "top")


def r(x: Any, nd: int = 4) -> Any:
    """Round scalars and arrays to nd decimals, as plain Python (JSON-ready)."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        return round(float(a), nd)
    return [round(float(v), nd) for v in a.ravel()]


def box_facts(means: np.ndarray) -> dict[str, Any]:
    if len(means) == 0:
        return {"count": 0}
    lo, hi = means.min(axis=0), means.max(axis=0)
    return {
        "count": int(len(means)),
        "bbox_min": r(lo),
        "bbox_max": r(hi),
        "center": r((lo + hi) / 2),
        "extent": r(hi - lo),
        "centroid": r(means.mean(axis=0)),
    }


def scene_facts(scene: Scene, unit_m: float | None = None, scale_note: str = "") -> dict[str, Any]:
    cloud = scene.cloud
    frame = scene.frame
    facts = {
        "count": cloud.n,
        "sh_degree": cloud.sh_degree,
        "frame": "canonical: +z up, +x forward, +y left, scene units",
        "up_axis_in_file": frame.up_axis,
        "forward_axis_in_file": frame.forward_axis,
        "up_detection": up_detection_facts(scene),
    }
    facts.update({k: v for k, v in box_facts(cloud.means).items() if k != "count"})
    facts["scale"] = scale_facts(scene, unit_m, scale_note)
    if scene.labels is not None:
        names = scene.label_names or {}
        ids, counts = np.unique(scene.labels, return_counts=True)
        facts["labels"] = {names.get(int(i), str(int(i))): int(c) for i, c in zip(ids, counts)}
    if scene.load_notes:
        facts["load_notes"] = list(scene.load_notes)  # format read, dirty data dropped or clamped
    return facts


def up_detection_facts(scene: Scene) -> dict[str, Any]:
    frame = scene.frame
    out: dict[str, Any] = {"method": frame.method, "confidence": r(frame.confidence, 2)}
    found = frame.detection
    if found is not None:
        out["why"] = found.cue
        alternatives = {c.axis: r(c.probability, 2) for c in found.likely()[1:]}
        if alternatives:
            out["alternatives"] = alternatives
        if found.notes:
            out["notes"] = list(found.notes)
    return out


def robust_height(scene: Scene) -> float:
    """The scene's height in scene units, ignoring a few stray Gaussians (what "it is 40 cm tall" means)."""
    z = scene.cloud.means[:, 2]
    if len(z) < 200:
        return float(z.max() - z.min()) if len(z) else 0.0
    lo, hi = np.percentile(z, [0.5, 99.5])
    return float(hi - lo)


def scale_facts(scene: Scene, unit_m: float | None, scale_note: str = "") -> dict[str, Any]:
    if unit_m is None:
        return {"unit_m": None, "note": "real size unknown: lengths are in scene units. If the user says how big "
                                        "something is, call load_scene again with height_m (the scene's height in "
                                        "metres) or unit_m (metres per unit) to get metres as well"}
    height = robust_height(scene)
    means = scene.cloud.means
    robust = np.ptp(np.percentile(means, [0.5, 99.5], axis=0), axis=0) if len(means) >= 200 else np.ptp(means, axis=0)
    return {"unit_m": r(unit_m, 6), "stated": scale_note,
            "height": f"{height:.4g} units = {format_metres(height * unit_m)}",
            "extent_m": r(robust * unit_m, 4), "extent_m_is": "robust (0.5-99.5 percentile) size along x, y, z"}


def orientation_guidance(scene: Scene, views=OVERVIEW_VIEWS) -> dict[str, Any]:
    """What the load result tells the model about which way is up and which way the object faces."""
    frame = scene.frame
    found = frame.detection
    out: dict[str, Any] = {}
    if found is not None and found.low_confidence:
        alternatives = [c for c in found.likely() if c.axis != found.axis]
        alt = ", ".join(f"up='{c.axis}' {c.probability:.0%}" for c in alternatives) or "none likely"
        out["warning"] = (
            f"UP IS UNCERTAIN: detected up='{found.axis}' with only {found.confidence:.0%} confidence ({alt}). "
            "The scene may be lying on its side or upside down. Look at the 'candidate up axes' image: each "
            "panel stands the scene on a different file axis. If the overview is not upright, call load_scene "
            "again with the same path and up= set to the label of the panel that stands upright (or the axis the "
            "user names), before selecting or animating: views and field code take +z as up.")
    others = {v: frame.file_axis_of(CAMERA_SIDE[v]) for v in ("left", "back", "right")}
    out["facing"] = {
        "forward_axis_in_file": frame.forward_axis,
        "stated": frame.forward_stated,
        "front_view_shows": f"the side the file's {frame.forward_axis} axis points to (canonical +x)",
        "to_make_front": others,
        "how": "if the object's face or front is seen from another view (render_snapshots views=left/back/right), "
               "call load_scene again with forward= that view's value here, so +x is the object's front",
    }
    out["views"] = {v: view_description(v) for v in views}
    return out
def selection_facts(cloud: GaussianCloud, mask: np.ndarray, unit_m: float | None = None) -> dict[str, Any]:
    sel = cloud.means[mask]
    facts = box_facts(sel)
    if unit_m is not None and len(sel):
        facts["extent_m"] = r((sel.max(axis=0) - sel.min(axis=0)) * unit_m, 4)
    facts["fraction_of_scene"] = r(mask.mean() if len(mask) else 0.0, 4)
    if len(sel):
        rgb = cloud.base_rgb()[mask]
        facts["mean_color"] = r(rgb.mean(axis=0), 3)
        facts["mean_opacity"] = r(cloud.opacities[mask].mean(), 3)
        facts["floor_z"] = r(sel[:, 2].min())
    return facts

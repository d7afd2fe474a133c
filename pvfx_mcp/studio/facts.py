"""Numbers about scenes and selections, rounded for a model to read."""

from __future__ import annotations

from typing import Any

import numpy as np

from pvfx_mcp.scene import GaussianCloud, Scene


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


def scene_facts(scene: Scene) -> dict[str, Any]:
    cloud = scene.cloud
    frame = scene.frame
    facts = {
        "count": cloud.n,
        "sh_degree": cloud.sh_degree,
        "frame": "canonical: +z up, +x forward, +y left, scene units",
        "up_axis_in_file": frame.up_axis,
        "up_detection": {"method": frame.method, "confidence": r(frame.confidence, 2)},
    }
    facts.update({k: v for k, v in box_facts(cloud.means).items() if k != "count"})
    if scene.labels is not None:
        names = scene.label_names or {}
        ids, counts = np.unique(scene.labels, return_counts=True)
        facts["labels"] = {names.get(int(i), str(int(i))): int(c) for i, c in zip(ids, counts)}
    if scene.load_notes:
        facts["load_notes"] = list(scene.load_notes)  # format read, dirty data dropped or clamped
    return facts


def selection_facts(cloud: GaussianCloud, mask: np.ndarray) -> dict[str, Any]:
    sel = cloud.means[mask]
    facts = box_facts(sel)
    facts["fraction_of_scene"] = r(mask.mean() if len(mask) else 0.0, 4)
    if len(sel):
        rgb = cloud.base_rgb()[mask]
        facts["mean_color"] = r(rgb.mean(axis=0), 3)
        facts["mean_opacity"] = r(cloud.opacities[mask].mean(), 3)
        facts["floor_z"] = r(sel[:, 2].min())
    return facts

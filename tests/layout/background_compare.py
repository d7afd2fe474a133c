"""The issue's measure of background completion on the built-in scene (shared by the test and the benchmark).

An object leaves (the bulldozer drives off, the others are lifted away); the final frame, drawn through the
animation's timeline, is compared with the scene generated without that object (``generate_tabletop(
without=...)``, its contact shadow left out too) in the support region: the pixels of the default views
where the object or its shadow made the scene differ from the reference, less where the moved object itself
is drawn. Numbers: mean CIEDE2000 and the largest cluster of pixels above 10.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from scipy import ndimage

from pvfx_mcp.imaging.colour_difference import ciede2000, srgb_to_lab
from pvfx_mcp.scene.default_scene import generate_tabletop
from pvfx_mcp.studio import Studio
from pvfx_mcp.view import cloud_image
from pvfx_mcp.view.framing import robust_bounds, view_camera
from pvfx_mcp.workspace import AllowedRoots, Workspace

VIEWS = ("front", "front-left", "top")  # the overview's default views
LEAVE = {  # how each object leaves: driven off along -y, or lifted away
    "bulldozer": "out[:, 1] -= 2.0 * smoothstep(0.0, 3.0, t)",
    "vase": "out[:, 2] += 2.0 * smoothstep(0.0, 3.0, t)",
    "mug": "out[:, 2] += 2.0 * smoothstep(0.0, 3.0, t)",
    "ball": "out[:, 2] += 2.0 * smoothstep(0.0, 3.0, t)",
}
PHASES = [{"start": 0.0, "end": 3.0, "title": "leave", "centers": "leave its place"},
          {"start": 3.0, "end": 4.0, "title": "gone", "centers": "stay away"}]


def measure(name: str, size: int = 320, background: str = "auto", save_dir: Path | None = None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        st = Studio(Workspace(Path(tmp) / "ws"), policy=AllowedRoots.of([Path(tmp)]))
        try:
            return _measure(st, name, size, background, save_dir)
        finally:
            st.close()


def _measure(st, name, size, background, save_dir):
    scene_id = st.load_scene("tabletop", overview=False)[0]["scene_id"]
    labels_of = st.scene(scene_id).label_names
    sel = st.select(scene_id, label=name, preview=False)[0]["selection_id"]
    if name == "vase":  # the plant stands in the vase: they leave together
        sel = st.select(scene_id, label="plant", op="union", base=sel, preview=False)[0]["selection_id"]
    anim = st.propose_phases(scene_id, f"the {name} leaves", duration=4.0, phases=PHASES, selection_id=sel,
                             background=background)["animation_id"]
    code = f"def centers(t, xyz, ctx):\n    out = xyz.copy()\n    {LEAVE[name]}\n    return out\n"
    out = st.set_field(anim, code)
    a = st.animation(anim)
    ver = a.hypothesis("A").current_version()
    final = st.timeline(a, ver).frames([4.0])[0]
    scene = st.scene(scene_id)
    gone = [k for k, v in labels_of.items() if v in (name, "plant" if name == "vase" else name)]
    reference = generate_tabletop(0, without=name)
    if name == "vase":
        reference = reference.subset(np.flatnonzero(reference.extra["label"] != 3))
    moved = final.subset(np.flatnonzero(np.isin(final.extra.get("label", np.zeros(final.n)), gone)))
    lo, hi = robust_bounds(scene.cloud.means)
    stats = []
    for v in VIEWS:
        cam = view_camera(v, lo, hi, size)
        rest, ref, fin = (cloud_image(c, cam) for c in (scene.cloud, reference, final))
        obj_alpha = _alpha(moved, cam)
        lab_ref = srgb_to_lab(ref)
        region = (ciede2000(srgb_to_lab(rest), lab_ref) > 2.0) & (obj_alpha < 0.02)
        de = ciede2000(srgb_to_lab(fin), lab_ref)
        big, n = ndimage.label(region & (de > 10))
        cluster = int(np.bincount(big.ravel())[1:].max()) if n else 0
        stats.append({"view": v, "pixels": int(region.sum()), "mean": float(de[region].mean()) if region.any()
                      else 0.0, "cluster": cluster})
        if save_dir is not None:
            from PIL import Image

            Image.fromarray(np.concatenate([rest, fin, ref], axis=1)).save(save_dir / f"bg_{name}_{v}_{background}.png")
    px = sum(s["pixels"] for s in stats)
    return {"object": name, "background": out.get("background"), "pixels": px,
            "mean_de2000": sum(s["mean"] * s["pixels"] for s in stats) / max(px, 1),
            "largest_cluster_px": max(s["cluster"] for s in stats), "views": stats}


def _alpha(cloud, cam) -> np.ndarray:
    from pvfx_mcp.view.canvas import render_gaussians

    if cloud.n == 0:
        return np.zeros((cam.height, cam.width))
    out = render_gaussians(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh, cam)
    return out.alpha.cpu().numpy()

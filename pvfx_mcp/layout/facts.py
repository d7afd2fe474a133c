"""Scene layout facts for a model: supports, the free space under them, and each object's place.

``layout_facts(layout, entities)`` returns JSON-ready numbers (scene units,
canonical frame: +z up, +x front, +y left):

* supports: top height, underside, extent and area of the top, what each stands on, and the
  parts hanging under it (legs reaching the surface below, aprons that do not);
* free space: for each support with a surface below it, the room between (its height, the
  largest boxes clear of legs and objects, and what blocks it);
* objects: footprint, height, what each rests on (on / in), what rests on it, and its nearest
  neighbours with the gap between them and the direction (canonical, and relative to the
  object's own forward when it has one).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import label as label_components
from scipy.spatial import cKDTree

from pvfx_mcp.layout.contacts import compass, contact_tolerance, resting_contacts
from pvfx_mcp.layout.entities import Entity
from pvfx_mcp.layout.obstacles import Obstacles
from pvfx_mcp.layout.scene_layout import SceneLayout

NEIGHBOURS = 5
GAP_SAMPLE = 3000  # points per object when measuring gaps


def _r(v, nd: int = 4):
    a = np.asarray(v, np.float64)
    return round(float(a), nd) if a.ndim == 0 else [round(float(x), nd) for x in a.ravel()]


def layout_facts(layout: SceneLayout, entities: list[Entity]) -> dict:
    contacts = resting_contacts(layout, entities)
    supports = [_support_facts(layout, e, contacts) for e in entities if e.kind == "support"]
    free = [f for e in entities if e.kind == "support" for f in [_free_space(layout, entities, e, contacts)] if f]
    objects = _object_facts(layout, entities, contacts)
    return {
        "frame": "canonical: +z up, +x front (toward the front camera), +y left (on the right of the front view); "
                 "scene units",
        "grid_cell": _r(layout.grid.cell),
        "supports": supports,
        "free_space": free,
        "objects": objects,
        "how_to_name": "select_gaussians(scene_id, candidate=N or support=N, name='vase', forward=[x, y, z]) names "
                       "a part; every tool then accepts the name",
    }


def _contact_dict(c) -> dict | None:
    if c.surface is None:
        return None
    return {"name": c.surface.name, "relation": c.relation, "height": _r(c.height), "gap": _r(c.gap)}


# ------------------------------------------------------------------------------------------ supports


def _support_facts(layout: SceneLayout, e: Entity, contacts) -> dict:
    part = layout.parts[e.parts[0]]
    grid = layout.grid
    box = grid.box_of(part.top_footprint)
    centre = (np.asarray(box[0]) + np.asarray(box[1])) / 2 if box else layout.means[e.mask, :2].mean(axis=0)
    top = float(part.top_at(centre))
    a, b, _ = part.plane
    normal = np.array([-a, -b, 1.0]) / np.linalg.norm([-a, -b, 1.0])
    out = {"name": e.name, "part": part.key, "selection_id": e.selection_id, "height": _r(top),
           "underside": _r(top + part.underside), "thickness": _r(-part.underside), "normal": _r(normal),
           "top_min": _r(box[0]) if box else None, "top_max": _r(box[1]) if box else None,
           "top_area": _r(part.top_footprint.sum() * grid.cell ** 2),
           "stands_on": _contact_dict(contacts[e.name])}
    below = contacts[e.name]
    out["hanging"] = _hanging(layout, part, below.height if below.surface is not None else None)
    return out


def _hanging(layout: SceneLayout, part, floor: float | None) -> list[dict]:
    """Pieces of a support under its slab: legs (reaching the surface below) and aprons (not)."""
    grid = layout.grid
    tol = contact_tolerance(layout)
    pts = layout.means[part.solid]
    if not len(pts):
        return []
    under = pts[pts[:, 2] < part.top_at(pts[:, :2]) + part.underside - tol]
    if not len(under):
        return []
    ix, iy, inside = grid.cells_of(under[:, :2])
    flat = ix * grid.shape[1] + iy
    lo = np.full(grid.size, np.inf)
    hi = np.full(grid.size, -np.inf)
    np.minimum.at(lo, flat[inside], under[inside, 2])
    np.maximum.at(hi, flat[inside], under[inside, 2])
    lo, hi = lo.reshape(grid.shape), hi.reshape(grid.shape)
    occ = np.isfinite(lo)
    reaches = occ & (lo <= (floor if floor is not None else -np.inf) + 2 * tol)
    out = []
    for kind, cells in (("leg", reaches), ("apron", occ & ~reaches)):
        comps, n = label_components(cells, structure=np.ones((3, 3), bool))
        for k in range(1, n + 1):
            m = comps == k
            if m.sum() < 2:
                continue
            bmin, bmax = grid.box_of(m)
            out.append({"kind": kind, "xy_min": _r(bmin), "xy_max": _r(bmax),
                        "z": [_r(lo[m].min()), _r(hi[m].max())]})
    return out


def _free_space(layout: SceneLayout, entities, e: Entity, contacts) -> dict | None:
    """The room between a support's underside and the surface below it."""
    below = contacts[e.name]
    if below.surface is None or below.surface.kind != "support":
        return None
    part = layout.parts[e.parts[0]]
    grid = layout.grid
    region = part.top_footprint
    if not region.any():
        return None
    floor = below.height
    gx, gy = grid.cell_xy()
    underside = part.top_at(np.stack([gx, gy], axis=-1)) + part.underside
    room = float(np.median(underside[region]) - floor)
    obstacles = Obstacles.around(layout, entities, None)
    # Clear height per cell: from the floor up to the lowest thing above it (legs: none).
    clear = np.where(region, underside - floor, 0.0)
    tol = contact_tolerance(layout)
    blockers: dict[str, dict] = {}
    for k, name, c in zip(obstacles.parts, obstacles.names, obstacles.cols):
        if k in below.surface.parts:
            continue
        lo, hi = c.full(grid.shape)
        rises = region & np.isfinite(lo) & (hi > floor + tol) & (lo < underside - tol)
        if not rises.any():
            continue
        clear = np.where(rises, np.minimum(clear, np.maximum(lo - floor, 0.0)), clear)
        if k in e.parts:
            continue  # the support's own legs and aprons are listed with the support
        bmin, bmax = grid.box_of(rises)
        blockers[name] = {"name": name, "xy_min": _r(bmin), "xy_max": _r(bmax),
                          "z": [_r(max(float(lo[rises].min()), floor)), _r(float(hi[rises].max()))]}
    legs = [h for h in _hanging(layout, part, floor) if h["kind"] == "leg"]
    aprons = [h for h in _hanging(layout, part, floor) if h["kind"] == "apron"]
    heights = sorted({round(float(room), 4), *(round(float(a["z"][0] - floor), 4) for a in aprons)}, reverse=True)
    boxes = []
    for h in heights:
        rect = _largest_rectangle(region & (clear >= h - tol))
        if rect is None:
            continue
        (i0, j0), (i1, j1) = rect
        lo_xy = grid.origin + np.array([i0, j0]) * grid.cell
        hi_xy = grid.origin + np.array([i1 + 1, j1 + 1]) * grid.cell
        boxes.append({"min": _r([lo_xy[0], lo_xy[1], floor]), "max": _r([hi_xy[0], hi_xy[1], floor + h]),
                      "height": _r(h)})
    bmin, bmax = grid.box_of(region)
    return {"under": e.name, "above": below.surface.name, "z": [_r(floor), _r(floor + room)], "height": _r(room),
            "xy_min": _r(bmin), "xy_max": _r(bmax),
            "clear_boxes": boxes,
            "blocked_by_legs": [{"xy_min": g["xy_min"], "xy_max": g["xy_max"]} for g in legs],
            "lowered_by": [{"kind": a["kind"], "xy_min": a["xy_min"], "xy_max": a["xy_max"],
                            "clear_height": _r(a["z"][0] - floor)} for a in aprons],
            "objects_in_it": list(blockers.values())}


def _largest_rectangle(mask: np.ndarray):
    """The largest all-True axis-aligned rectangle of a boolean grid: ((i0, j0), (i1, j1)) inclusive."""
    if not mask.any():
        return None
    ii, jj = np.nonzero(mask)
    sub = mask[ii.min():ii.max() + 1, jj.min():jj.max() + 1]
    best, best_rect = 0, None
    width = sub.shape[1]
    heights = np.zeros(width, np.int64)
    for i in range(sub.shape[0]):
        heights = np.where(sub[i], heights + 1, 0)
        stack: list[int] = []  # histogram method: columns of increasing height
        for j in range(width + 1):
            h = heights[j] if j < width else 0
            while stack and heights[stack[-1]] >= h:
                top = stack.pop()
                left = stack[-1] + 1 if stack else 0
                area = int(heights[top]) * (j - left)
                if area > best:
                    best, best_rect = area, ((i - int(heights[top]) + 1, left), (i, j - 1))
            stack.append(j)
    (a0, b0), (a1, b1) = best_rect
    return (a0 + ii.min(), b0 + jj.min()), (a1 + ii.min(), b1 + jj.min())


# ------------------------------------------------------------------------------------------ objects


def _object_facts(layout: SceneLayout, entities: list[Entity], contacts) -> list[dict]:
    objects = [e for e in entities if e.kind == "object"]
    rng = np.random.default_rng(0)
    samples = {}
    for e in objects:
        pts = layout.means[e.mask & layout.solid]
        if len(pts) > GAP_SAMPLE:
            pts = pts[rng.choice(len(pts), GAP_SAMPLE, replace=False)]
        samples[e.name] = pts
    trees = {n: cKDTree(p) for n, p in samples.items() if len(p)}
    out = []
    for e in objects:
        pts = layout.means[e.mask & layout.solid]
        if not len(pts):
            continue
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = (lo + hi) / 2
        occ_cells = np.unique(np.stack(layout.grid.cells_of(pts[:, :2])[:2], axis=1), axis=0)
        fact = {"name": e.name, "named": e.named, "selection_id": e.selection_id,
                "parts": [layout.parts[k].key for k in e.parts], "count": int(e.mask.sum()),
                "bbox_min": _r(lo), "bbox_max": _r(hi), "height": _r(hi[2] - lo[2]),
                "footprint": {"xy_min": _r(lo[:2]), "xy_max": _r(hi[:2]),
                              "area": _r(len(occ_cells) * layout.grid.cell ** 2)},
                "forward": _r(e.forward) if e.forward is not None else None,
                "rests_on": _contact_dict(contacts[e.name]),
                "carries": [o.name for o in entities if o is not e and contacts[o.name].surface is e
                            and contacts[o.name].relation in ("on", "in")]}
        near = []
        for o in objects:
            if o is e or (o.mask & e.mask).any() or o.name not in trees or not len(samples[e.name]):
                continue
            gap = float(trees[o.name].query(samples[e.name], k=1)[0].min())
            o_pts = samples[o.name]
            o_centre = (o_pts.min(axis=0) + o_pts.max(axis=0)) / 2
            off = o_centre - centre
            entry = {"name": o.name, "gap": _r(gap), "centre_distance_xy": _r(np.hypot(off[0], off[1])),
                     "direction": _direction(off, hi - lo)}
            if e.forward is not None:
                entry["direction_from_its_forward"] = _direction(off, hi - lo, e.forward)
            near.append(entry)
        fact["neighbours"] = sorted(near, key=lambda d: d["gap"])[:NEIGHBOURS]
        out.append(fact)
    return out


def _direction(off, size, forward=None) -> str:
    """Where the other thing lies: a compass word, or above / below when it is stacked over this one."""
    if np.hypot(off[0], off[1]) < 0.25 * max(float(size[0]), float(size[1]), 1e-9):
        return "above" if off[2] > 0 else "below"
    return compass(off[:2], forward)

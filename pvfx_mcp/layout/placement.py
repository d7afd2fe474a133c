"""Placing an object relative to a target: where it fits, resting on the right surface.

Relations (``RELATIONS``; ``normalise_relation`` accepts common phrasings):

* ``on``: resting on the target's top (a support or an object), nearest the target's centre;
* ``under``: on the surface below the target (a support such as a table top), entirely under it,
  clear of its legs, nearest its centre;
* ``beside``: on the surface the target stands on, a gap away from it, the spot nearest the
  object's current place (by a clear path when both are on the same surface);
* ``in_front_of``, ``behind``, ``left_of``, ``right_of``: beside it on that side, centred on it.
  Sides are the canonical frame's (+x front, +y left) unless the target has a ``forward``
  (``frame`` picks), and the result says which;
* ``inside``: resting inside the target (a container: it sits down in it, below the rim);
* ``at_edge``: on the target (default: what it stands on now) as far as it goes in ``direction``
  (default: its own forward), by the shortest clear path. An object with a forward turns to face
  the direction first ("the bulldozer drives to the other end").

Every candidate spot is checked on the grid (``levels.stand_map``): supported, no neighbour
within the gap, nothing spanning its height. The chosen pose is then checked on the points
themselves (``Obstacles.inside``), as the ``no_overlap`` constraint will, and the route to it
(lift, move, lower when it changes surface) is sampled the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.spatial import cKDTree

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.layout.body import Body, Pose
from pvfx_mcp.layout.checks import OVERLAP_SHARE
from pvfx_mcp.layout.contacts import Contact, entity_contact, resting_on
from pvfx_mcp.layout.entities import Entity
from pvfx_mcp.layout.grid import count_under, reduce_under
from pvfx_mcp.layout.levels import Level, stand_map
from pvfx_mcp.layout.obstacles import Obstacles
from pvfx_mcp.layout.paths import FreeGraph, straighten
from pvfx_mcp.layout.scene_layout import SceneLayout

RELATIONS = ("on", "under", "beside", "in_front_of", "behind", "left_of", "right_of", "inside", "at_edge")
_ALIASES = {
    "onto": "on", "on_top_of": "on", "on_top": "on", "atop": "on",
    "below": "under", "underneath": "under", "beneath": "under",
    "next_to": "beside", "near": "beside", "by": "beside", "besides": "beside", "alongside": "beside",
    "in_front": "in_front_of", "front_of": "in_front_of", "before": "in_front_of",
    "behind_of": "behind", "in_back_of": "behind", "back_of": "behind",
    "left": "left_of", "to_the_left_of": "left_of", "right": "right_of", "to_the_right_of": "right_of",
    "in": "inside", "into": "inside", "within": "inside",
    "edge": "at_edge", "to_edge": "at_edge", "to_the_edge": "at_edge", "to_the_edge_of": "at_edge",
    "at_the_edge_of": "at_edge", "edge_of": "at_edge",
}
DIRECTION_WORDS = ("forward", "backward", "front", "back", "left", "right", "+x", "-x", "+y", "-y")
_CANONICAL = {"front": (1, 0), "+x": (1, 0), "back": (-1, 0), "-x": (-1, 0),
              "left": (0, 1), "+y": (0, 1), "right": (0, -1), "-y": (0, -1)}
_SIDES = {"in_front_of": 0.0, "left_of": 90.0, "behind": 180.0, "right_of": -90.0}
ROUTE_POINTS = 1500  # body points sampled along a route check
FRAME_CANONICAL = "canonical frame (+x front, +y left)"


def normalise_relation(relation: str) -> str:
    key = "_".join(str(relation).strip().lower().replace("-", " ").split())
    key = _ALIASES.get(key, key)
    if key not in RELATIONS:
        raise InvalidArgument(f"unknown relation {relation!r}; use one of {', '.join(RELATIONS)}")
    return key


def _angle(v) -> float:
    return float(np.degrees(np.arctan2(v[1], v[0])))


def _unit(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([np.cos(a), np.sin(a)])


@dataclass
class Route:
    waypoints: list[dict]  # {"pivot": [x, y, z], "yaw_deg": a}
    kind: str  # "on one surface", "lift, move, lower", "none"
    clear: bool
    blocked_by: list[str] = field(default_factory=list)
    length: float = 0.0

    def as_dict(self) -> dict:
        return {"kind": self.kind, "clear": self.clear, "blocked_by": self.blocked_by,
                "length": round(self.length, 4), "waypoints": self.waypoints}


@dataclass
class Placement:
    relation: str
    object: str
    target: str | None
    surface: str
    frame: str
    pose: Pose
    body: Body = field(repr=False)
    placed: np.ndarray = field(repr=False)  # every Gaussian of the object at the pose
    checks: dict = field(default_factory=dict)
    route: Route | None = None
    riders: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    options: int = 0  # how many pivot cells satisfied the relation
    extras: dict = field(default_factory=dict)  # relation-specific facts (at_edge: the furthest reachable spot)


# ---------------------------------------------------------------------------------------------- setup


def _edge_direction(direction: str | None, obj: Entity) -> tuple[np.ndarray, str]:
    if direction is None:
        if obj.forward is None:
            raise InvalidArgument("at_edge needs a direction (front, back, left, right, +x, -x, +y, -y) or an "
                                  "object with a forward (select_gaussians(..., forward=[x, y, z]))")
        direction = "forward"
    d = str(direction).strip().lower()
    if d in ("forward", "forwards", "backward", "backwards"):
        if obj.forward is None:
            raise InvalidArgument(f"{obj.name!r} has no forward: give the direction in the canonical frame "
                                  "(front = +x, left = +y) or name it with forward=[x, y, z]")
        f = obj.forward[:2] * (1.0 if d.startswith("forward") else -1.0)
        return f / np.linalg.norm(f), f"the {obj.name}'s {'forward' if d.startswith('forward') else 'backward'}"
    if d in _CANONICAL:
        return np.asarray(_CANONICAL[d], np.float64), f"{d} in the canonical frame (+x front, +y left)"
    raise InvalidArgument(f"unknown direction {direction!r}; use one of {', '.join(DIRECTION_WORDS)}")


def _ground_of(layout, entities, e: Entity) -> Contact:
    """What ``e``'s stack stands on: follow what it rests on down to a support."""
    seen = set()
    c = entity_contact(layout, entities, e)
    while c.surface is not None and c.surface.kind == "object" and c.surface.name not in seen:
        seen.add(c.surface.name)
        c = entity_contact(layout, entities, c.surface)
    return c


def _occupied(layout: SceneLayout, e: Entity) -> np.ndarray:
    occ = np.zeros(layout.grid.shape, bool)
    for k in e.parts:
        p = layout.parts[k]
        w = p.cols.window()
        occ[w] |= np.isfinite(p.cols.lo)
        if p.top_footprint is not None:
            occ |= p.top_footprint
    return occ


def _center_xy(layout: SceneLayout, e: Entity) -> np.ndarray:
    box = layout.grid.box_of(_occupied(layout, e))
    return (np.asarray(box[0]) + np.asarray(box[1])) / 2 if box else layout.means[e.mask, :2].mean(axis=0)


# ---------------------------------------------------------------------------------------------- place


def place(layout: SceneLayout, entities: list[Entity], obj: Entity, relation: str, target: Entity | None = None,
          direction: str | None = None, frame: str = "auto", gap: float | None = None) -> Placement:
    rel = normalise_relation(relation)
    if rel != "at_edge" and target is None:
        raise InvalidArgument(f"relation {rel!r} needs a target (what to put the {obj.name} {rel.replace('_', ' ')})")
    if target is not None and (target.mask & obj.mask).any():
        shared = int((target.mask & obj.mask).sum())
        raise InvalidArgument(f"{obj.name!r} and {target.name!r} share {shared:,} Gaussians: pick a target that is "
                              f"not part of the object, or take the object out of it first (select_gaussians with "
                              f"op='subtract', base=the {target.name} selection, selection=the {obj.name} one)")
    if obj.kind == "support":
        raise InvalidArgument(f"{obj.name!r} is a support surface (a floor or table top); place the objects on it")
    grid = layout.grid
    cell = grid.cell
    tol = cell
    body = Body.of(layout, obj.mask)
    obstacles = Obstacles.around(layout, entities, obj.mask)
    size = float(np.max(body.extent_xy()))
    if gap is not None and not (np.isfinite(gap) and gap >= 0):
        raise InvalidArgument(f"gap must be a distance >= 0 (scene units), got {gap}")
    # The default gap is one grid cell: footprints then never share a cell with a neighbour, so the
    # point-level overlap check (and the no_overlap constraint) see no contact where there is none.
    gap_len = float(gap) if gap is not None else max(cell, 0.03 * size)
    g = max(1, int(np.ceil(gap_len / cell - 1e-9)))
    now = entity_contact(layout, entities, obj)
    offset = float(np.clip(now.gap, -0.5 * cell, 0.5 * cell)) if now.relation in ("on", "in") else 0.0
    notes: list[str] = []
    frame_text = FRAME_CANONICAL
    yaws = [0.0, 90.0]
    gx, gy = grid.cell_xy()
    cells_xy = np.stack([gx, gy], axis=-1)
    travel_weight, surface = 0.0, None

    if rel in ("on", "inside"):
        surface = target
        centre = _center_xy(layout, target)
        cost = np.linalg.norm(cells_xy - centre, axis=-1)
        if rel == "inside" and target.kind != "object":
            raise InvalidArgument(f"{target.name!r} is a support surface, not a container; use relation 'on'")
    elif rel == "under":
        if target.kind != "support":
            raise InvalidArgument(f"'under' needs a support with room below it (a table top); {target.name!r} is an "
                                  "object: use beside / in_front_of / ... or name the support")
        below = entity_contact(layout, entities, target)
        if below.surface is None or below.surface.kind != "support":
            raise InvalidArgument(f"nothing is found under {target.name!r} to rest on (no floor below it)")
        surface = below.surface
        top_part = layout.parts[target.parts[0]]
        room = float(top_part.top_at(_center_xy(layout, target)) + top_part.underside - below.height)
        if body.height > room - tol:
            raise InvalidArgument(f"the {obj.name} is {body.height:.3g} tall but there is only {room:.3g} between "
                                  f"{surface.name} and the underside of {target.name}")
        centre = _center_xy(layout, target)
        cost = np.linalg.norm(cells_xy - centre, axis=-1)
    elif rel in ("beside", *_SIDES):
        ground = _ground_of(layout, entities, target)
        if ground.surface is None:
            raise InvalidArgument(f"nothing is found under {target.name!r}: there is no surface to stand beside it on")
        surface = ground.surface
        travel_weight = 1.0
        cost = np.zeros(grid.shape)
        if rel != "beside":
            use_forward = {"auto": target.forward is not None, "canonical": False, "target": True}.get(frame)
            if use_forward is None:
                raise InvalidArgument(f"frame must be auto, canonical or target (got {frame!r})")
            if use_forward and target.forward is None:
                raise InvalidArgument(f"{target.name!r} has no forward; use frame='canonical' or name it with forward")
            base = _angle(target.forward) if use_forward else 0.0
            frame_text = (f"the {target.name}'s forward {np.round(target.forward, 3).tolist()}" if use_forward
                          else FRAME_CANONICAL)
            side_u = _unit(base + _SIDES[rel])
    elif rel == "at_edge":
        surface = target if target is not None else now.surface
        if surface is None:
            raise InvalidArgument(f"the {obj.name} stands on nothing: give the target surface")
        u, frame_text = _edge_direction(direction, obj)
        travel_weight = 1.0
        cost = np.zeros(grid.shape)
        if obj.forward is not None:
            turn = (_angle(u) - _angle(obj.forward) + 180.0) % 360.0 - 180.0
            yaws = [round(turn, 6)]
            if abs(turn) > 1e-6:
                notes.append(f"turns {turn:+.0f} deg about +z to face {frame_text}")
    if surface is None:
        raise InvalidArgument(f"no surface found for {rel}")

    level, goals, yaw = None, None, 0.0
    for yaw in yaws:
        fp = body.footprint(grid, yaw)
        level = stand_map(obstacles, surface, fp, fp.dilated(g), body.height, tol)
        goals = level.free.copy()
        if rel == "under":
            inside_top = layout.parts[target.parts[0]].top_footprint
            goals &= count_under(inside_top, fp) == fp.area_cells
        elif rel == "inside":
            rim = max(float(np.max(layout.parts[k].cols.hi, initial=-np.inf)) for k in target.parts)
            goals &= level.rest_z <= rim - 0.25 * _entity_height(layout, target)  # sits down in it
        elif rel in ("beside", *_SIDES):
            occ = _occupied(layout, target)
            dist = distance_transform_edt(~occ) * cell if occ.any() else np.full(grid.shape, np.inf)
            near = reduce_under(dist, fp, np.minimum, fill=np.inf)
            band = max(2 * cell, 0.15 * size)
            goals &= (near >= gap_len - 0.5 * cell) & (near <= gap_len + band)
            cost = 3.0 * near  # next to it means close to it first, then the shortest way there
            if rel != "beside":
                occ_xy = cells_xy[occ]
                t_max = float((occ_xy @ side_u).max())
                v = np.array([-side_u[1], side_u[0]])
                t_lat = occ_xy @ v
                lat_c = (t_lat.min() + t_lat.max()) / 2
                off = fp.offsets * cell
                body_min_u = cells_xy @ side_u + float((off @ side_u).min())
                lateral = np.abs(cells_xy @ v - lat_c)
                goals_side = level.free & (body_min_u >= t_max + gap_len - 0.5 * cell) & \
                    (lateral <= (t_lat.max() - t_lat.min()) / 2)
                in_band = goals & goals_side
                goals = in_band if in_band.any() else goals_side
                cost = 3.0 * (body_min_u - t_max) + lateral  # close to it first, then centred on it
        elif rel == "at_edge":
            # The edge is as far as a free spot goes in that direction; whether the object can get
            # there without hitting anything is the route's business (reported, not assumed).
            proj = cells_xy @ u
            if level.free.any():
                goals &= proj >= float(proj[level.free].max()) - 1.5 * cell
        if goals.any():
            break
    if goals is None or not goals.any():
        raise InvalidArgument(_no_fit_message(obj, rel, target, surface, level, body, gap_len))
    if yaw and rel != "at_edge":
        notes.append(f"turned {yaw:+.0f} deg about +z: it does not fit {rel.replace('_', ' ')} the {target.name} "
                     "as it stands")

    # Choose among the spots: relation cost, plus travel where the relation prefers the nearest.
    same_level = now.surface is not None and now.surface.name == surface.name and now.relation in ("on", "in")
    sc = _start_cell(grid, body.pivot)
    graph, pred = None, None
    if same_level:
        graph = FreeGraph(level.free | _one(grid.shape, sc))
        travel, pred = graph.from_cell(sc)
        travel = travel * cell
        unreachable = ~np.isfinite(travel)
        travel = np.where(unreachable, np.linalg.norm(cells_xy - body.pivot[:2], axis=-1) + 1e3, travel)
    else:
        travel = np.linalg.norm(cells_xy - body.pivot[:2], axis=-1)
    total = np.where(goals, cost + travel_weight * travel + 1e-3 * travel, np.inf)
    q = np.unravel_index(int(np.argmin(total)), grid.shape)
    xy = grid.center(q[0], q[1])
    to = np.array([xy[0], xy[1], float(level.rest_z[q]) + offset])
    if rel in ("on", "under", "inside") and same_level and goals[sc] and not yaw:
        q, to = sc, body.pivot.copy()  # it is there already: it stays where it is
        notes.append(f"the {obj.name} is {rel} the {target.name} already: it stays where it is")
    pose = Pose(pivot=body.pivot.copy(), translation=to - body.pivot, yaw_deg=float(yaw))

    extras: dict = {}
    if same_level:
        route = _same_level_route(layout, obstacles, body, level, graph, pred, sc, q, pose, offset)
        if rel == "at_edge" and unreachable[q]:
            reach = level.free & ~unreachable
            if reach.any():
                proj = cells_xy @ u
                far = np.where(reach, proj - 1e-3 * travel, -np.inf)
                r = np.unravel_index(int(np.argmax(far)), grid.shape)
                rxy = grid.center(r[0], r[1])
                extras["furthest_reachable"] = {
                    "pivot_to": [round(float(rxy[0]), 4), round(float(rxy[1]), 4),
                                 round(float(level.rest_z[r]) + offset, 4)],
                    "short_of_the_edge_by": round(float(proj[q] - proj[r]), 4),
                    "note": "the farthest it gets in that direction without hitting anything"}
    else:
        route = _level_change_route(layout, obstacles, body, level, sc, q, pose, offset, tol)
    placed = pose.apply(layout.means[obj.mask])
    checks = _final_checks(layout, entities, obstacles, obj, body, pose, surface)
    riders = [e.name for e in entities if e.kind == "object" and not (e.mask & obj.mask).any()
              and _rests_on_mask(layout, entities, e, obj.mask)]
    if riders:
        notes.append(f"{', '.join(riders)} rest(s) on the {obj.name} and are not in its selection: they would "
                     f"stay behind, floating; select the {obj.name} with them (op='union') to move them together")
    if not same_level and now.surface is not None:
        notes.append(f"it changes surface: from {now.surface.name} to {surface.name}")
    return Placement(relation=rel, object=obj.name, target=target.name if target is not None else None,
                     surface=surface.name, frame=frame_text, pose=pose, body=body, placed=placed, checks=checks,
                     route=route, riders=riders, notes=notes, options=int(goals.sum()), extras=extras)


def _entity_height(layout, e: Entity) -> float:
    z = layout.means[e.mask & layout.solid, 2]
    return float(z.max() - z.min()) if len(z) else 0.0


def _one(shape, cell) -> np.ndarray:
    m = np.zeros(shape, bool)
    m[cell] = True
    return m


def _start_cell(grid, pivot) -> tuple[int, int]:
    ix, iy, _ = grid.cells_of(np.asarray(pivot[:2])[None, :])
    return int(ix[0]), int(iy[0])


def _rests_on_mask(layout, entities, e: Entity, mask: np.ndarray) -> bool:
    c = entity_contact(layout, entities, e)
    return c.surface is not None and c.relation in ("on", "in") and bool((c.surface.mask & mask).any())


def _no_fit_message(obj, rel, target, surface, level: Level | None, body: Body, gap_len: float) -> str:
    where = f"{rel.replace('_', ' ')} the {target.name}" if target is not None else f"at the edge of {surface.name}"
    if level is None:
        return f"no spot found {where}"
    supported = int(level.supported.sum())
    free = int(level.free.sum())
    size = np.round(body.extent_xy(), 3).tolist()
    if rel == "inside":
        return (f"the {obj.name} ({size[0]} x {size[1]} across) does not fit inside the {target.name}: it has no "
                f"opening that wide to sit down in. Put it on or beside the {target.name}, or pick a smaller object")
    if supported == 0:
        why = f"its footprint ({size[0]} x {size[1]}) does not fit on {surface.name}"
    elif free == 0:
        why = f"every spot on {surface.name} big enough for it is blocked by other objects or closer than {gap_len:.3g}"
    else:
        why = f"{free} spots on {surface.name} are free, but none is {where}"
    return (f"no spot for the {obj.name} {where}: {why}. Try another relation or target, a smaller gap, or "
            "move what is in the way first")


# ---------------------------------------------------------------------------------------------- routes


def _waypoint(pivot, yaw) -> dict:
    return {"pivot": [round(float(v), 4) for v in pivot], "yaw_deg": round(float(yaw), 2)}


def _polyline_length(points) -> float:
    p = np.asarray(points, np.float64)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def _sweep(layout, obstacles: Obstacles, body: Body, stops: list[tuple[np.ndarray, float]]) -> list[str]:
    """Names of what the body's points enter anywhere along straight moves between poses."""
    rng = np.random.default_rng(0)
    pts = body.points if len(body.points) <= ROUTE_POINTS else body.points[
        rng.choice(len(body.points), ROUTE_POINTS, replace=False)]
    cell = layout.grid.cell
    hit: set[str] = set()
    for (p0, y0), (p1, y1) in zip(stops[:-1], stops[1:]):
        n = max(2, int(np.ceil(max(np.linalg.norm(p1 - p0), abs(y1 - y0) * np.pi / 180 * 0.1) / cell)) + 1)
        for t in np.linspace(0.0, 1.0, n):
            pose = Pose(body.pivot, p0 + t * (p1 - p0) - body.pivot, y0 + t * (y1 - y0))
            depth, who = obstacles.inside(pose.apply(pts), 0.5 * cell)
            inside = depth > 0
            if inside.mean() > OVERLAP_SHARE:
                for k in np.unique(who[inside]):
                    hit.add(obstacles.names[int(k)])
    return sorted(hit)


def _same_level_route(layout, obstacles, body, level, graph, pred, start, goal, pose: Pose, offset) -> Route:
    grid = layout.grid
    cells = graph.cells_to(pred, start, goal) if graph is not None else []
    yaw = pose.yaw_deg
    stops = [(body.pivot.copy(), 0.0)]
    if abs(yaw) > 1e-9:
        stops.append((body.pivot.copy(), yaw))  # turn in place first
    if cells:
        for c in straighten(level.free | _one(grid.shape, start), cells)[1:]:
            xy = grid.center(c[0], c[1])
            stops.append((np.array([xy[0], xy[1], float(level.rest_z[c]) + offset]), yaw))
        kind = "on one surface"
    else:
        stops.append((pose.target, yaw))
        kind = "on one surface (no clear path found: straight line)"
    stops[-1] = (pose.target, yaw)
    blocked = _sweep(layout, obstacles, body, stops)
    return Route([_waypoint(p, a) for p, a in stops], kind, clear=not blocked, blocked_by=blocked,
                 length=_polyline_length([p for p, _ in stops]))


def _level_change_route(layout, obstacles, body, level: Level, start, goal, pose: Pose, offset, tol) -> Route:
    """Lift clear of everything on the way, move over a spot with open sky, lower, then slide to the goal."""
    grid = layout.grid
    yaw = pose.yaw_deg
    open_sky = level.free & level.sky_clear(np.inf)
    graph = FreeGraph(level.free)
    dist_goal, pred = graph.from_cell(goal)
    if open_sky[goal]:
        exit_cell = goal
    else:
        cand = open_sky & np.isfinite(dist_goal)
        if not cand.any():
            return Route([_waypoint(body.pivot, 0.0), _waypoint(pose.target, yaw)], "none", clear=False,
                         blocked_by=["no open spot on the surface to come down and reach it from"],
                         length=float(np.linalg.norm(pose.translation)))
        gx, gy = grid.cell_xy()
        d_start = np.hypot(gx - body.pivot[0], gy - body.pivot[1]) / grid.cell
        exit_cell = np.unravel_index(int(np.argmin(np.where(cand, d_start + dist_goal, np.inf))), grid.shape)
    hi_all, _ = obstacles.top_map()
    ring_top = reduce_under(hi_all, level.ring, np.maximum, fill=-np.inf)
    a, b = np.asarray(start, np.float64), np.asarray(exit_cell, np.float64)
    n = int(np.ceil(2 * np.max(np.abs(b - a)))) + 1
    line = np.rint(a + np.linspace(0, 1, n + 1)[:, None] * (b - a)).astype(np.int64)
    lift = max(float(np.max(ring_top[line[:, 0], line[:, 1]])) + tol, body.bottom)
    xy_exit = grid.center(exit_cell[0], exit_cell[1])
    z_exit = float(level.rest_z[exit_cell]) + offset
    stops = [(body.pivot.copy(), 0.0), (np.array([body.pivot[0], body.pivot[1], lift]), 0.0)]
    if abs(yaw) > 1e-9:
        stops.append((stops[-1][0], yaw))
    stops += [(np.array([xy_exit[0], xy_exit[1], lift]), yaw), (np.array([xy_exit[0], xy_exit[1], z_exit]), yaw)]
    if exit_cell != goal:
        cells = graph.cells_to(pred, goal, exit_cell)[::-1]
        for c in straighten(level.free, cells)[1:]:
            xy = grid.center(c[0], c[1])
            stops.append((np.array([xy[0], xy[1], float(level.rest_z[c]) + offset]), yaw))
    stops[-1] = (pose.target, yaw)
    blocked = _sweep(layout, obstacles, body, stops)
    return Route([_waypoint(p, ya) for p, ya in stops], "lift, move, lower", clear=not blocked, blocked_by=blocked,
                 length=_polyline_length([p for p, _ in stops]))


# ---------------------------------------------------------------------------------------------- checks


def _final_checks(layout, entities, obstacles: Obstacles, obj: Entity, body: Body, pose: Pose,
                  surface: Entity) -> dict:
    cell = layout.grid.cell
    solid_moved = pose.apply(body.points)
    depth, who = obstacles.inside(solid_moved, 0.5 * cell)
    inside = depth > 0
    rest = resting_on(layout, entities, obj.mask, points=solid_moved)
    out = {
        "overlap": {"points_inside_others": int(inside.sum()), "share": round(float(inside.mean()), 5),
                    "with": sorted({obstacles.names[int(k)] for k in np.unique(who[inside])})},
        "rests_on": rest.surface.name if rest.surface is not None else None,
        "rests_on_expected": surface.name,
        "contact_gap": round(float(rest.gap), 4),
    }
    others = np.flatnonzero(layout.solid & ~obj.mask & (layout.part_of >= 0))
    if len(others):
        names = {k: n for k, n in zip(obstacles.parts, obstacles.names)}
        tree = cKDTree(layout.means[others])
        d, j = tree.query(solid_moved, k=1)
        parts = layout.part_of[others[j]]
        near = {}
        for k in np.unique(parts):
            name = names.get(int(k), layout.parts[int(k)].key)
            dk = float(d[parts == k].min())
            near[name] = min(dk, near.get(name, np.inf))
        out["nearest"] = [{"name": n, "gap": round(v, 4)} for n, v in sorted(near.items(), key=lambda kv: kv[1])[:4]]
    out["ok"] = bool(out["overlap"]["share"] <= OVERLAP_SHARE and out["rests_on"] == surface.name)
    return out

"""Studio operations on where things are: layout facts, named objects, placement (with a preview),
and the scene side of the placement constraints.

The layout of a scene (supports, candidates, columns) is built once per loaded
scene and cached; names come from the selections at each call, so a name
given a moment ago counts at once, and names persist with the selections.
"""

from __future__ import annotations

import re
import threading
from collections import OrderedDict

import numpy as np

from pvfx_mcp.animation.model import SCENE_CONSTRAINT_KINDS
from pvfx_mcp.errors import InvalidArgument, NotFoundError
from pvfx_mcp.layout import (
    Entity,
    NamedSelection,
    PlacementContext,
    SceneLayout,
    build_entities,
    build_layout,
    covered_parts,
    find_entity,
    layout_facts,
    place,
)
from pvfx_mcp.layout.entities import unit_forward
from pvfx_mcp.layout.preview import placement_sheet
from pvfx_mcp.layout.support_map import support_map_of, uses_supports
from pvfx_mcp.layout.units import user_units
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import LOCAL_OWNER, ImageOut

_RELATION_WORDS = {"on": "on", "under": "under", "beside": "beside", "in_front_of": "in front of",
                   "behind": "behind", "left_of": "left of", "right_of": "right of", "inside": "inside",
                   "at_edge": "at the edge of"}
_DEFAULT_NAME = re.compile(r"^selection \d+$")  # what add_selection calls an unnamed selection
_layout_lock = threading.Lock()
LAYOUTS_KEPT = 4  # layouts of this many scenes stay built


class LayoutOps:
    """Mixed into Studio: uses its scenes, selections and lookups (scene, selection_ref, _visible)."""

    # ------------------------------------------------------------------ the layout and its names
    def scene_layout(self, scene_id: str, owner: str = LOCAL_OWNER) -> SceneLayout:
        """The scene's layout, built on first use; the few most recently used stay in memory (a scene's
        data never changes under its id, so a layout outlives the scene cache dropping its Gaussians)."""
        scene = self.scene(scene_id, owner)
        with _layout_lock:
            cache = self.__dict__.setdefault("_layouts", OrderedDict())
            if scene_id in cache:
                cache.move_to_end(scene_id)
                return cache[scene_id]
        layout = build_layout(scene.cloud)  # about a second on the built-in scene: outside the lock
        with _layout_lock:
            cache[scene_id] = layout
            while len(cache) > LAYOUTS_KEPT:
                cache.popitem(last=False)
        return layout

    def named_selections(self, scene_id: str, owner: str = LOCAL_OWNER) -> list[NamedSelection]:
        """The scene's selections with a name the model gave, oldest first (the latest name wins)."""
        n = self.scene(scene_id, owner).cloud.n
        shared = self._scene_shared(scene_id)
        sels = [s for s in list(self.selections.values())
                if s.scene_id == scene_id and self._visible(s.owner, owner, shared) and not _DEFAULT_NAME.match(s.name)]
        sels.sort(key=lambda s: (s.owner != owner, s.created))  # others' shared names first, own names win
        return [NamedSelection(s.name, s.id, s.mask(n), s.forward) for s in sels]

    def scene_entities(self, scene_id: str, owner: str = LOCAL_OWNER) -> tuple[SceneLayout, list[Entity]]:
        layout = self.scene_layout(scene_id, owner)
        return layout, build_entities(layout, self.named_selections(scene_id, owner))

    def _entity_ref(self, scene_id: str, ref: str, entities: list[Entity], layout: SceneLayout, owner: str,
                    what: str) -> Entity:
        """A name, selection id or part key as an entity; any other selection as an ad-hoc object."""
        if not isinstance(ref, str) or not ref.strip():
            raise InvalidArgument(f"give the {what} by name, selection id or 'candidate N' / 'support N'")
        e = find_entity(entities, ref)
        if e is not None:
            return e
        try:
            sel = self.selection_ref(ref, owner, scene_id=scene_id)
        except NotFoundError:
            known = ", ".join(x.name for x in entities)
            raise NotFoundError(f"no {what} {ref!r} in scene {scene_id}; known: {known}. Name one with "
                                "select_gaussians(scene_id, candidate=N or support=N, name=...)") from None
        if sel.scene_id != scene_id:
            raise InvalidArgument(f"selection {sel.id} belongs to scene {sel.scene_id}, not {scene_id}")
        mask = sel.mask(layout.n)
        parts, _ = covered_parts(layout, mask)
        kinds = {layout.parts[k].kind for k in parts}
        return Entity(name=sel.name, kind="support" if kinds == {"support"} else "object", mask=mask, parts=parts,
                      selection_id=sel.id, forward=unit_forward(sel.forward),
                      part_keys=tuple(layout.parts[k].key for k in parts))

    def support_mask(self, scene_id: str, number: int, owner: str = LOCAL_OWNER) -> np.ndarray:
        """The Gaussians of support ``number`` (as find_objects lists them)."""
        layout = self.scene_layout(scene_id, owner)
        for s in layout.candidates.supports:
            if s.id == int(number):
                return s.mask.copy()
        have = ", ".join(str(s.id) for s in layout.candidates.supports) or "none found in this scene"
        raise InvalidArgument(f"no support {number}; supports: {have}")

    # ------------------------------------------------------------------ facts
    def layout_facts(self, scene_id: str, owner: str = LOCAL_OWNER) -> dict:
        layout, entities = self.scene_entities(scene_id, owner)
        facts = layout_facts(layout, entities)
        facts["units"] = user_units(self.scene_entry(scene_id, owner)).describe()
        return facts

    # ------------------------------------------------------------------ placement
    def place_object(self, scene_id: str, object: str, relation: str, target: str | None = None,
                     direction: str | None = None, frame: str = "auto", gap: float | None = None,
                     preview: bool = True, size: int = 320,
                     owner: str = LOCAL_OWNER) -> tuple[dict, list[ImageOut]]:
        scene = self.scene(scene_id, owner)
        layout, entities = self.scene_entities(scene_id, owner)
        obj = self._entity_ref(scene_id, object, entities, layout, owner, "object")
        tgt = self._entity_ref(scene_id, target, entities, layout, owner, "target") if target else None
        p = place(layout, entities, obj, relation, tgt, direction=direction, frame=frame, gap=gap)
        units = user_units(self.scene_entry(scene_id, owner))
        info = _placement_info(scene_id, p, units)
        images = []
        if preview:
            pivots = np.array([w["pivot"] for w in p.route.waypoints]) if p.route else None
            way = "" if p.route is None or p.route.clear else f" (route blocked by {', '.join(p.route.blocked_by)})"
            sheet = placement_sheet(scene.cloud, obj.mask, p.pose, tgt.mask if tgt is not None else None, pivots,
                                    title=f"{p.object} {_RELATION_WORDS[p.relation]} {p.target or p.surface}{way}",
                                    size=size, route_clear=p.route is None or p.route.clear,
                                    sh_dir_transform=snapshots.sh_transform(scene))
            images.append(snapshots._encode(sheet, f"placement preview: {p.object} now and placed"))
        return info, images

    # ------------------------------------------------------------------ constraints
    def placement_context(self, scene_id: str, selection_mask: np.ndarray, owner: str = LOCAL_OWNER) -> PlacementContext:
        layout, entities = self.scene_entities(scene_id, owner)
        return PlacementContext(layout, entities, selection_mask)

    def constraint_context(self, anim, selection_mask: np.ndarray, owner: str = LOCAL_OWNER,
                           code: str = "") -> PlacementContext | None:
        """The layout for an animation's diagnostics, only when its plan has constraints that need it, or
        its field ``code`` lands on supports (building a layout runs the candidate search once per scene)."""
        plan = anim.current_plan
        needs = plan is not None and any(c.kind in SCENE_CONSTRAINT_KINDS or (c.kind == "floor" and c.height is None)
                                         for c in plan.constraints)
        if not needs and not uses_supports(code):
            return None
        return self.placement_context(anim.scene_id, selection_mask, owner)

    def support_ctx_extra(self, scene_id: str, code: str, owner: str = LOCAL_OWNER) -> dict:
        """ctx.support_tops / ctx.support_grid for field code that lands on supports ({} otherwise, or
        where the scene has none): the layout is built only for code that reads them."""
        if not uses_supports(code):
            return {}
        smap = support_map_of(self.scene_layout(scene_id, owner))
        return smap.ctx_fields() if smap is not None else {}

    def check_scene_constraints(self, scene_id: str, selection_mask: np.ndarray, constraints, owner: str = LOCAL_OWNER):
        """Refuse a plan whose stays_on / no_overlap constraints name things the scene does not have."""
        wanted = [c for c in constraints if c.kind in SCENE_CONSTRAINT_KINDS]
        if not wanted:
            return
        context = self.placement_context(scene_id, selection_mask, owner)
        problems = []
        for i, c in enumerate(constraints, 1):
            if c.kind == "stays_on":
                names = [c.support]
            elif c.kind == "no_overlap":
                names = [*(c.others or []), *c.ignore]
            else:
                continue
            for name in names:
                try:
                    context.entity(name)
                except InvalidArgument as exc:
                    problems.append(f"constraints[{i}] ({c.kind}): {exc}")
        if problems:
            raise InvalidArgument("invalid plan:\n" + "\n".join(problems))


def _r(v, nd: int = 4):
    a = np.asarray(v, np.float64)
    return round(float(a), nd) if a.ndim == 0 else [round(float(x), nd) for x in a.ravel()]


def _placement_info(scene_id: str, p, units) -> dict:
    body, pose = p.body, p.pose
    placed_centroid = pose.apply(body.centroid[None, :])[0]
    moved = p.placed
    info = {
        "scene_id": scene_id, "object": p.object, "relation": p.relation, "target": p.target,
        "rests_on": p.surface, "frame": p.frame,
        "pose": pose.as_dict(),
        "rest": {"bottom_center": _r(body.pivot), "centroid": _r(body.centroid)},
        "placed": {"bottom_center": _r(pose.target), "centroid": _r(placed_centroid),
                   "bbox_min": _r(moved.min(axis=0)), "bbox_max": _r(moved.max(axis=0))},
        "checks": p.checks,
        "route": p.route.as_dict() if p.route else None,
        "options": p.options,
        "notes": p.notes,
        "riders": p.riders,
        **p.extras,
    }
    same_surface = p.route is not None and p.route.kind.startswith("on one surface")
    info["constraints"] = [
        {"kind": "ends_at", "position": _r(placed_centroid), "point": "centroid"},
        {"kind": "stays_on", "support": p.surface},
        {"kind": "no_overlap"},
    ]
    if not same_surface:
        info["constraints_note"] = (f"it leaves one surface for another: give stays_on a window that starts when it has "
                                    f"landed on {p.surface} (e.g. start = the last phase's start)")
    info["field_code"] = _route_code(p)
    if p.route is not None and not p.route.clear:
        info["notes"] = [*info["notes"], f"the route runs into {', '.join(p.route.blocked_by)}: the field code "
                         "follows it anyway; move those first, pick another spot, or accept the contact"]
    info["units"] = units.describe()
    if units.known:
        info["in_user_units"] = {"unit": units.name, "translation": _r(pose.translation * units.per_scene_unit),
                                 "route_length": _r(units.length(p.route.length)) if p.route else None}
    info["next"] = ("propose_phases(..., constraints=<these constraints>) for the move, then set_field with centers() "
                    "taking it along the route ('field_code' is a working start: retime or ease it as the plan says)")
    return info


def _route_code(p) -> str:
    """Field code moving the object along the route's waypoints over the whole clip, eased."""
    pts = np.array([w["pivot"] for w in p.route.waypoints]) if p.route else np.array([p.pose.pivot, p.pose.target])
    yaws = np.array([w["yaw_deg"] for w in p.route.waypoints]) if p.route else np.array([0.0, p.pose.yaw_deg])
    size = float(np.max(p.body.extent_xy()))
    step = np.linalg.norm(np.diff(pts, axis=0), axis=1) + np.abs(np.radians(np.diff(yaws))) * 0.5 * size
    u = np.concatenate([[0.0], np.cumsum(step)])
    u = u / u[-1] if u[-1] > 0 else np.linspace(0.0, 1.0, len(pts))

    def lst(v):
        return "[" + ", ".join(f"{float(x):.5f}" for x in v) + "]"

    return "\n".join([
        "def centers(t, xyz, ctx):",
        f"    # {p.object}: {_RELATION_WORDS[p.relation]} {p.target or p.surface}, along place_object's route",
        f"    u = {lst(u)}",
        f"    px = {lst(pts[:, 0])}",
        f"    py = {lst(pts[:, 1])}",
        f"    pz = {lst(pts[:, 2])}",
        f"    yaw = {lst(yaws)}",
        "    pivot = np.array([px[0], py[0], pz[0]])",
        "    s = ease_in_out(clamp01(t / ctx.duration))",
        "    a = np.radians(np.interp(s, u, yaw))",
        "    d = xyz - pivot",
        "    out = xyz.copy()",
        "    out[:, 0] = np.interp(s, u, px) + np.cos(a) * d[:, 0] - np.sin(a) * d[:, 1]",
        "    out[:, 1] = np.interp(s, u, py) + np.sin(a) * d[:, 0] + np.cos(a) * d[:, 1]",
        "    out[:, 2] = np.interp(s, u, pz) + d[:, 2]",
        "    return out",
        "",
    ])

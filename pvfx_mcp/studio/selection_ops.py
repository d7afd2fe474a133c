"""Studio operations on selections: the algebra, candidate objects, refinement, previews."""

from __future__ import annotations

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene import Scene
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import LOCAL_OWNER, ImageOut, SelectionEntry
from pvfx_mcp.studio.facts import selection_facts


class SelectionOps:
    """Mixed into Studio: uses its registry, workspace and lookups."""

    def _selection_summary(self, sel: SelectionEntry, scene: Scene) -> dict:
        return {"selection_id": sel.id, "name": sel.name, "scene_id": sel.scene_id, "recipe": sel.recipe,
                **selection_facts(scene.cloud, sel.mask(scene.cloud.n))}

    def add_selection(self, scene_id: str, mask: np.ndarray, recipe: str, name: str | None = None,
                      owner: str = LOCAL_OWNER) -> SelectionEntry:
        """Store a selection mask as a new named selection (acknowledged on return)."""
        self.scene_entry(scene_id, owner)
        indices = np.flatnonzero(mask).astype(np.int64)
        label = (name or f"selection {sum(1 for s in self.registry.selection_list() if s.owner == owner) + 1}")[:80]
        sel = SelectionEntry(id=self.workspace.new_id("sel"), scene_id=scene_id, name=label, owner=owner,
                             indices=indices, recipe=recipe[:500])
        return self.registry.add_selection(sel, n_total=len(mask))

    def _selection_by_name(self, scene_id: str, name: str, owner: str) -> SelectionEntry:
        named = [s for s in self.registry.selection_list() if s.scene_id == scene_id and s.name == name
                 and s.owner == owner]
        if not named:
            self.selection(name, owner)  # raises with the list of known ids
        return named[-1]

    def resolve_selection(self, scene_id: str, selection: str | None, owner: str = LOCAL_OWNER) -> np.ndarray:
        """A mask from a selection id or name on that scene; None = the whole scene."""
        scene = self.scene(scene_id, owner)
        if selection is None:
            return np.ones(scene.cloud.n, dtype=bool)
        sel = self.registry.selections.get(selection) or self._selection_by_name(scene_id, selection, owner)
        self.selection(sel.id, owner)
        if sel.scene_id != scene_id:
            raise InvalidArgument(f"selection {sel.id} belongs to scene {sel.scene_id}, not {scene_id}")
        return sel.mask(scene.cloud.n)

    def selection_result(self, sel: SelectionEntry, owner: str = LOCAL_OWNER, size: int = 320,
                         preview: bool = True) -> tuple[dict, list[ImageOut]]:
        scene = self.scene(sel.scene_id, owner)
        info = self._selection_summary(sel, scene)
        if info["count"] == 0:
            info["warning"] = "the selection is empty: widen the box, check the label, or use find_objects"
        images = [snapshots.selection_preview(scene, sel.mask(scene.cloud.n), size=size)] if preview and info["count"] else []
        return info, images

    def select(self, scene_id: str, *, all: bool = False, label: str | None = None, candidate: int | None = None,
               box_min=None, box_max=None, sphere_center=None, sphere_radius=None, ids=None, op: str = "new",
               base: str | None = None, name: str | None = None, preview: bool = True, size: int = 320,
               owner: str = LOCAL_OWNER) -> tuple[dict, list[ImageOut]]:
        from pvfx_mcp import selection as S

        scene = self.scene(scene_id, owner)
        entry = self.scene_entry(scene_id, owner)
        given = [k for k, v in (("all", all or None), ("label", label), ("candidate", candidate),
                                ("box", box_min is not None or box_max is not None),
                                ("sphere", sphere_center is not None or sphere_radius is not None),
                                ("ids", ids)) if v]
        if len(given) != 1:
            raise InvalidArgument("give exactly one criterion: all, label, candidate, box_min/box_max, "
                                  f"sphere_center+sphere_radius, or ids (got {', '.join(given) or 'none'})")
        kind = given[0]
        cloud = scene.cloud
        if kind == "all":
            mask, recipe = S.select_all(cloud), "all"
        elif kind == "label":
            mask, recipe = S.select_label(scene.labels, scene.label_names, label), f"label {label}"
        elif kind == "candidate":
            if not entry.candidates:
                raise InvalidArgument("no candidates yet for this scene: call find_objects first")
            if candidate not in entry.candidates:
                raise InvalidArgument(f"candidate {candidate} does not exist; candidates: "
                                      f"{', '.join(map(str, sorted(entry.candidates)))}")
            mask = np.zeros(cloud.n, dtype=bool)
            mask[entry.candidates[candidate]] = True
            recipe = f"candidate {candidate}"
        elif kind == "box":
            mask = S.select_box(cloud, box_min or (None,) * 3, box_max or (None,) * 3)
            recipe = f"box {box_min} .. {box_max}"
        elif kind == "sphere":
            if sphere_center is None or sphere_radius is None:
                raise InvalidArgument("a sphere needs both sphere_center and sphere_radius")
            mask = S.select_sphere(cloud, sphere_center, sphere_radius)
            recipe = f"sphere at {sphere_center} r={sphere_radius}"
        else:
            mask = S.select_ids(cloud, ids)
            recipe = f"{len(ids)} ids"
        if op != "new":
            if base is None:
                raise InvalidArgument(f"op={op!r} needs `base`: the selection to combine with")
            base_mask = self.resolve_selection(scene_id, base, owner)
            mask = S.combine(base_mask, mask, op)
            recipe = f"{base} {op} ({recipe})"
        elif base is not None:
            raise InvalidArgument("`base` is only used with op union/intersect/subtract")
        sel = self.add_selection(scene_id, mask, recipe, name=name, owner=owner)
        return self.selection_result(sel, owner, size=size, preview=preview)

    def find_objects(self, scene_id: str, size: int = 320, owner: str = LOCAL_OWNER) -> tuple[dict, list[ImageOut]]:
        from pvfx_mcp import selection as S

        scene = self.scene(scene_id, owner)
        found = S.find_candidates(scene.cloud)
        views = S.set_of_marks(scene.cloud, found, size=size)
        from pvfx_mcp.imaging import contact_sheet

        sheet = contact_sheet([(mv.image, mv.view) for mv in views], columns=len(views),
                              title=f"{len(found.candidates)} candidate objects (numbers = candidate ids)")
        image = snapshots._encode(sheet, "set of marks: " + ", ".join(mv.view for mv in views))
        candidates = {c.id: np.flatnonzero(c.mask) for c in found.candidates}
        self.registry.update_scene(scene_id, lambda e: setattr(e, "candidates", candidates))
        info = {"scene_id": scene_id, **found.as_dict(),
                "next": "select_gaussians(scene_id, candidate=N) for the object the user means"}
        return info, [image]

    def refine_selection(self, selection_id: str, action: str, *, distance=None, box_min=None, box_max=None,
                         gaussian_id=None, tolerance=None, view=None, pixel=None, size: int = 320,
                         name: str | None = None, owner: str = LOCAL_OWNER) -> tuple[dict, list[ImageOut]]:
        from pvfx_mcp import selection as S
        from pvfx_mcp.selection import refine as R

        sel = self.selection(selection_id, owner)
        scene = self.scene(sel.scene_id, owner)
        cloud = scene.cloud
        mask = sel.mask(cloud.n)

        def need(value, what):
            if value is None:
                raise InvalidArgument(f"action {action!r} needs `{what}`")
            return value

        if action == "grow":
            new = R.grow(cloud, mask, need(distance, "distance"))
        elif action == "shrink":
            new = R.shrink(cloud, mask, need(distance, "distance"))
        elif action == "drop_outliers":
            new = R.drop_outliers(cloud, mask)
        elif action == "largest_part":
            new = R.keep_largest_part(cloud, mask)
        elif action in ("add_box", "remove_box"):
            box = S.select_box(cloud, need(box_min, "box_min"), need(box_max, "box_max"))
            new = mask | box if action == "add_box" else mask & ~box
        elif action in ("add_similar_color", "remove_similar_color"):
            similar = R.select_color(cloud, R.color_of(cloud, need(gaussian_id, "gaussian_id")), tolerance or 0.1)
            new = mask | similar if action == "add_similar_color" else mask & ~similar
        elif action == "pick_pixel":
            need(pixel, "pixel")
            v = view or "front"
            snapshots.check_view(v)
            lo, hi = snapshots.robust_bounds(cloud.means)
            camera = snapshots.view_camera(v, lo, hi, size)
            new = mask | R.pick_pixel(cloud, camera, pixel[0], pixel[1], sh_dir_transform=snapshots.sh_transform(scene))
        else:
            raise InvalidArgument(f"unknown action {action!r}")
        recipe = f"{sel.name}: {action}"
        out = self.add_selection(sel.scene_id, new, recipe, name=name, owner=owner)
        info, images = self.selection_result(out, owner, size=size)
        info["changed"] = int((new != mask).sum())
        return info, images


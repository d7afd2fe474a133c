"""Studio operations on selections: the algebra, candidate objects, refinement, previews."""

from __future__ import annotations

import numpy as np

from pvfx_mcp.errors import InvalidArgument, NotFoundError
from pvfx_mcp.scene import Scene
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import LOCAL_OWNER, ImageOut, SelectionEntry
from pvfx_mcp.selection.completeness import COMPLETE_ADVICE, completeness, removed_weight, share_text
from pvfx_mcp.studio.facts import selection_facts

LEFT_BEHIND_SHOWN = 0.02  # above this share of visible weight left behind, results show a preview of it
REMOVED_WARNING = 0.05  # a shrinking operation removing more than this share of visible weight warns


class SelectionOps:
    """Mixed into Studio: uses its registry, workspace and lookups."""

    def _selection_summary(self, sel: SelectionEntry, scene: Scene) -> dict:
        out = {"selection_id": sel.id, "name": sel.name, "scene_id": sel.scene_id, "recipe": sel.recipe,
               **selection_facts(scene.cloud, sel.mask(scene.cloud.n))}
        if sel.forward is not None:
            out["forward"] = list(sel.forward)
        return out

    def add_selection(self, scene_id: str, mask: np.ndarray, recipe: str, name: str | None = None,
                      owner: str = LOCAL_OWNER, forward=None) -> SelectionEntry:
        """Store a selection mask as a new named selection (acknowledged on return)."""
        self.scene_entry(scene_id, owner)
        indices = np.flatnonzero(mask).astype(np.int64)
        label = (name or f"selection {sum(1 for s in self.registry.selection_list() if s.owner == owner) + 1}")[:80]
        sel = SelectionEntry(id=self.workspace.new_id("sel"), scene_id=scene_id, name=label, owner=owner,
                             indices=indices, recipe=recipe[:500], forward=_forward(forward))
        return self.registry.add_selection(sel, n_total=len(mask))

    def selection_ref(self, ref: str, owner: str = LOCAL_OWNER, scene_id: str | None = None) -> SelectionEntry:
        """A selection by id or by name, the one rule every tool uses for selection arguments.

        A name matches exactly, else ignoring case; among selections sharing it the latest wins
        (the caller's own before those of a shared scene). Without ``scene_id`` a name used on
        two scenes is ambiguous and refused.
        """
        if ref in self.registry.selections:
            return self.selection(ref, owner)  # visibility checked there
        text = str(ref).strip()
        visible = [s for s in self.registry.selection_list()
                   if (scene_id is None or s.scene_id == scene_id)
                   and self._visible(s.owner, owner, self._scene_shared(s.scene_id))]
        for same in (lambda s: s.name == text, lambda s: s.name.lower() == text.lower()):
            named = [s for s in visible if same(s)]
            if not named:
                continue
            scenes = sorted({s.scene_id for s in named})
            if len(scenes) > 1:
                raise InvalidArgument(f"the name {text!r} is used on scenes {', '.join(scenes)}: give the "
                                      "selection id instead")
            return max(named, key=lambda s: (s.owner == owner, s.created))
        where = f" on scene {scene_id}" if scene_id else ""
        known = ", ".join(f"{s.id} ({s.name})" for s in visible) or "none"
        raise NotFoundError(f"unknown selection {ref!r}{where}: no selection id or name like that; known: {known}")

    def _selection_by_name(self, scene_id: str, name: str, owner: str) -> SelectionEntry:
        return self.selection_ref(name, owner, scene_id=scene_id)

    def resolve_selection(self, scene_id: str, selection: str | None, owner: str = LOCAL_OWNER) -> np.ndarray:
        """A mask from a selection id or name on that scene; None = the whole scene."""
        scene = self.scene(scene_id, owner)
        if selection is None:
            return np.ones(scene.cloud.n, dtype=bool)
        sel = self.selection_ref(selection, owner, scene_id=scene_id)
        if sel.scene_id != scene_id:
            raise InvalidArgument(f"selection {sel.id} belongs to scene {sel.scene_id}, not {scene_id}")
        return sel.mask(scene.cloud.n)

    def selection_result(self, sel: SelectionEntry, owner: str = LOCAL_OWNER, size: int = 320,
                         preview: bool = True) -> tuple[dict, list[ImageOut]]:
        scene = self.scene(sel.scene_id, owner)
        info = self._selection_summary(sel, scene)
        if info["count"] == 0:
            info["warning"] = "the selection is empty: widen the box, check the label, or use find_objects"
        mask = sel.mask(scene.cloud.n)
        images = [snapshots.selection_preview(scene, mask, size=size)] if preview and info["count"] else []
        for img in images:
            self.shown(info, img, sel.scene_id, owner)
        if 0 < info["count"] < scene.cloud.n:
            left = completeness(scene.cloud, mask)
            info["left_behind"] = {**left.to_dict(), "summary": left.summary()}
            if preview and (left.inside_share > LEFT_BEHIND_SHOWN or left.around_share > LEFT_BEHIND_SHOWN):
                shot = snapshots.selection_preview(scene, left.inside | left.around, size=min(size, 256))
                shot.caption = "left behind if it moves: unselected Gaussians inside and just around it"
                info["left_behind"]["preview_sheet_id"] = self.sheets.remember(owner, sel.scene_id, shot.sheet_map)
                images.append(shot)
        return info, images

    def select(self, scene_id: str, *, all: bool = False, label: str | None = None, candidate: int | None = None,
               box_min=None, box_max=None, sphere_center=None, sphere_radius=None, ids=None, op: str = "new",
               base: str | None = None, name: str | None = None, preview: bool = True, size: int = 320,
               owner: str = LOCAL_OWNER, support: int | None = None, forward=None,
               selection: str | None = None) -> tuple[dict, list[ImageOut]]:
        from pvfx_mcp import selection as S

        scene = self.scene(scene_id, owner)
        entry = self.scene_entry(scene_id, owner)
        given = [k for k, v in (("all", all or None), ("label", label), ("candidate", candidate),
                                ("support", support is not None or None),
                                ("box", box_min is not None or box_max is not None),
                                ("sphere", sphere_center is not None or sphere_radius is not None),
                                ("ids", ids), ("selection", selection)) if v]
        if len(given) != 1:
            raise InvalidArgument("give exactly one criterion: all, label, candidate, support, box_min/box_max, "
                                  f"sphere_center+sphere_radius, ids or selection (got {', '.join(given) or 'none'})")
        kind = given[0]
        cloud = scene.cloud
        if kind == "all":
            mask, recipe = S.select_all(cloud), "all"
        elif kind == "label":
            mask, recipe = S.select_label(scene.labels, scene.label_names, label), f"label {label}"
        elif kind == "candidate":
            # find_objects' numbers; before any find_objects call, the layout's (the same detector and numbers).
            found = entry.candidates or {c.id: np.flatnonzero(c.mask)
                                         for c in self.scene_layout(scene_id, owner).candidates.candidates}
            if candidate not in found:
                raise InvalidArgument(f"candidate {candidate} does not exist; candidates: "
                                      f"{', '.join(map(str, sorted(found))) or 'none'}")
            mask = np.zeros(cloud.n, dtype=bool)
            mask[found[candidate]] = True
            recipe = f"candidate {candidate}"
        elif kind == "selection":  # a stored selection, e.g. to subtract it from `base`
            other = self.selection_ref(selection, owner, scene_id=scene_id)
            mask, recipe = self.resolve_selection(scene_id, other.id, owner), f"selection {other.name}"
        elif kind == "support":
            mask, recipe = self.support_mask(scene_id, support, owner), f"support {support}"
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
        sel = self.add_selection(scene_id, mask, recipe, name=name, owner=owner, forward=forward)
        return self.selection_result(sel, owner, size=size, preview=preview)

    def find_objects(self, scene_id: str, size: int = 320, owner: str = LOCAL_OWNER, progress=None,
                     should_stop=None) -> tuple[dict, list[ImageOut]]:
        """Candidates and their set of marks; ``should_stop()`` (the MCP layer's cancellation) is checked
        between the clustering and each view, ``progress`` told before each."""
        from pvfx_mcp import selection as S

        progress = progress or (lambda *a: None)
        should_stop = should_stop or (lambda: False)
        scene = self.scene(scene_id, owner)
        from pvfx_mcp.selection.marks import MARK_VIEWS

        steps = 1 + len(MARK_VIEWS)
        progress(0, steps, "finding candidate objects")
        found = S.find_candidates(scene.cloud)
        views = S.set_of_marks(scene.cloud, found, size=size, progress=lambda i, v: progress(1 + i, steps, v),
                               should_stop=should_stop)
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
                         name: str | None = None, owner: str = LOCAL_OWNER, sheet: str | None = None,
                         cell: int | None = None) -> tuple[dict, list[ImageOut]]:
        from pvfx_mcp import selection as S
        from pvfx_mcp.selection import refine as R

        picked = None
        sel = self.selection_ref(selection_id, owner)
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
        elif action == "complete":  # what would be left behind inside its volume (see left_behind)
            before = completeness(cloud, mask)
            new = mask | before.inside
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
            if sheet is not None:  # a pixel of the image the caller saw, through the sheet's layout
                sheet_scene, camera, u, v, picked = self.sheets.camera_pixel(owner, sheet, pixel, cell)
                if sheet_scene != sel.scene_id:
                    raise InvalidArgument(f"{sheet} shows scene {sheet_scene}, not this selection's {sel.scene_id}")
            elif cell is not None:
                raise InvalidArgument("`cell` needs `sheet` (the sheet_id of the image you were shown)")
            else:  # a bare camera image of the scene from `view` at `size`
                snapshots.check_view(view or "front")
                lo, hi = snapshots.robust_bounds(cloud.means)
                camera = snapshots.view_camera(view or "front", lo, hi, size)
                u, v = pixel[0], pixel[1]
            hit = R.pick_pixel(cloud, camera, u, v, sh_dir_transform=snapshots.sh_transform(scene))
            if not hit.any():
                raise InvalidArgument(f"pixel {list(pixel)} shows only background: pick a pixel on the object")
            new = mask | hit
        else:
            raise InvalidArgument(f"unknown action {action!r}")
        recipe = f"{sel.name}: {action}"
        out = self.add_selection(sel.scene_id, new, recipe, name=name, owner=owner,
                                 forward=sel.forward if name else None)
        info, images = self.selection_result(out, owner, size=size)
        info["changed"] = int((new != mask).sum())
        if action == "complete" and "left_behind" in info and \
                info["left_behind"]["inside"]["visible_weight_share"] >= before.inside_share > 0.02:
            # the selection's volume fills up again as it grows: it is a piece of something larger (a card cut
            # from a deck), and every further 'complete' would take in more of it (a user test looped on this)
            after = info["left_behind"]["inside"]["visible_weight_share"]
            info["warning"] = (f"complete took in {info['changed']} Gaussians, yet what its volume holds unselected "
                               f"went from {share_text(before.inside_share)} to {share_text(after)}: this "
                               "selection is a piece of something larger that fills it, and completing again "
                               f"would take in more of that. To move only this piece, use {sel.id} (before this "
                               "step) and accept what stays where it was cut, or cut it more tightly "
                               "(select_gaussians with a box)")
            info["left_behind"]["summary"] = info["left_behind"]["summary"].removesuffix(COMPLETE_ADVICE)
        if (mask & ~new).any():  # a shrinking operation says what it took away, in what shows
            info["removed"] = removed_weight(cloud, mask, new)
            if info["removed"]["visible_weight_share"] > REMOVED_WARNING:
                info["warning"] = (f"this removed {info['removed']['visible_weight_share']:.0%} of the selection's "
                                   "visible weight (opacity x area): check the preview; the removed Gaussians "
                                   "would stay behind when it moves")
        if picked is not None:
            info["picked"] = {**picked, "gaussians": int(hit.sum())}
        return info, images


def _forward(forward):
    """A model-stated front direction as a 3-tuple (the vertical part is ignored later), or None."""
    if forward is None:
        return None
    try:
        v = tuple(float(x) for x in forward)
    except (TypeError, ValueError):
        raise InvalidArgument(f"forward must be [x, y, z] (got {forward!r})") from None
    if len(v) != 3 or not all(np.isfinite(v)) or np.hypot(v[0], v[1]) < 1e-9:
        raise InvalidArgument(f"forward must be a horizontal direction [x, y, z] with x or y non-zero (got {forward!r})")
    return v

"""The core API a session drives: scenes, selections, animations, renders, scores.

No MCP here: the server's tools, the CLI demo and the tests call these
methods. Every method validates its arguments before it changes anything, so
a call that raises (a ``PvfxError`` with an actionable message) leaves the
state as it was. Each acknowledged change is written to the workspace.

Ownership: every object has an ``owner`` (a connection's namespace). A caller
sees and uses only its own objects, or ones shared on purpose.
"""

from __future__ import annotations

import json
import logging
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

import prompts
from pvfx_mcp.animation import Animation, compute_diagnostics, parse_plan, version_diff
from pvfx_mcp.animation.apply import frozen_inputs
from pvfx_mcp.errors import InvalidArgument, NotFoundError, PvfxError
from pvfx_mcp.executor import FieldExecutor, FieldFailure, FieldRefused, compile_field
from pvfx_mcp.executor.contract import CONTRACT_MARKDOWN
from pvfx_mcp.scene import DEFAULT_SCENE_NAMES, Scene, load_default_scene, load_scene_file
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import LOCAL_OWNER, SceneEntry, SelectionEntry
from pvfx_mcp.studio.facts import r, scene_facts, selection_facts
from pvfx_mcp.workspace import AllowedRoots, Workspace

log = logging.getLogger(__name__)

Progress = Callable[[float, float, str], None]
MAX_HYPOTHESES = 8


@dataclass
class ImageOut:
    """An image for a client: encoded bytes plus what it shows."""

    caption: str
    data: bytes
    mime: str
    width: int
    height: int


def _nop_progress(done: float, total: float, message: str) -> None:
    return None


class Studio:
    def __init__(self, workspace: Workspace, policy: AllowedRoots | None = None,
                 executor: FieldExecutor | None = None, field_timeout_s: float = 2.0):
        self.workspace = workspace
        self.policy = policy or AllowedRoots.configure(workspace=workspace.root)
        self.executor = executor or FieldExecutor(timeout_s=field_timeout_s)
        self._lock = threading.RLock()
        self.scenes: dict[str, SceneEntry] = {}
        self.selections: dict[str, SelectionEntry] = {}
        self.animations: dict[str, Animation] = {}
        self.animation_owner: dict[str, str] = {}
        from pvfx_mcp.export.jobs import JobRunner

        self.jobs = JobRunner()
        self.job_owner: dict[str, str] = {}
        self._restore()

    # ------------------------------------------------------------------ persistence
    def _restore(self) -> None:
        """Bring back everything a previous process acknowledged (scenes load lazily)."""
        state = self.workspace.load_all()
        for scene_id, rec in state.scenes.items():
            self.scenes[scene_id] = SceneEntry(
                id=scene_id, name=rec.get("name", scene_id), owner=rec.get("owner", LOCAL_OWNER),
                source=rec["source"], up=rec.get("up"), center=bool(rec.get("center", False)),
                shared=bool(rec.get("shared", False)))
        for (scene_id, sel_id), sel in state.selections.items():
            meta = sel.meta
            self.selections[sel_id] = SelectionEntry(
                id=sel_id, scene_id=scene_id, name=meta.get("name", sel_id), owner=meta.get("owner", LOCAL_OWNER),
                indices=np.asarray(sel.indices, dtype=np.int64), recipe=meta.get("recipe", ""))
        for anim_id, text in state.animations.items():
            try:
                envelope = json.loads(text)
                anim = Animation.model_validate(envelope["animation"])
            except Exception as exc:  # a record from an incompatible version: keep going
                log.warning("skipping unreadable animation %s: %s", anim_id, exc)
                continue
            self.animations[anim.id] = anim
            self.animation_owner[anim.id] = envelope.get("owner", LOCAL_OWNER)
        if self.scenes:
            log.info("restored %d scenes, %d selections, %d animations", len(self.scenes),
                     len(self.selections), len(self.animations))

    def _save_animation(self, anim: Animation) -> None:
        # The owner travels beside the model (bundles exported later carry no owner).
        envelope = {"owner": self.animation_owner[anim.id], "animation": anim.model_dump(mode="json")}
        self.workspace.save_animation(anim.id, json.dumps(envelope))

    def _save_render(self, object_id: str, image: "ImageOut") -> None:
        self.workspace.save_render(f"{object_id}.jpg", image.data)

    def latest_render(self, object_id: str) -> bytes | None:
        path = self.workspace.render_dir() / f"{object_id}.jpg"
        return path.read_bytes() if path.exists() else None

    # ------------------------------------------------------------------ lookups
    @staticmethod
    def _visible(obj_owner: str, owner: str, shared: bool = False) -> bool:
        return obj_owner == owner or shared

    def scene_entry(self, scene_id: str, owner: str = LOCAL_OWNER) -> SceneEntry:
        entry = self.scenes.get(scene_id)
        if entry is None or not self._visible(entry.owner, owner, entry.shared):
            known = ", ".join(e.id for e in self.scenes.values() if self._visible(e.owner, owner, e.shared))
            raise NotFoundError(f"unknown scene_id {scene_id!r}; loaded scenes: {known or 'none (call load_scene first)'}")
        return entry

    def scene(self, scene_id: str, owner: str = LOCAL_OWNER) -> Scene:
        entry = self.scene_entry(scene_id, owner)
        with entry._lock:
            if entry._scene is None:
                entry._scene = self._load(entry.source, entry.up, entry.center)
        return entry._scene

    def selection(self, selection_id: str, owner: str = LOCAL_OWNER) -> SelectionEntry:
        sel = self.selections.get(selection_id)
        if sel is None or not self._visible(sel.owner, owner, self._scene_shared(sel.scene_id)):
            known = ", ".join(s.id for s in self.selections.values() if s.owner == owner)
            raise NotFoundError(f"unknown selection_id {selection_id!r}; known: {known or 'none'}")
        return sel

    def _scene_shared(self, scene_id: str) -> bool:
        e = self.scenes.get(scene_id)
        return bool(e and e.shared)

    def animation(self, animation_id: str, owner: str = LOCAL_OWNER) -> Animation:
        anim = self.animations.get(animation_id)
        if anim is None or not self._visible(self.animation_owner.get(animation_id, ""), owner,
                                             self._scene_shared(anim.scene_id)):
            known = ", ".join(a for a, o in self.animation_owner.items() if o == owner)
            raise NotFoundError(f"unknown animation_id {animation_id!r}; known: {known or 'none (call propose_phases first)'}")
        return anim

    # ------------------------------------------------------------------ scenes
    @staticmethod
    def _is_builtin(path: str) -> str | None:
        name = path.removeprefix("builtin:")
        return name if name in DEFAULT_SCENE_NAMES or path in ("default", "builtin:default") else None

    def _load(self, source: str, up: str | None, center: bool) -> Scene:
        builtin = self._is_builtin(source)
        if builtin is not None:
            name = DEFAULT_SCENE_NAMES[0] if builtin in ("default",) else builtin
            return load_default_scene(name)
        return load_scene_file(source, up=up, center=center)

    def load_scene(self, path: str, up: str | None = None, name: str | None = None, center: bool = False,
                   owner: str = LOCAL_OWNER, overview: bool = True, size: int = 320) -> tuple[dict, list[ImageOut]]:
        if not isinstance(path, str) or not path.strip():
            raise InvalidArgument("path is empty: give a .ply or .splat path, or 'tabletop' for the built-in scene")
        builtin = self._is_builtin(path.strip())
        if builtin is not None:
            source = f"builtin:{DEFAULT_SCENE_NAMES[0] if builtin == 'default' else builtin}"
        else:
            source = str(self.policy.check_read(path.strip()))
        scene = self._load(source, up, center)
        with self._lock:
            scene_id = self.workspace.new_id("scn")
            entry = SceneEntry(id=scene_id, name=(name or scene.name or Path(source).stem)[:80], owner=owner,
                               source=source, up=up, center=center, _scene=scene)
            self.workspace.save_scene_record(scene_id, entry.record())
            self.scenes[scene_id] = entry
        info = {"scene_id": scene_id, "name": entry.name, "source": source, **scene_facts(scene)}
        images = [snapshots.scene_overview(scene, size=size)] if overview else []
        return info, images

    def list_scenes(self, owner: str = LOCAL_OWNER) -> list[dict]:
        out = []
        for e in self.scenes.values():
            if self._visible(e.owner, owner, e.shared):
                out.append({"scene_id": e.id, "name": e.name, "source": e.source,
                            "selections": [s.id for s in self.selections.values() if s.scene_id == e.id],
                            "animations": [a.id for a in self.animations.values() if a.scene_id == e.id]})
        return out

    def describe_scene(self, scene_id: str, owner: str = LOCAL_OWNER) -> dict:
        entry = self.scene_entry(scene_id, owner)
        scene = self.scene(scene_id, owner)
        return {"scene_id": scene_id, "name": entry.name, "source": entry.source, **scene_facts(scene),
                "selections": [self._selection_summary(s, scene) for s in self.selections.values()
                               if s.scene_id == scene_id],
                "animations": [{"animation_id": a.id, "description": a.description}
                               for a in self.animations.values() if a.scene_id == scene_id]}

    def share_scene(self, scene_id: str, shared: bool, owner: str = LOCAL_OWNER) -> dict:
        entry = self.scene_entry(scene_id, owner)
        if entry.owner != owner:
            raise InvalidArgument(f"scene {scene_id} belongs to another client; only its owner can share it")
        with self._lock:
            entry.shared = bool(shared)
            self.workspace.save_scene_record(scene_id, entry.record())
        return {"scene_id": scene_id, "shared": entry.shared}

    # ------------------------------------------------------------------ selections
    def _selection_summary(self, sel: SelectionEntry, scene: Scene) -> dict:
        return {"selection_id": sel.id, "name": sel.name, "scene_id": sel.scene_id, "recipe": sel.recipe,
                **selection_facts(scene.cloud, sel.mask(scene.cloud.n))}

    def add_selection(self, scene_id: str, mask: np.ndarray, recipe: str, name: str | None = None,
                      owner: str = LOCAL_OWNER) -> SelectionEntry:
        """Store a selection mask as a new named selection (acknowledged on return)."""
        self.scene_entry(scene_id, owner)
        indices = np.flatnonzero(mask).astype(np.int64)
        with self._lock:
            sel_id = self.workspace.new_id("sel")
            label = (name or f"selection {len(self.selections) + 1}")[:80]
            sel = SelectionEntry(id=sel_id, scene_id=scene_id, name=label, owner=owner, indices=indices,
                                 recipe=recipe[:500])
            self.workspace.save_selection(scene_id, sel_id, indices, sel.record(), n_total=len(mask))
            self.selections[sel_id] = sel
        return sel

    def _selection_by_name(self, scene_id: str, name: str, owner: str) -> SelectionEntry:
        named = [s for s in self.selections.values() if s.scene_id == scene_id and s.name == name
                 and s.owner == owner]
        if not named:
            self.selection(name, owner)  # raises with the list of known ids
        return named[-1]

    def resolve_selection(self, scene_id: str, selection: str | None, owner: str = LOCAL_OWNER) -> np.ndarray:
        """A mask from a selection id or name on that scene; None = the whole scene."""
        scene = self.scene(scene_id, owner)
        if selection is None:
            return np.ones(scene.cloud.n, dtype=bool)
        sel = self.selections.get(selection) or self._selection_by_name(scene_id, selection, owner)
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
        entry = self.scene_entry(scene_id, owner)
        found = S.find_candidates(scene.cloud)
        views = S.set_of_marks(scene.cloud, found, size=size)
        from pvfx_mcp.imaging import contact_sheet

        sheet = contact_sheet([(mv.image, mv.view) for mv in views], columns=len(views),
                              title=f"{len(found.candidates)} candidate objects (numbers = candidate ids)")
        image = snapshots._encode(sheet, "set of marks: " + ", ".join(mv.view for mv in views))
        with self._lock:
            entry.candidates = {c.id: np.flatnonzero(c.mask) for c in found.candidates}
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

    # ------------------------------------------------------------------ animations
    def object_facts(self, scene_id: str, selection_id: str | None, owner: str = LOCAL_OWNER) -> dict:
        scene = self.scene(scene_id, owner)
        mask = self.resolve_selection(scene_id, selection_id, owner)
        facts = selection_facts(scene.cloud, mask)
        facts["up_axis_in_file"] = scene.frame.up_axis
        facts["frame"] = "+z up, +x forward, +y left; scene units"
        facts["views"] = list(snapshots.VIEW_NAMES)
        return facts

    def design_instructions(self, scene_id: str, selection_id: str | None, description: str | None,
                            owner: str = LOCAL_OWNER) -> dict:
        facts = self.object_facts(scene_id, selection_id, owner)
        return {"stage": "design", "description": description, "object": facts,
                "instructions": prompts.load("design") + "\n\n" + prompts.load("behaviour"),
                "next": "call propose_phases again with `phases` (and optional `constraints`)"}

    def field_guidance(self, anim: Animation, owner: str) -> dict:
        scene = self.scene(anim.scene_id, owner)
        mask = self.resolve_selection(anim.scene_id, anim.selection_id, owner)
        xyz = scene.cloud.means[mask]
        lo, hi = xyz.min(axis=0), xyz.max(axis=0)
        ctx = {"n": int(mask.sum()), "bbox_min": r(lo), "bbox_max": r(hi), "center": r((lo + hi) / 2),
               "extent": r(hi - lo), "duration": anim.duration, "seed": anim.seed}
        return {"ctx": ctx, "instructions": prompts.render("field_code", contract=CONTRACT_MARKDOWN)}

    def propose_phases(self, scene_id: str | None, description: str, duration: float | None = None,
                       phases: list[dict] | None = None, constraints: list[dict] | None = None,
                       selection_id: str | None = None, animation_id: str | None = None,
                       seed: int = 7, owner: str = LOCAL_OWNER) -> dict:
        if animation_id is not None:
            anim = self.animation(animation_id, owner)
            scene_id, selection_id = anim.scene_id, anim.selection_id
        elif scene_id is None:
            raise InvalidArgument("give scene_id (to start an animation) or animation_id (to update one)")
        self.scene_entry(scene_id, owner)
        if not phases:
            return self.design_instructions(scene_id, selection_id, description, owner)
        if duration is None:
            duration = anim.duration if animation_id is not None else 4.0
        plan = parse_plan({"description": description or (anim.description if animation_id else "animation"),
                           "duration": duration, "phases": phases, "constraints": constraints or []})
        mask = self.resolve_selection(scene_id, selection_id, owner)
        if not mask.any():
            raise InvalidArgument("the selection is empty: select the object first (select_gaussians)")
        if selection_id is None:  # the whole scene, stored as a selection so the animation can name it
            selection_id = self.add_selection(scene_id, mask, "all", name="all", owner=owner).id
        else:
            selection_id = self.selection(selection_id, owner).id if selection_id in self.selections else \
                self._selection_by_name(scene_id, selection_id, owner).id
        with self._lock:
            if animation_id is None:
                anim = Animation(id=self.workspace.new_id("anim"), scene_id=scene_id, selection_id=selection_id,
                                 selection_count=int(mask.sum()), description=plan.description,
                                 duration=plan.duration, seed=seed)
                self.animation_owner[anim.id] = owner
            else:
                anim = self.animations[animation_id].model_copy(deep=True)
            anim.add_plan(plan)
            self._save_animation(anim)
            self.animations[anim.id] = anim
        out = {"animation_id": anim.id, "plan_revision": anim.plan_revision, "plan": plan.model_dump(mode="json")}
        out.update(self.field_guidance(anim, owner))
        out["next"] = ("write the fields and call set_field(animation_id, code, hypothesis='A'); "
                       "write a second variant as hypothesis 'B' to compare")
        return out

    def _evaluation_inputs(self, anim: Animation, owner: str):
        scene = self.scene(anim.scene_id, owner)
        mask = self.resolve_selection(anim.scene_id, anim.selection_id, owner)
        return scene, mask

    def _diagnose(self, anim: Animation, program, owner: str) -> dict:
        """Dry-run the whole selection at the phase boundaries (the shapes and errors renders will meet),
        then the diagnostics (per phase numbers, constraints, flicker). Raises PvfxError on a failing field."""
        scene, mask = self._evaluation_inputs(anim, owner)
        xyz, rgb, alpha = frozen_inputs(scene.cloud.subset(mask))
        try:
            self.executor.evaluate(program, xyz, rgb, alpha, self.default_times(anim), anim.duration, anim.seed)
            report = compute_diagnostics(scene.cloud, mask, program, self.executor, anim.current_plan, anim.seed)
        except FieldFailure as exc:
            raise PvfxError(_field_error_text(exc)) from None
        out = report.to_dict()
        out["summary"] = report.summary()
        return out

    def set_field(self, animation_id: str, code: str, hypothesis: str = "A", parent_version: int | None = None,
                  feedback: str | None = None, owner: str = LOCAL_OWNER) -> dict:
        anim = self.animation(animation_id, owner)
        hyp_name = _hypothesis_name(hypothesis)
        if hyp_name not in anim.hypotheses and len(anim.hypotheses) >= MAX_HYPOTHESES:
            raise InvalidArgument(f"at most {MAX_HYPOTHESES} hypotheses per animation; reuse one of "
                                  f"{', '.join(anim.hypotheses)}")
        if parent_version is not None:
            anim.hypothesis(hyp_name).version(parent_version)  # a clear error before any work
        try:
            program = compile_field(code)
        except FieldRefused as exc:
            raise PvfxError(_field_error_text(exc)) from None
        diagnostics = self._diagnose(anim, program, owner)
        origin = "feedback" if feedback else ("auto_refine" if parent_version is not None else "initial")
        with self._lock:
            updated = self.animations[anim.id].model_copy(deep=True)
            version = updated.add_version(hyp_name, program.source, origin=origin, parent=parent_version,
                                          feedback=feedback, functions=sorted(program.functions))
            updated.set_diagnostics(hyp_name, version.number, diagnostics)
            self._save_animation(updated)
            self.animations[anim.id] = updated
        return {"animation_id": anim.id, "hypothesis": hyp_name, "version": version.number,
                "parent": version.parent, "origin": origin, "functions": sorted(program.functions),
                "summary": diagnostics["summary"], "checks": _checks(diagnostics),
                "next": "render_snapshots(animation_id) to look at it, then score(...); "
                        "diagnose(...) has every number"}

    def _program_for(self, anim: Animation, hypothesis: str, version: int | None):
        hyp = anim.hypothesis(_hypothesis_name(hypothesis))
        ver = hyp.version(version) if version is not None else hyp.current_version()
        if ver is None:
            raise InvalidArgument(f"hypothesis {hyp.name!r} has no field code yet: call set_field")
        return hyp, ver, compile_field(ver.code)

    @staticmethod
    def _best_or_first(anim: Animation) -> str:
        """The best-scored hypothesis, else the first with code (what refine and export act on by default)."""
        best = anim.best() or next((h for h in anim.hypotheses.values() if h.versions), None)
        if best is None:
            raise InvalidArgument(f"animation {anim.id} has no field code yet: call set_field first")
        return best.name

    def default_times(self, anim: Animation, count: int = 5) -> list[float]:
        plan = anim.current_plan
        marks = sorted({0.0, plan.duration, *[p.end for p in plan.phases]})
        if len(marks) < count:
            extra = np.linspace(0.0, plan.duration, count).tolist()
            marks = sorted(set(round(m, 3) for m in marks + extra))
        if len(marks) > count:
            idx = np.linspace(0, len(marks) - 1, count).round().astype(int)
            marks = [marks[i] for i in idx]
        return [round(float(m), 3) for m in marks]

    def render_snapshots(self, animation_id: str | None = None, scene_id: str | None = None,
                         hypotheses: Sequence[str] | None = None, times: Sequence[float] | None = None,
                         views: Sequence[str] | None = None, size: int = 320, version: int | None = None,
                         selection_id: str | None = None, owner: str = LOCAL_OWNER,
                         progress: Progress = _nop_progress) -> tuple[dict, list[ImageOut]]:
        views = list(views or ["front"])
        for v in views:
            snapshots.check_view(v)
        if animation_id is None:
            if scene_id is None:
                raise InvalidArgument("give animation_id (to see an animation) or scene_id (to see a scene)")
            scene = self.scene(scene_id, owner)
            mask = self.resolve_selection(scene_id, selection_id, owner) if selection_id else None
            image = snapshots.static_sheet(scene, views, size=size, mask=mask, progress=progress)
            self._save_render(scene_id, image)
            return {"scene_id": scene_id, "views": views, "width": image.width, "height": image.height}, [image]
        anim = self.animation(animation_id, owner)
        names = list(hypotheses or [h for h, hyp in anim.hypotheses.items() if hyp.versions][:4])
        if not names:
            raise InvalidArgument(f"animation {animation_id} has no field code yet: call set_field first")
        if version is not None and len(names) != 1:
            raise InvalidArgument("`version` needs exactly one hypothesis")
        programs = []
        for name in names:
            hyp, ver, program = self._program_for(anim, name, version)
            programs.append((f"{hyp.name} v{ver.number}", program))
        t_list = [float(t) for t in (times if times else self.default_times(anim))]
        for t in t_list:
            if not (0.0 <= t <= anim.duration) or not np.isfinite(t):
                raise InvalidArgument(f"time {t} is outside [0, {anim.duration}] (the animation's duration)")
        if len(t_list) * len(views) * len(programs) > snapshots.MAX_CELLS:
            raise InvalidArgument(f"{len(programs)} hypotheses x {len(views)} views x {len(t_list)} times is more than "
                                  f"{snapshots.MAX_CELLS} cells: ask for fewer times or views")
        scene, mask = self._evaluation_inputs(anim, owner)
        try:
            image, meta = snapshots.animation_sheet(scene, mask, programs, self.executor, t_list, views, size,
                                                    duration=anim.duration, seed=anim.seed, progress=progress,
                                                    title=anim.description)
        except FieldFailure as exc:
            raise PvfxError(_field_error_text(exc)) from None
        self._save_render(animation_id, image)
        info = {"animation_id": animation_id, "hypotheses": [p[0] for p in programs], "times": t_list,
                "views": views, "width": image.width, "height": image.height, **meta,
                "next": "score(animation_id, hypothesis, score 0-100, critique) for each hypothesis"}
        return info, [image]

    def score(self, animation_id: str, hypothesis: str, score: int, critique: str = "", by: str = "model",
              version: int | None = None, owner: str = LOCAL_OWNER) -> dict:
        anim = self.animation(animation_id, owner)
        if by not in ("model", "user"):
            raise InvalidArgument("by must be 'model' or 'user'")
        with self._lock:
            updated = anim.model_copy(deep=True)
            updated.record_score(_hypothesis_name(hypothesis), int(score), critique[:4000], by=by, version=version)
            self._save_animation(updated)
            self.animations[anim.id] = updated
        return self.ranking(animation_id, owner)

    def ranking(self, animation_id: str, owner: str = LOCAL_OWNER) -> dict:
        anim = self.animation(animation_id, owner)
        best = anim.best()
        rows = []
        for h in anim.ranking():
            s = h.latest_score()
            rows.append({"hypothesis": h.name, "version": h.current, "score": s.score if s else None,
                         "critique": s.critique if s else None})
        return {"animation_id": animation_id, "ranking": rows, "best": best.name if best else None,
                "best_version": best.current if best else None}

    def refine(self, animation_id: str, hypothesis: str | None = None, feedback: str | None = None,
               views: Sequence[str] | None = None, size: int = 256, owner: str = LOCAL_OWNER,
               progress: Progress = _nop_progress) -> tuple[dict, list[ImageOut]]:
        anim = self.animation(animation_id, owner)
        hypothesis = hypothesis or self._best_or_first(anim)
        hyp, ver, _ = self._program_for(anim, hypothesis, None)
        stage = "refine_feedback" if feedback else "refine_auto"
        info, images = self.render_snapshots(animation_id, hypotheses=[hyp.name], views=views or ["front", "left"],
                                             size=size, owner=owner, progress=progress)
        out = {"stage": stage, "animation_id": animation_id, "hypothesis": hyp.name, "version": ver.number,
               "description": anim.description, "plan": anim.current_plan.model_dump(mode="json"),
               "code": ver.code, "diagnostics": (ver.diagnostics or {}).get("summary", ""),
               "feedback": feedback, "instructions": prompts.load(stage),
               "scores": [s.model_dump(mode="json") for s in hyp.scores if s.version == ver.number],
               "next": (f"set_field(animation_id='{animation_id}', hypothesis='{hyp.name}', "
                        f"parent_version={ver.number}" + (", feedback=<the user's words>" if feedback else "")
                        + ", code=<the rewritten fields>)"),
               "frames": {k: info[k] for k in ("times", "views")}}
        return out, images

    def versions(self, animation_id: str, hypothesis: str, owner: str = LOCAL_OWNER) -> dict:
        anim = self.animation(animation_id, owner)
        hyp = anim.hypothesis(_hypothesis_name(hypothesis))
        return {"animation_id": animation_id, "hypothesis": hyp.name, "current": hyp.current,
                "versions": [{"version": v.number, "parent": v.parent, "origin": v.origin, "feedback": v.feedback,
                              "functions": v.functions, "created_at": str(v.created_at),
                              "scores": [s.score for s in hyp.scores if s.version == v.number],
                              "constraints_ok": all(c.get("passed", True) for c in
                                                    (v.diagnostics or {}).get("constraints", []))}
                             for v in hyp.versions]}

    def compare_versions(self, animation_id: str, hypothesis: str, a: int, b: int, owner: str = LOCAL_OWNER) -> dict:
        anim = self.animation(animation_id, owner)
        hyp = anim.hypothesis(_hypothesis_name(hypothesis))
        va, vb = hyp.version(a), hyp.version(b)
        return {"animation_id": animation_id, "hypothesis": hyp.name, "a": a, "b": b,
                "diff": version_diff(va.code, vb.code, f"v{a}", f"v{b}") or "(identical code)",
                "diagnostics": {f"v{a}": (va.diagnostics or {}).get("summary", ""),
                                f"v{b}": (vb.diagnostics or {}).get("summary", "")}}

    def revert(self, animation_id: str, hypothesis: str, version: int, owner: str = LOCAL_OWNER) -> dict:
        anim = self.animation(animation_id, owner)
        with self._lock:
            updated = anim.model_copy(deep=True)
            new = updated.revert(_hypothesis_name(hypothesis), version)
            self._save_animation(updated)
            self.animations[anim.id] = updated
        return {"animation_id": animation_id, "hypothesis": _hypothesis_name(hypothesis), "version": new.number,
                "reverted_to": version}

    def diagnose(self, animation_id: str, hypothesis: str = "A", version: int | None = None,
                 owner: str = LOCAL_OWNER) -> dict:
        anim = self.animation(animation_id, owner)
        hyp, ver, program = self._program_for(anim, hypothesis, version)
        if ver.diagnostics and ver.plan_revision == anim.plan_revision:
            diagnostics = dict(ver.diagnostics)  # computed by set_field against the current plan
        else:
            diagnostics = self._diagnose(anim, program, owner)
        return {"animation_id": animation_id, "hypothesis": hyp.name, "version": ver.number,
                "summary": diagnostics.pop("summary"), "diagnostics": diagnostics}

    # ------------------------------------------------------------------ exports
    def export(self, animation_id: str, format: str = "mp4", hypothesis: str | None = None, fps: int = 24,
               width: int = 512, height: int = 512, camera: str = "fixed", view: str = "front",
               owner: str = LOCAL_OWNER) -> dict:
        from pvfx_mcp.studio import exports

        anim = self.animation(animation_id, owner)
        hypothesis = hypothesis or self._best_or_first(anim)
        snapshots.check_view(view)
        hyp, ver, program = self._program_for(anim, hypothesis, None)
        scene, mask = self._evaluation_inputs(anim, owner)
        out_dir = self.workspace.export_dir() / f"{animation_id}_{hyp.name}_v{ver.number}"
        job = exports.make_job(self, anim, hyp.name, ver.number, program, scene, mask, format=format, fps=fps,
                               width=width, height=height, camera=camera, view=view, out_dir=out_dir)
        job_id = self.jobs.submit(f"export {format}", job)
        self.job_owner[job_id] = owner
        return {"job_id": job_id, "format": format, "hypothesis": hyp.name, "version": ver.number,
                "output_dir": str(out_dir), "next": f"job_status(job_id='{job_id}') until state is 'done'"}

    def job_status(self, job_id: str, owner: str = LOCAL_OWNER) -> dict:
        if self.job_owner.get(job_id) != owner:
            raise NotFoundError(f"unknown job_id {job_id!r} (jobs are kept in memory until the server restarts)")
        return self.jobs.status(job_id)

    def import_bundle(self, path: str, owner: str = LOCAL_OWNER) -> dict:
        from pvfx_mcp.export.bundle import load_bundle

        resolved = self.policy.check_read(path)
        bundle = load_bundle(resolved)
        scene_ref = bundle.scene
        info, _ = self.load_scene(scene_ref["source"], up=scene_ref.get("up"), center=bool(scene_ref.get("center")),
                                  name=scene_ref.get("name"), owner=owner, overview=False)
        scene = self.scene(info["scene_id"], owner)
        idx = np.asarray(bundle.selection if bundle.selection is not None else [], dtype=np.int64)
        if len(idx) and (idx.min() < 0 or idx.max() >= scene.cloud.n):
            raise InvalidArgument(f"{path}: the bundle's selection does not fit scene {scene_ref['source']}")
        mask = np.zeros(scene.cloud.n, dtype=bool)
        mask[idx] = True
        sel = self.add_selection(info["scene_id"], mask, "imported from bundle", owner=owner)
        with self._lock:
            anim = bundle.animation.model_copy(deep=True)
            anim.id = self.workspace.new_id("anim")
            anim.scene_id, anim.selection_id = info["scene_id"], sel.id
            self.animation_owner[anim.id] = owner
            self._save_animation(anim)
            self.animations[anim.id] = anim
        return self.describe_animation(anim.id, owner)

    def describe_animation(self, animation_id: str, owner: str = LOCAL_OWNER) -> dict:
        anim = self.animation(animation_id, owner)
        out = {"animation_id": anim.id, "scene_id": anim.scene_id, "selection_id": anim.selection_id,
               "description": anim.description, "duration": anim.duration, "seed": anim.seed,
               "plan_revision": len(anim.plans), "plan": anim.current_plan.model_dump(mode="json"),
               "hypotheses": {name: {"current": h.current, "versions": len(h.versions),
                                     "latest_score": h.latest_score().score if h.latest_score() else None}
                              for name, h in anim.hypotheses.items()}}
        out.update(self.ranking(animation_id, owner))
        return out

    def list_animations(self, owner: str = LOCAL_OWNER) -> list[dict]:
        return [{"animation_id": a.id, "scene_id": a.scene_id, "description": a.description,
                 "hypotheses": list(a.hypotheses)}
                for a in self.animations.values() if self.animation_owner.get(a.id) == owner]

    def close(self) -> None:
        self.jobs.shutdown()
        self.executor.close()


def _hypothesis_name(name: str) -> str:
    name = (name or "").strip()
    if not name or len(name) > 32 or not all(c.isalnum() or c in "-_" for c in name):
        raise InvalidArgument(f"hypothesis names are 1-32 letters, digits, '-' or '_' (got {name!r}); e.g. 'A', 'B'")
    return name


def _checks(diagnostics: dict) -> dict:
    """The pass/fail part of the diagnostics, compact (the summary text carries the numbers)."""
    return {"ok": diagnostics.get("ok"),
            "constraints": [{"kind": c["kind"], "passed": c["passed"], "message": c["message"]}
                            for c in diagnostics.get("constraints", [])],
            "flicker": {k: v["flagged"] for k, v in (diagnostics.get("flicker") or {}).items()}}


def _field_error_text(exc: FieldRefused | FieldFailure) -> str:
    return str(exc)

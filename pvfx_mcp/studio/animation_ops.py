"""Studio operations on animations: plans, field versions, renders, scores, refinement."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from pvfx_mcp import prompts
from pvfx_mcp.animation import Animation, compute_diagnostics, parse_plan, version_diff
from pvfx_mcp.animation import key_times as key_times_mod
from pvfx_mcp.animation.apply import frozen_inputs
from pvfx_mcp.animation.contact import contact_line
from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.executor import compile_field
from pvfx_mcp.selection.completeness import completeness
from pvfx_mcp.executor.budget import FieldBudgetExceeded
from pvfx_mcp.executor.contract import CONTRACT_MARKDOWN, DEFAULT_CALL_BUDGET_S
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import LOCAL_OWNER, ImageOut, Progress, nop_progress, units_for
from pvfx_mcp.studio.facts import r, selection_facts
from pvfx_mcp.studio.track_ops import check_kind, new_track

MAX_HYPOTHESES = 8
BACKGROUND_TRACK = "background"  # the generated track that fills what a leaving object uncovers
FIELD_CALL_BUDGET_S = DEFAULT_CALL_BUDGET_S  # field time one set_field/diagnose may spend (queue time excluded)


class AnimationOps:
    """Mixed into Studio: uses its registry (every change is ``update_animation``), executor and lookups."""

    def object_facts(self, scene_id: str, selection_id: str | None, owner: str = LOCAL_OWNER) -> dict:
        scene = self.scene(scene_id, owner)
        mask = self.resolve_selection(scene_id, selection_id, owner)
        unit_m = self.scene_entry(scene_id, owner).unit_m
        facts = selection_facts(scene.cloud, mask, unit_m)
        facts["unit_m"] = unit_m  # metres per scene unit (None: real size not stated)
        facts["up_axis_in_file"] = scene.frame.up_axis
        facts["frame"] = ("+z up, +x forward (toward the front camera), +y the object's left (on the right of the "
                          "front view); scene units")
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
               "extent": r(hi - lo), "duration": anim.duration, "seed": anim.seed,
               **self.field_ctx_extra(anim.scene_id, owner)}
        return {"ctx": ctx, "instructions": prompts.render("field_code", contract=CONTRACT_MARKDOWN)}

    def field_ctx_extra(self, scene_id: str, owner: str) -> dict:
        """The scene's extra ctx fields for field code (``unit_m`` where its real size was stated)."""
        return {k: v for k, v in units_for(self.scene_entry(scene_id, owner)).items() if v is not None}

    def field_scope(self, scene_id: str, owner: str, budget_s: float | None = None, code: str = ""):
        """The executor scope every field evaluation of a tool call runs in: the caller as owner (fair
        scheduling), one field-time budget, and the scene's extra ctx fields (with the support maps
        where ``code`` lands on supports)."""
        extra = {**self.field_ctx_extra(scene_id, owner), **self.support_ctx_extra(scene_id, code, owner)}
        return self.executor.scope(owner, budget_s=budget_s, ctx_extra=extra)

    def propose_phases(self, scene_id: str | None, description: str, duration: float | None = None,
                       phases: list[dict] | None = None, constraints: list[dict] | None = None,
                       selection_id: str | None = None, animation_id: str | None = None,
                       seed: int = 7, track: str | None = None, track_kind: str = "selection",
                       start: float | None = None, after: str | None = None, track_duration: float | None = None,
                       reads: list[str] | None = None, owner: str = LOCAL_OWNER,
                       background: str | None = None) -> dict:
        """Start an animation (scene_id) or revise one (animation_id). ``track`` names a track: on a new
        animation its first (default ``main``); on an existing one it adds or edits that track (selection,
        kind, timing: ``start`` seconds, ``after`` another track, ``track_duration``) before the plan."""
        if animation_id is not None and track is not None:
            before = next((x for x in self.animation(animation_id, owner).tracks if x.id == track), None)
            self.put_track(animation_id, track, selection_id=selection_id, kind=track_kind, start=start,
                           after=after, duration=track_duration, reads=reads, owner=owner)
            anim = self.animation(animation_id, owner)
            t = anim.track(track)
            if not phases:
                out = self.design_instructions(anim.scene_id, t.selection_id, description, owner)
                out.update({"animation_id": anim.id, "track": self.track_info(anim, t.id),
                            "next": f"write this track's fields: set_field(animation_id, code, track='{t.id}'); "
                                    "or call propose_phases again with `phases` for the whole timeline"})
                if before is not None and before.selection_id != t.selection_id:
                    out["selection_change"] = _swapped(before, t)
                if background is not None:  # a setting: no new plan needed
                    out["background"] = self.set_background(animation_id, background, owner)
                if t.kind == "emitter":  # what an emitter's code looks like, with worked examples
                    out["particles"] = prompts.load("particles")
                    out["next"] = (f"write this emitter's code (PARTICLES = K and particle_centers/colors/opacities"
                                   f"(t, ctx)): set_field(animation_id, code, track='{t.id}')")
                return out
            selection_id = anim.selection_id
        reselect = None
        if animation_id is not None:
            anim = self.animation(animation_id, owner)
            if scene_id is not None and scene_id != anim.scene_id:
                raise InvalidArgument(f"animation {animation_id} animates scene {anim.scene_id}, not {scene_id}: "
                                      "start a new animation (omit animation_id) for another scene")
            if track is None and selection_id is not None and \
                    self.selection_ref(selection_id, owner, anim.scene_id).id != anim.selection_id:
                reselect = self.selection_ref(selection_id, owner, anim.scene_id)  # applied with the new plan
            scene_id, selection_id = anim.scene_id, reselect.id if reselect else anim.selection_id
        elif scene_id is None:
            raise InvalidArgument("give scene_id (to start an animation) or animation_id (to update one)")
        self.scene_entry(scene_id, owner)
        if not phases:
            out = self.design_instructions(scene_id, selection_id, description, owner)
            if reselect is not None:
                out["selection_change"] = (f"the animation still moves {anim.selection_id}; it moves {reselect.id} "
                                           "once you call again with `phases` (and this selection_id)")
            if animation_id is None and track_kind == "emitter":  # what the emitter's code will look like
                out["particles"] = prompts.load("particles")
            if animation_id is not None and background is not None:  # a setting: no new plan needed
                out["background"] = self.set_background(animation_id, background, owner)
            return out
        if duration is None:
            duration = anim.duration if animation_id is not None else 4.0
        plan = parse_plan({"description": description or (anim.description if animation_id else "animation"),
                           "duration": duration, "phases": phases, "constraints": constraints or []})
        mask = self.resolve_selection(scene_id, selection_id, owner)
        if not mask.any():
            raise InvalidArgument("the selection is empty: select the object first (select_gaussians)")
        self.check_scene_constraints(scene_id, mask, plan.constraints, owner)
        if selection_id is None:  # the whole scene, stored as a selection so the animation can name it
            selection_id = self.add_selection(scene_id, mask, "all", name="all", owner=owner).id
        else:
            selection_id = self.selection(selection_id, owner).id if selection_id in self.registry.selections \
                else self._selection_by_name(scene_id, selection_id, owner).id
        adds = animation_id is None and track_kind != "selection"  # a new animation that starts with an emitter
        before = None  # the plan this call replaces
        if animation_id is None:
            # With track_kind="emitter" the selection is the first track (at rest until it gets fields) and the
            # emitter's source; both are made before anything is stored, so a bad track changes nothing.
            tracks = [_first_track(None if adds else track, selection_id, int(mask.sum()))]
            if adds:
                tracks.append(_added_track(track or track_kind, track_kind, selection_id, int(mask.sum()),
                                           start, after, track_duration, reads))
            anim = self.registry.add_animation(
                _with_plan(Animation(id=self.workspace.new_id("anim"), scene_id=scene_id, tracks=tracks,
                                     description=plan.description, duration=plan.duration, seed=seed), plan), owner)
        else:
            if reselect is not None:  # a new object for the first selection track (overlaps refused there);
                first = next(t for t in anim.tracks if t.kind == "selection")  # the new plan revision
                self.put_track(animation_id, first.id, selection_id=selection_id, owner=owner)  # then
                # invalidates the diagnostics made for the old one
            before = anim.current_plan
            anim = self.update_animation(animation_id, lambda a: _with_plan(a, plan), owner)
        out = {"animation_id": anim.id, "plan_revision": anim.plan_revision, "plan": plan.model_dump(mode="json")}
        if before is not None and (dropped := _dropped(before, plan)):
            out["plan_change"] = (f"this plan replaces revision {anim.plan_revision - 1} for every track and no "
                                  f"longer has its {dropped} (that revision is kept). To keep them, call "
                                  "propose_phases(animation_id, phases=..., constraints=...) again with the whole "
                                  "timeline's phases and constraints")
        if reselect is not None:
            out["selection_change"] = (f"the animation now moves {selection_id} ({int(mask.sum())} Gaussians); "
                                       "earlier versions' diagnostics were for the old selection: set_field again")
        out.update(self.field_guidance(anim, owner))
        if adds:
            t = anim.tracks[-1]
            out["track"] = self.track_info(anim, t.id)
            out["tracks_note"] = (f"the selection is track '{anim.tracks[0].id}' (at rest unless you give it fields) "
                                  f"and the source of the {t.kind} track '{t.id}'")
            if t.kind == "emitter":
                out["particles"] = prompts.load("particles")
        if background is not None:
            out["background"] = self.set_background(anim.id, background, owner)
        left = completeness(self.scene(scene_id, owner).cloud, mask)
        if left.inside_share > 0.02:  # the object is about to move: what its selection would leave standing
            out["left_behind"] = left.summary()
        out["next"] = ("write the fields and call set_field(animation_id, code, hypothesis='A'); "
                       "write a second variant as hypothesis 'B' to compare")
        if adds:
            out["next"] = (f"write the {anim.tracks[-1].kind} track's code: set_field(animation_id, code, "
                           f"track='{anim.tracks[-1].id}')")
        return out

    def _evaluation_inputs(self, anim: Animation, owner: str):
        """The scene and the first selection track's mask (what single-track callers animate)."""
        scene = self.scene(anim.scene_id, owner)
        mask = self.resolve_selection(anim.scene_id, anim.selection_id, owner)
        return scene, mask

    def _diagnose(self, anim: Animation, program, owner: str, track: str | None = None,
                  ctx_extra: dict | None = None) -> dict:
        """Dry-run the whole selection at the phase boundaries (the shapes and errors renders will meet),
        then the diagnostics (per phase numbers, constraints, flicker). Raises PvfxError on a failing field.
        All of it runs as ``owner`` within one field-time budget; when that runs out the diagnostics are
        partial and ``field_time`` says which times were evaluated.

        ``track``: a track other than the first is diagnosed on its own selection over its own window
        (its clock: t from 0, duration = its length); the plan's phases and constraints are the first
        track's (on the shared clock), so that track's numbers are its own motion."""
        t = anim.track(track)
        scene = self.scene(anim.scene_id, owner)
        if t.kind == "emitter":
            from pvfx_mcp.studio.emitter_diagnostics import diagnose_emitter

            return diagnose_emitter(self, anim, t, program, owner, ctx_extra)
        if program.is_emitter:
            raise InvalidArgument(f"this code declares PARTICLES (an emitter) but track {t.id!r} is a {t.kind} track: "
                                  "add an emitter track for it (its selection is the source) and set_field(track=...)")
        if t.kind != "selection":
            return {"ok": None, "track": t.id, "kind": t.kind, "constraints": [], "flicker": {},
                    "summary": f"track {t.id!r} ({t.kind}): no diagnostics for this kind here yet",
                    "field_time": {}}
        mask = self.resolve_selection(anim.scene_id, t.selection_id, owner)
        first = t.id == anim.tracks[0].id
        start, end = anim.windows()[t.id]
        duration = anim.duration if first else max(end - start, 1e-3)
        plan = anim.current_plan if first else _track_plan(anim.current_plan, start, end)
        xyz, rgb, alpha = frozen_inputs(scene.cloud.subset(mask))
        dry_times = self.dry_run_times(anim) if first else \
            [round(float(x), 3) for x in np.linspace(0.0, duration, 5)]
        ctx = {**self.field_ctx_extra(anim.scene_id, owner), **self.support_ctx_extra(anim.scene_id, program.source,
                                                                                     owner), **(ctx_extra or {})}
        with self.executor.scope(owner, budget_s=FIELD_CALL_BUDGET_S, ctx_extra=ctx) as scope:
            # FieldRefused/FieldFailure are PvfxErrors: their message (rule, line, t) reaches the model as is.
            try:
                self.executor.evaluate(program, xyz, rgb, alpha, dry_times, duration, anim.seed)
                dry_missing = []
            except FieldBudgetExceeded as e:
                dry_missing = e.times_missing
            report = None if dry_missing else compute_diagnostics(scene.cloud, mask, program, self.executor,
                                                                  plan, anim.seed, duration=duration,
                                                                  context=self.constraint_context(anim, mask, owner,
                                                                                                  program.source))
        budget = scope.budget.report()
        if report is not None:
            out = report.to_dict()
            out["summary"] = report.summary(unit_m=self.scene_entry(anim.scene_id, owner).unit_m)
        else:
            per = scope.budget.per_sample_s()
            out = {"ok": None, "partial": True, "skipped_times": [], "constraints": [], "flicker": {},
                   "summary": (f"PARTIAL: the field-time budget of {budget['budget_s']:g} s ran out during the dry run "
                               f"on the whole selection ({len(dry_times) - len(dry_missing)} of {len(dry_times)} "
                               f"times evaluated" + (f", about {per:.2g} s per time sample" if per else "") +
                               "); no diagnostics. Make the field faster (vectorise loops with numpy)")}
        out["field_time"] = {**budget, "dry_run_times": dry_times, "dry_run_skipped": dry_missing}
        if not first or len(anim.tracks) > 1:
            out["track"] = t.id
            out["window"] = [round(start, 3), round(end, 3)]
            if report is not None:
                out["centroid_path"] = self._centroid_path(anim, t, mask, program, (start, end), ctx, owner)
            if not first:
                out["summary"] = (f"track {t.id!r} ({start:g}-{end:g} s on the shared clock, its own t "
                                  f"0-{duration:g} s): " + out["summary"])
        note = self.executor.protections_note()
        if note:
            out["protections"] = note
        return out

    def _centroid_path(self, anim: Animation, track, mask, program, window, ctx: dict, owner: str) -> dict:
        """A track's centroid at 9 times of the shared clock (what it does on the timeline, in numbers)."""
        from pvfx_mcp.animation.timeline import SelectionTrack

        times = np.linspace(0.0, anim.duration, 9)
        src = SelectionTrack(track.id, self.scene(anim.scene_id, owner).cloud, np.flatnonzero(mask), program,
                             self.executor, window, anim.seed, ctx_extra=ctx)
        with self.executor.scope(owner, budget_s=FIELD_CALL_BUDGET_S):
            path = src.centroid_path(times)
        return {"times": [round(float(x), 3) for x in times], "centroid": [r(p) for p in path]}

    def set_field(self, animation_id: str, code: str, hypothesis: str = "A", parent_version: int | None = None,
                  feedback: str | None = None, track: str | None = None, owner: str = LOCAL_OWNER) -> dict:
        """A new version of ``hypothesis`` whose ``track`` (default: the first) runs ``code``; the other
        tracks keep the parent version's code."""
        anim = self.animation(animation_id, owner)
        hyp_name = _hypothesis_name(hypothesis)
        _check_room_for(anim, hyp_name)
        tid = anim.track(track).id  # a clear error before any work
        first = tid == anim.tracks[0].id
        if parent_version is not None:
            anim.hypothesis(hyp_name).version(parent_version)  # a clear error before any work
        program = compile_field(code)
        ctx_extra = None
        if anim.track(tid).reads:  # what it reads, as this version will hold it
            trial = anim.model_copy(deep=True)
            candidate = trial.add_version(hyp_name, program.source, origin="initial", parent=parent_version,
                                          track=tid)
            ctx_extra = self.track_ctx_extra(trial, candidate, tid, owner)
        diagnostics = self._diagnose(anim, program, owner, track=tid, ctx_extra=ctx_extra)  # slow: outside the lock
        origin = "feedback" if feedback else ("auto_refine" if parent_version is not None else "initial")

        def store(current: Animation):
            _check_room_for(current, hyp_name)  # another call may have added hypotheses meanwhile
            version = current.add_version(hyp_name, program.source, origin=origin, parent=parent_version,
                                          feedback=feedback, functions=sorted(program.functions), track=tid)
            # Diagnostics hold for the plan they were computed against; after a concurrent plan change
            # diagnose() recomputes them. The first track's are the version's; others' go under "tracks".
            if current.plan_revision == anim.plan_revision:
                parent = current.hypothesis(hyp_name).version(version.parent) if version.parent else None
                inherited = dict((parent.diagnostics or {}) if parent else {})
                others = dict(inherited.pop("tracks", {}) or {})
                for stale in _readers_of(current, tid):  # their ctx changed with this track: recomputed later
                    others.pop(stale, None)
                if first:
                    current.set_diagnostics(hyp_name, version.number, {**diagnostics, "tracks": others}
                                            if others else diagnostics)
                else:
                    others[tid] = diagnostics
                    current.set_diagnostics(hyp_name, version.number, {**inherited, "tracks": others})
            return version

        version = self.update_animation(anim.id, store, owner)
        background = self.background_for(anim.id, tid, diagnostics, owner) if first else None
        out = {"animation_id": anim.id, "hypothesis": hyp_name, "version": version.number, "track": tid,
               "parent": version.parent, "origin": origin, "functions": sorted(program.functions),
               "summary": diagnostics["summary"], "checks": _checks(diagnostics),
               "field_time": _field_time(diagnostics),
               "next": "render_snapshots(animation_id) to look at it, then score(...); "
                       "diagnose(...) has every number"}
        if background:
            out["background"] = background
        if len(anim.tracks) > 1:
            out["window"] = diagnostics.get("window")  # the track's start and end on the shared clock
        for key in ("particles", "contact"):  # an emitter's numbers over time; contact with the supports
            if diagnostics.get(key):
                out[key] = diagnostics[key]
        if diagnostics.get("protections"):
            out["protections"] = diagnostics["protections"]
        return out

    def set_background(self, animation_id: str, mode: str, owner: str) -> str:
        """``auto`` (default: on when the object leaves its footprint) or ``off``, stored on the first track."""
        if mode not in ("auto", "off"):
            raise InvalidArgument(f"background must be 'auto' or 'off', got {mode!r}")
        anim = self.animation(animation_id, owner)
        first = next(t for t in anim.tracks if t.kind == "selection")

        def store(a: Animation) -> None:
            for i, t in enumerate(a.tracks):
                if t.id == first.id:
                    a.tracks[i] = t.model_copy(update={"params": {**(t.params or {}), "background": mode}})
                elif t.kind == "generated" and first.id in t.reads:
                    a.tracks[i] = t.model_copy(update={"params": {**(t.params or {}), "enabled": mode != "off"}})

        self.update_animation(animation_id, store, owner)
        return f"background completion {mode}"

    def background_for(self, animation_id: str, track_id: str, diagnostics: dict, owner: str) -> str | None:
        """When the object leaves its footprint (moves off it, or mostly fades away), add the generated
        'background' track: its baked shadow lifts and what it uncovers is filled, on the timeline. Off for
        an animation whose first track says ``params["background"] = "off"``."""
        anim = self.animation(animation_id, owner)
        t = anim.track(track_id)
        existing = next((g for g in anim.tracks if g.kind == "generated" and track_id in g.reads), None)
        if (t.params or {}).get("background") == "off":
            return "background completion is off for this animation"
        overall = diagnostics.get("overall") or {}
        c, op = overall.get("centers") or {}, overall.get("opacities") or {}
        scene = self.scene(anim.scene_id, owner)
        mask = self.resolve_selection(anim.scene_id, t.selection_id, owner)
        xy = scene.cloud.means[mask][:, :2]
        size = float(np.max(np.percentile(xy, 99, axis=0) - np.percentile(xy, 1, axis=0))) if len(xy) else 0.0
        shift = float(np.linalg.norm(c.get("centroid_shift_from_rest_end") or [0, 0, 0]))
        leaves = shift > 0.5 * size or (op.get("visible_share_end", 1.0) < 0.5)
        if not leaves:
            return None
        from pvfx_mcp.animation.track_kinds.generated import background_plan

        plan = background_plan(scene.cloud, np.flatnonzero(mask), seed=anim.seed)
        f = plan.facts
        if not len(plan.support) and plan.added is None:
            return "the object leaves its footprint; no support under it to restore (nothing added)"
        if existing is None:
            existing = self.put_track(animation_id, BACKGROUND_TRACK, kind="generated", reads=[track_id],
                                      params={"what": "background"}, owner=owner)
        return (f"the object leaves its footprint: track {existing.id!r} lifts its baked shadow "
                f"({f.get('shadow_lifted', 0)} support Gaussians recoloured, darkest x{f.get('darkest_gain', 1)}), "
                f"fades {f.get('faded_unlike_surroundings', 0)} unlike the surroundings and fills "
                f"{f.get('added', 0)} Gaussians where it stood, as it leaves; "
                f"propose_phases(animation_id, background='off') turns it off")

    def _version_of(self, anim: Animation, hypothesis: str, version: int | None):
        hyp = anim.hypothesis(_hypothesis_name(hypothesis))
        ver = hyp.version(version) if version is not None else hyp.current_version()
        if ver is None:
            raise InvalidArgument(f"hypothesis {hyp.name!r} has no field code yet: call set_field")
        return hyp, ver

    def _program_for(self, anim: Animation, hypothesis: str, version: int | None, track: str | None = None):
        hyp, ver = self._version_of(anim, hypothesis, version)
        code = anim.code_of(ver, track)
        if not code.strip():
            raise InvalidArgument(f"hypothesis {hyp.name!r} v{ver.number} has no field code for track "
                                  f"{anim.track(track).id!r}: set_field(..., track='{anim.track(track).id}')")
        return hyp, ver, compile_field(code)

    @staticmethod
    def _best_or_first(anim: Animation) -> str:
        """The best-scored hypothesis, else the first with code (what refine and export act on by default)."""
        best = anim.best() or next((h for h in anim.hypotheses.values() if h.versions), None)
        if best is None:
            raise InvalidArgument(f"animation {anim.id} has no field code yet: call set_field first")
        return best.name

    @staticmethod
    def dry_run_times(anim: Animation, count: int = 5) -> list[float]:
        """The phase bounds (where shapes and errors change), topped up evenly: set_field's dry run."""
        plan = anim.current_plan
        marks = sorted({0.0, plan.duration, *[p.end for p in plan.phases]})
        if len(marks) < count:
            extra = np.linspace(0.0, plan.duration, count).tolist()
            marks = sorted(set(round(m, 3) for m in marks + extra))
        if len(marks) > count:
            idx = np.linspace(0, len(marks) - 1, count).round().astype(int)
            marks = [marks[i] for i in idx]
        return [round(float(m), 3) for m in marks]

    def default_times(self, anim: Animation, versions: Sequence | None = None, count: int = 5) -> list[float]:
        """Where the motion is: the rendered versions' key times from their diagnostics (the states most
        unlike rest and each other, one inside every phase), else times inside the phases."""
        plan = anim.current_plan
        if versions is None:
            versions = [h.current_version() for h in anim.hypotheses.values() if h.versions]
        lists = []
        for ver in versions:
            d = (ver.diagnostics or {}) if ver is not None and ver.plan_revision == anim.plan_revision else {}
            if d.get("key_times"):
                lists.append([float(t) for t in d["key_times"]])
        if lists:
            return key_times_mod.merged(lists, count)
        return sorted(key_times_mod.interior_times(plan.duration, plan.phases, count))

    def render_snapshots(self, animation_id: str | None = None, scene_id: str | None = None,
                         hypotheses: Sequence[str] | None = None, times: Sequence[float] | None = None,
                         views: Sequence[str] | None = None, size: int = 320, version: int | None = None,
                         selection_id: str | None = None, owner: str = LOCAL_OWNER,
                         progress: Progress = nop_progress, should_stop=None,
                         overlay: str | None = None, margin: float | None = None,
                         zoom: float | None = None) -> tuple[dict, list[ImageOut]]:
        """One contact sheet. ``should_stop()`` (the MCP layer's cancellation) is checked between cells.
        ``overlay``: "difference" (changes from rest tinted) or "onion" (a cell per row with all times)."""
        progress = progress or nop_progress
        should_stop = should_stop or (lambda: False)
        views = list(views or ["front"])
        for v in views:
            snapshots.check_view(v)
        if animation_id is None:
            if scene_id is None:
                raise InvalidArgument("give animation_id (to see an animation) or scene_id (to see a scene)")
            scene = self.scene(scene_id, owner)
            mask = self.resolve_selection(scene_id, selection_id, owner) if selection_id else None
            image = snapshots.static_sheet(scene, views, size=size, mask=mask, progress=progress,
                                           should_stop=should_stop)
            self._save_render(scene_id, image)
            return self.shown({"scene_id": scene_id, "views": views, "width": image.width, "height": image.height},
                              image, scene_id, owner), [image]
        anim = self.animation(animation_id, owner)
        names = list(hypotheses or [h for h, hyp in anim.hypotheses.items() if hyp.versions][:4])
        if not names:
            raise InvalidArgument(f"animation {animation_id} has no field code yet: call set_field first")
        if version is not None and len(names) != 1:
            raise InvalidArgument("`version` needs exactly one hypothesis")
        programs = []  # (label, the version's tracks)
        for name in names:
            hyp, ver = self._version_of(anim, name, version)
            programs.append((f"{hyp.name} v{ver.number}", ver))
        t_list = [float(t) for t in (times if times else self.default_times(anim, [v for _, v in programs]))]
        for t in t_list:
            if not (0.0 <= t <= anim.duration) or not np.isfinite(t):
                raise InvalidArgument(f"time {t} is outside [0, {anim.duration}] (the animation's duration)")
        snapshots.framing_margin(margin, zoom)  # a clear error before any work
        if overlay not in snapshots.OVERLAYS:
            raise InvalidArgument(f"unknown overlay {overlay!r}; overlays: difference, onion")
        if (len(t_list) + (overlay == "onion")) * len(views) * len(programs) > snapshots.MAX_CELLS:
            raise InvalidArgument(f"{len(programs)} hypotheses x {len(views)} views x {len(t_list)} times is more than "
                                  f"{snapshots.MAX_CELLS} cells: ask for fewer times or views")
        scene = self.scene(anim.scene_id, owner)
        rests: dict = {}  # hypotheses share each track's rest pose
        timelines = [(label, self.timeline(anim, ver, owner, rests=rests)) for label, ver in programs]
        with self.field_scope(anim.scene_id, owner):  # the caller's session as owner: fair between sessions
            image, meta = snapshots.timeline_sheet(scene, timelines, t_list, views, size, progress=progress,
                                                   title=anim.description, should_stop=should_stop,
                                                   overlay=overlay, margin=margin, zoom=zoom)
        progress(meta["cells"], meta["cells"], "done")
        self._save_render(animation_id, image)
        info = {"animation_id": animation_id, "hypotheses": [p[0] for p in programs], "times": t_list,
                "views": views, "width": image.width, "height": image.height, **meta,
                "next": "score(animation_id, hypothesis, score 0-100, critique) for each hypothesis"}
        return self.shown(info, image, anim.scene_id, owner), [image]

    def score(self, animation_id: str, hypothesis: str, score: int, critique: str = "", by: str = "model",
              version: int | None = None, owner: str = LOCAL_OWNER) -> dict:
        if by not in ("model", "user"):
            raise InvalidArgument("by must be 'model' or 'user'")
        name = _hypothesis_name(hypothesis)
        self.update_animation(animation_id, lambda a: a.record_score(name, int(score), (critique or "")[:4000],
                                                                   by=by, version=version), owner)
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
               progress: Progress = nop_progress, should_stop=None, overlay: str | None = None,
               margin: float | None = None, zoom: float | None = None) -> tuple[dict, list[ImageOut]]:
        anim = self.animation(animation_id, owner)
        hypothesis = hypothesis or self._best_or_first(anim)
        hyp, ver = self._version_of(anim, hypothesis, None)
        stage = "refine_feedback" if feedback else "refine_auto"
        info, images = self.render_snapshots(animation_id, hypotheses=[hyp.name], views=views or ["front", "left"],
                                             size=size, owner=owner, progress=progress, should_stop=should_stop,
                                             overlay=overlay, margin=margin, zoom=zoom)
        out = {"stage": stage, "animation_id": animation_id, "hypothesis": hyp.name, "version": ver.number,
               "description": anim.description, "plan": anim.current_plan.model_dump(mode="json"),
               "code": ver.code, "diagnostics": (ver.diagnostics or {}).get("summary", ""),
               **(_per_track(anim, ver) if len(anim.tracks) > 1 else {}),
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
        if len(anim.tracks) == 1:
            diff = version_diff(va.code, vb.code, f"v{a}", f"v{b}")
        else:  # one diff per track, labelled with it
            diff = "".join(version_diff(anim.code_of(va, t.id), anim.code_of(vb, t.id), f"v{a} track {t.id}",
                                        f"v{b} track {t.id}") for t in anim.tracks)
        return {"animation_id": animation_id, "hypothesis": hyp.name, "a": a, "b": b,
                "diff": diff or "(identical code)",
                "diagnostics": {f"v{a}": (va.diagnostics or {}).get("summary", ""),
                                f"v{b}": (vb.diagnostics or {}).get("summary", "")}}

    def revert(self, animation_id: str, hypothesis: str, version: int, owner: str = LOCAL_OWNER) -> dict:
        name = _hypothesis_name(hypothesis)
        new = self.update_animation(animation_id, lambda a: a.revert(name, version), owner)
        return {"animation_id": animation_id, "hypothesis": name, "version": new.number, "reverted_to": version}

    def _track_diagnostics(self, anim: Animation, hyp, ver, track_id: str, owner: str) -> dict:
        """One track's diagnostics of a version: as set_field stored them for the current plan, else fresh."""
        stored = dict(ver.diagnostics or {}) if ver.plan_revision == anim.plan_revision else {}
        if track_id != anim.tracks[0].id:
            stored = dict((stored.get("tracks") or {}).get(track_id) or {})
        stored.pop("tracks", None)
        if stored.get("summary") is not None:
            return stored
        _, _, program = self._program_for(anim, hyp.name, ver.number, track_id)
        ctx = self.track_ctx_extra(anim, ver, track_id, owner) if anim.track(track_id).reads else None
        return self._diagnose(anim, program, owner, track=track_id, ctx_extra=ctx)

    def diagnose(self, animation_id: str, hypothesis: str = "A", version: int | None = None,
                 track: str | None = None, owner: str = LOCAL_OWNER) -> dict:
        """A version's diagnostics: of ``track``, or (default) of every track with code, each its own motion."""
        anim = self.animation(animation_id, owner)
        hyp, ver = self._version_of(anim, hypothesis, version)
        ids = [anim.track(track).id] if track is not None else \
            [t.id for t in anim.tracks if anim.code_of(ver, t.id).strip()]
        if not ids:
            raise InvalidArgument(f"hypothesis {hyp.name!r} v{ver.number} has no field code: call set_field")
        per = {tid: self._track_diagnostics(anim, hyp, ver, tid, owner) for tid in ids}
        out = {"animation_id": animation_id, "hypothesis": hyp.name, "version": ver.number}
        generated = [t for t in anim.tracks if t.kind == "generated"]
        if generated:  # server-made tracks (background completion) have no field code to diagnose
            out["generated_tracks"] = [self.track_info(anim, t.id) for t in generated]
        if len(anim.tracks) - len(generated) == 1:
            diagnostics = per[ids[0]]
            return {**out, "summary": diagnostics.pop("summary"), "diagnostics": diagnostics}
        summaries = {tid: d.pop("summary") for tid, d in per.items()}
        return {**out, "summary": "\n".join(f"[{tid}] {text}" for tid, text in summaries.items()),
                "tracks": {tid: {"summary": summaries[tid], "diagnostics": d} for tid, d in per.items()}}

    def describe_animation(self, animation_id: str, owner: str = LOCAL_OWNER) -> dict:
        anim = self.animation(animation_id, owner)
        out = {"animation_id": anim.id, "scene_id": anim.scene_id, "selection_id": anim.selection_id,
               "tracks": [self.track_info(anim, t.id) for t in anim.tracks],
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
                for a, o in self.registry.animation_list() if o == owner]



def _dropped(before, after) -> str:
    """What a plan revision leaves out of the one before: "phases 'lift', 'flip' and constraints ends_at" or ''."""
    titles = {p.title for p in after.phases}
    phases = [p.title for p in before.phases if p.title not in titles]
    kinds = [c.kind for c in after.constraints]
    constraints = []
    for c in before.constraints:
        if c.kind in kinds:
            kinds.remove(c.kind)
        else:
            constraints.append(c.kind)
    parts = []
    if phases:
        parts.append("phase" + ("s " if len(phases) > 1 else " ") + ", ".join(repr(t) for t in phases))
    if constraints:
        parts.append("constraint" + ("s " if len(constraints) > 1 else " ") + ", ".join(constraints))
    return " and ".join(parts)


def _track_plan(plan, start: float, end: float):
    """The plan's phases on a track's own clock (shifted by its start, cut to its window), or None when no
    phase falls in the window. Of the constraints, the floor ones without a time window hold for every track
    (nothing goes below the support under it); the others are the first track's."""
    if plan is None:
        return None
    from pvfx_mcp.animation.model import Plan

    phases = []
    for p in plan.phases:
        a, b = max(p.start, start) - start, min(p.end, end) - start
        if b - a > 1e-6:
            phases.append(p.model_copy(update={"start": round(a, 6), "end": round(b, 6)}))
    if not phases:
        return None
    floors = [c for c in plan.constraints if c.kind == "floor" and c.start is None and c.end is None]
    return Plan(description=plan.description, duration=round(end - start, 6), phases=phases, constraints=floors)


def _per_track(anim: Animation, ver) -> dict:
    """What refine shows of a multi-track version: each track's timing, code and own diagnostics."""
    stored = (ver.diagnostics or {}).get("tracks") or {}
    first = anim.tracks[0].id
    windows = anim.windows()
    return {"tracks": [{"track": t.id, "kind": t.kind, "window": [round(x, 3) for x in windows[t.id]],
                        "reads": list(t.reads), "code": anim.code_of(ver, t.id),
                        "diagnostics": ((ver.diagnostics or {}) if t.id == first else stored.get(t.id, {}))
                        .get("summary", "")} for t in anim.tracks],
            "code_note": "`code` is the first track's; set_field(..., track=<id>) rewrites one track"}


def _readers_of(anim: Animation, track_id: str) -> set[str]:
    """Tracks whose field code reads ``track_id``, directly or through others."""
    out, todo = set(), [track_id]
    while todo:
        tid = todo.pop()
        for t in anim.tracks:
            if tid in t.reads and t.id not in out:
                out.add(t.id)
                todo.append(t.id)
    return out


def _first_track(track: str | None, selection_id: str, count: int):
    from pvfx_mcp.animation.model import FIRST_TRACK

    return new_track(id=track or FIRST_TRACK, kind="selection", selection_id=selection_id, selection_count=count)


def _added_track(track_id: str, kind: str, selection_id: str, count: int, start, after, duration, reads):
    check_kind(kind)
    return new_track(id=track_id, kind=kind, selection_id=selection_id, selection_count=count, start=start or 0.0,
                     after=after or None, duration=duration, reads=list(reads or []))


def _with_plan(anim: Animation, plan) -> Animation:
    anim.add_plan(plan)
    anim.windows()  # a shorter clip must still hold every track's start (raises: nothing changes)
    return anim


def _check_room_for(anim: Animation, hypothesis: str) -> None:
    if hypothesis not in anim.hypotheses and len(anim.hypotheses) >= MAX_HYPOTHESES:
        raise InvalidArgument(f"at most {MAX_HYPOTHESES} hypotheses per animation; reuse one of "
                              f"{', '.join(anim.hypotheses)}")


def _hypothesis_name(name: str) -> str:
    name = (name if isinstance(name, str) else "").strip()
    if not name or len(name) > 32 or not all(c.isalnum() or c in "-_" for c in name):
        raise InvalidArgument(f"hypothesis names are 1-32 letters, digits, '-' or '_' (got {name!r}); e.g. 'A', 'B'")
    return name


def _field_time(diagnostics: dict) -> dict:
    """How much field time the call used and waited for; when the budget ran out, which times the dry run
    (whole selection) and the diagnostics (sampled) evaluated and which they skipped."""
    ft = dict(diagnostics.get("field_time") or {})
    dry, dry_skipped = ft.pop("dry_run_times", []), ft.pop("dry_run_skipped", [])
    ft["partial"] = bool(diagnostics.get("partial"))
    if ft["partial"]:
        ft["dry_run"] = {"evaluated": [t for t in dry if t not in dry_skipped], "skipped": dry_skipped}
        ft["diagnostics"] = {"evaluated": diagnostics.get("evaluated_times", []),
                             "skipped": diagnostics.get("skipped_times", []),
                             "flicker_checked": diagnostics.get("flicker_checked", False)}
    return ft


def _swapped(before, after) -> str:
    """What changing a track's selection did, and what it did not redo."""
    return (f"track {after.id!r} now moves {after.selection_id} ({after.selection_count:,} Gaussians; it moved "
            f"{before.selection_id}, {before.selection_count:,}). Every hypothesis's code for it runs on the new "
            "selection from the next render; the checks, diagnostics and background completion of its versions "
            "were made on the old one and stand until set_field runs again: call set_field with the current code "
            "(or a new version) to check it on this selection")


def _checks(diagnostics: dict) -> dict:
    """The pass/fail part of the diagnostics, compact (the summary text carries the numbers). An emitter's
    verdict is its particles' contact with the supports: that is said here too, so ``ok`` has its reason."""
    out = {"ok": diagnostics.get("ok"), "complete": not diagnostics.get("partial"),
           "constraints": [{"kind": c["kind"], "passed": c["passed"], "message": c["message"]}
                           for c in diagnostics.get("constraints", [])],
           "flicker": {k: v["flagged"] for k, v in (diagnostics.get("flicker") or {}).items()}}
    contact = diagnostics.get("contact") or {}
    if diagnostics.get("kind") == "emitter" and contact.get("checked"):
        out["contact"] = {"passed": contact.get("below_share_max", 0.0) == 0.0, "message": contact_line(contact)}
    return out


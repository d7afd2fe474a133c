"""The MCP server: tools, prompts and resources over a ``Studio``.

Thin by design: each tool parses its arguments (pydantic does the schema),
calls one Studio method in a worker thread, and formats the result. Image
tools return content blocks only (JSON text + JPEG), no output schema, since
several clients drop text or images when structured content is present.
"""

from __future__ import annotations

import inspect
from contextlib import asynccontextmanager
from typing import Annotated, Any, Literal

from mcp.server import MCPServer
from mcp.server.mcpserver import Context
from mcp.server.mcpserver.exceptions import ResourceNotFoundError
from mcp.types import ImageContent, TextContent, ToolAnnotations
from pydantic import Field

from pvfx_mcp import prompts
from pvfx_mcp import __version__
from pvfx_mcp.animation import Constraint, Phase
from pvfx_mcp.errors import PvfxError
from pvfx_mcp.scene.formats import readable_text
from pvfx_mcp.server.player_tools import player_extension
from pvfx_mcp.server.results import content_blocks, owner_of, run_blocking, to_json_text, tool_errors
from pvfx_mcp.studio import Studio

INSTRUCTIONS = """\
pvfx animates 3D Gaussian Splatting scenes from a text description.
Workflow: load_scene (a scene file: """ + readable_text() + """; or 'tabletop', the built-in scene) -> find_objects and/or
select_gaussians (pick the object; name= names it for every tool) -> for prompts about where things go,
describe_scene(layout=true) and place_object -> propose_phases without phases (get the design instructions and the
object's facts) -> propose_phases with timed phases -> set_field with Python field code (hypothesis 'A', then
a variant 'B') -> render_snapshots (look at the frames) -> score each hypothesis -> refine (automatic or with the
user's feedback) -> export_animation (MP4/GIF/PLY frames, runs as a job; poll job_status).
Frame: +z up, +x forward (toward the front camera), +y left (on the right of the front view).
Field code is restricted Python (no imports; `np` is a curated numpy).
Errors say what to fix; a failed call changes nothing."""

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3, description="[x, y, z] in the canonical frame")]
Text = Annotated[str, Field(max_length=4000)]
READ = ToolAnnotations(read_only_hint=True, idempotent_hint=True, open_world_hint=False)
WRITE = ToolAnnotations(read_only_hint=False, destructive_hint=False, open_world_hint=False)
ViewName = Literal["front", "front-left", "left", "back-left", "back", "back-right", "right", "front-right", "top"]
ImageResult = list[TextContent | ImageContent]


def build_server(studio_factory) -> MCPServer:
    """An MCPServer whose lifespan creates one Studio (workspace, executor) per process."""

    @asynccontextmanager
    async def lifespan(server: MCPServer):
        studio = studio_factory()
        try:
            yield {"studio": studio}
        finally:
            studio.close()

    mcp = MCPServer("pvfx", version=__version__, instructions=INSTRUCTIONS, lifespan=lifespan,
                    log_level="WARNING", extensions=[player_extension()])

    def studio_of(ctx: Context) -> Studio:
        return ctx.request_context.lifespan_context["studio"]

    def tool(title: str, hints: ToolAnnotations):
        """Register a tool: readable errors, a title, and its docstring without the source's indentation."""

        def register(fn):
            annotations = hints.model_copy(update={"title": title})
            mcp.tool(title=title, description=inspect.cleandoc(fn.__doc__ or ""), annotations=annotations)(
                tool_errors(fn))
            return fn

        return register

    # ------------------------------------------------------------------ scenes
    @tool("Load a 3DGS scene", WRITE)
    async def load_scene(
        ctx: Context,
        path: Annotated[str, Field(max_length=4096, description=f"a scene file ({readable_text()}) below the allowed "
                                   "roots, or 'tabletop' for the built-in procedural tabletop scene")],
        up: Annotated[Literal["+x", "-x", "+y", "-y", "+z", "-z"] | None,
                      Field(description="the file's up axis; omit to detect it")] = None,
        name: Annotated[str | None, Field(max_length=80)] = None,
        center: Annotated[bool, Field(description="move the scene's centre to the origin")] = False,
        forward: Annotated[Literal["+x", "-x", "+y", "-y", "+z", "-z"] | None,
                           Field(description="the file axis the object faces (perpendicular to up), so its front "
                                             "is seen in the 'front' view; the result's facing.to_make_front "
                                             "gives the value for each view")] = None,
        height_m: Annotated[float | None, Field(gt=0, description="the scene's real height in metres (e.g. 0.4 "
                                                                  "for 'the plant is 40 cm tall')")] = None,
        unit_m: Annotated[float | None, Field(gt=0, description="metres per scene unit (instead of height_m)")] = None,
    ) -> ImageResult:
        """Load a 3DGS scene (a file in any format the path's description lists, or the built-in 'tabletop').

        Call this first. Returns the scene_id, Gaussian count, SH degree, bounding box in the canonical frame
        (+z up, +x forward), the detected up axis with its confidence and why, which file axis faces front,
        where the axes point in each view, the real scale if stated, object labels if the file has them, and an
        overview image. When up is uncertain it says so and adds a sheet of the candidate up axes side by side:
        call again with up= the upright panel's label."""
        info, images = await run_blocking(ctx, studio_of(ctx).load_scene, path, up=up, name=name, center=center,
                                          forward=forward, height_m=height_m, unit_m=unit_m, owner=owner_of(ctx))
        return content_blocks(info, images)

    @tool("List scenes", READ)
    async def list_scenes(ctx: Context) -> dict[str, Any]:
        """List the scenes loaded in this session with their selections and animations."""
        return {"scenes": studio_of(ctx).list_scenes(owner_of(ctx))}

    @tool("Describe a scene", READ)
    async def describe_scene(
        ctx: Context, scene_id: str,
        layout: Annotated[bool, Field(description="add where things are: supports (floor, table top: heights, "
                                      "extents, legs), free space under them, and per object its footprint, what it "
                                      "rests on and its neighbours with gaps and directions")] = False,
    ) -> dict[str, Any]:
        """A scene's facts (count, bounds, up axis, labels), its selections and its animations; with layout=true
        also where things are (names you gave with select_gaussians(..., name=...) are used throughout)."""
        return await run_blocking(ctx, studio_of(ctx).describe_scene, scene_id, owner_of(ctx), layout=layout)

    @tool("Share a scene", WRITE)
    async def share_scene(ctx: Context, scene_id: str, shared: bool = True) -> dict[str, Any]:
        """Let other clients of this server (other HTTP sessions) see and use a scene you loaded, with its
        selections and animations; shared=false makes it private again."""
        return await run_blocking(ctx, studio_of(ctx).share_scene, scene_id, shared, owner=owner_of(ctx))

    # ------------------------------------------------------------------ selection
    @tool("Find objects", WRITE)
    async def find_objects(
        ctx: Context, scene_id: str,
        size: Annotated[int, Field(ge=128, le=512)] = 320,
    ) -> ImageResult:
        """Split the scene into candidate objects (support surfaces removed, the rest clustered).

        Returns each candidate's number, size, bounding box and mean colour, and a 'set of marks' image: the
        scene from several views with every candidate tinted and numbered. Pick one with
        select_gaussians(scene_id, candidate=N)."""
        info, images = await run_blocking(ctx, studio_of(ctx).find_objects, scene_id, size=size,
                                          owner=owner_of(ctx), progress=None)
        return content_blocks(info, images)

    @tool("Select Gaussians", WRITE)
    async def select_gaussians(
        ctx: Context, scene_id: str,
        all: Annotated[bool, Field(description="select every Gaussian")] = False,
        label: Annotated[str | None, Field(max_length=80, description="an object label of the scene")] = None,
        candidate: Annotated[int | None, Field(ge=1, description="a candidate number from find_objects")] = None,
        support: Annotated[int | None, Field(ge=1, description="a support number from find_objects (floor, table "
                                                               "top), e.g. to name it 'table'")] = None,
        box_min: Vec3 | None = None,
        box_max: Vec3 | None = None,
        sphere_center: Vec3 | None = None,
        sphere_radius: Annotated[float | None, Field(gt=0)] = None,
        ids: Annotated[list[int] | None, Field(max_length=2_000_000, description="Gaussian ids")] = None,
        selection: Annotated[str | None, Field(max_length=80, description="a stored selection (id or name), e.g. "
                                                                     "to subtract it from `base`")] = None,
        op: Annotated[Literal["new", "union", "intersect", "subtract"],
                      Field(description="combine with `base`: union/intersect/subtract; 'new' ignores base")] = "new",
        base: Annotated[str | None, Field(description="an earlier selection_id (or name) for op")] = None,
        name: Annotated[str | None, Field(max_length=80, description="name it ('vase', 'table'): every tool then "
                                                                      "accepts the name where it takes an id")] = None,
        forward: Annotated[Vec3 | None, Field(description="the object's front direction (e.g. [1, 0, 0] when it "
                                                           "faces +x): sides and 'forward' are then read from it")] = None,
        preview: bool = True,
    ) -> ImageResult:
        """Select Gaussians: all, by label, by find_objects candidate or support, by box or sphere (canonical frame:
        +z up), by ids or a stored selection; combine with an earlier selection (union / intersect / subtract).

        Returns the selection_id, count, bounding box, centre, a preview with the selection highlighted and
        the rest dimmed, and `left_behind`: the unselected Gaussians inside / just around it that would stay
        behind if it moved (visible weight shares; a preview of them when over 2%). Boxes may leave a coordinate open by using a very large number. A name persists with the
        scene and names the object for place_object, constraints and describe_scene(layout=true)."""
        info, images = await run_blocking(
            ctx, studio_of(ctx).select, scene_id, all=all, label=label, candidate=candidate, box_min=box_min,
            box_max=box_max, sphere_center=sphere_center, sphere_radius=sphere_radius, ids=ids, op=op, base=base,
            name=name, preview=preview, owner=owner_of(ctx), support=support, forward=forward, selection=selection)
        return content_blocks(info, images)

    @tool("Place an object", READ)
    async def place_object(
        ctx: Context, scene_id: str,
        object: Annotated[str, Field(max_length=80, description="what to move: a name ('vase'), a selection id or "
                                                                "'candidate N'")],
        relation: Annotated[Literal["on", "under", "beside", "in_front_of", "behind", "left_of", "right_of", "inside",
                                    "at_edge"], Field(description="where it goes relative to the target")],
        target: Annotated[str | None, Field(max_length=80, description="relative to what: a name ('table'), a "
                                            "selection id, 'candidate N' or 'support N'; for at_edge the surface "
                                            "(default: what it stands on)")] = None,
        direction: Annotated[Literal["forward", "backward", "front", "back", "left", "right", "+x", "-x", "+y", "-y"]
                             | None, Field(description="at_edge: which way (front = +x, left = +y; forward = the "
                                                       "object's own forward, the default when it has one)")] = None,
        frame: Annotated[Literal["auto", "canonical", "target"], Field(
            description="sides of the target: 'auto' uses the target's forward when it has one, else the canonical "
                        "frame")] = "auto",
        gap: Annotated[float | None, Field(ge=0, le=1e6, description="clearance to neighbours (scene units); "
                                                                    "default one layout cell")] = None,
        preview: bool = True,
        size: Annotated[int, Field(ge=128, le=512)] = 320,
    ) -> ImageResult:
        """Where to put an object relative to another: "put the vase under the table", "the ball next to the mug",
        "the bulldozer drives to the other end of the table and stops at the edge" (at_edge, direction='left').

        Returns a pose that fits (no overlap with supports or objects, resting on the right surface):
        translation and, when needed, a turn about +z (placed = rotation @ (xyz - pivot) + pivot + translation);
        what it rests on; checks; a route (waypoints of the bottom centre; 'lift, move, lower' when it changes
        surface; blocked_by when something is in the way); constraints for propose_phases (ends_at, stays_on,
        no_overlap); working field code for the move; and a before/after preview. Sides are the canonical frame's
        (+x front, +y left) unless the target has a forward (the result says which). Name objects first with
        select_gaussians(scene_id, candidate=N or support=N, name=...). Changes nothing."""
        info, images = await run_blocking(
            ctx, studio_of(ctx).place_object, scene_id, object, relation, target, direction=direction, frame=frame,
            gap=gap, preview=preview, size=size, owner=owner_of(ctx))
        return content_blocks(info, images)

    @tool("Refine a selection", WRITE)
    async def refine_selection(
        ctx: Context,
        selection_id: Annotated[str, Field(max_length=80, description="the selection's id or name")],
        action: Annotated[Literal["grow", "shrink", "drop_outliers", "largest_part", "add_box", "remove_box",
                                  "add_similar_color", "remove_similar_color", "pick_pixel", "complete"],
                          Field(description="how to change the selection")],
        distance: Annotated[float | None, Field(gt=0, description="grow/shrink distance (scene units)")] = None,
        box_min: Vec3 | None = None,
        box_max: Vec3 | None = None,
        gaussian_id: Annotated[int | None, Field(ge=0, description="colour reference for *_similar_color")] = None,
        tolerance: Annotated[float | None, Field(gt=0, le=1, description="colour distance (0-1)")] = None,
        view: ViewName | None = None,
        pixel: Annotated[list[float] | None, Field(min_length=2, max_length=2,
                                                   description="pick_pixel: [x, y] in the image you were shown "
                                                               "(`sheet`); with `cell`, from that cell's top-left")] = None,
        sheet: Annotated[str | None, Field(max_length=40, description="pick_pixel: the sheet_id of that image (a "
                                                                      "render or selection preview)")] = None,
        cell: Annotated[int | None, Field(ge=0, le=64, description="pick_pixel: a cell of the sheet (0-based, "
                                                                   "in reading order)")] = None,
        size: Annotated[int, Field(ge=64, le=1024)] = 320,
        name: Annotated[str | None, Field(max_length=80)] = None,
    ) -> ImageResult:
        """Refine a selection into a new one: grow/shrink by distance, drop outliers, keep the largest connected
        part, add/remove a box, add/remove Gaussians of a similar colour, add what is under a pixel of an image
        you were shown (pick_pixel with its sheet_id; without `sheet`, [u, v] of a bare `view` render at `size`),
        or complete it (add the unselected Gaussians inside its volume, which `left_behind` reports). Returns the
        new selection with a preview; `removed` says how much visible weight a shrinking action took away."""
        info, images = await run_blocking(
            ctx, studio_of(ctx).refine_selection, selection_id, action, distance=distance, box_min=box_min,
            box_max=box_max, gaussian_id=gaussian_id, tolerance=tolerance, view=view, pixel=pixel, size=size,
            name=name, owner=owner_of(ctx), sheet=sheet, cell=cell)
        return content_blocks(info, images)

    # ------------------------------------------------------------------ animation
    @tool("Plan an animation's phases", WRITE)
    async def propose_phases(
        ctx: Context,
        description: Annotated[str, Field(max_length=2000, description="what the user asked for")],
        scene_id: str | None = None,
        selection_id: Annotated[str | None, Field(description="the object (selection id or name); omit for the "
                                                                "whole scene")] = None,
        duration: Annotated[float | None, Field(gt=0, le=60, description="seconds (default 4, or the "
                                                                           "animation's when updating)")] = None,
        phases: Annotated[list[Phase] | None, Field(max_length=32)] = None,
        constraints: Annotated[list[Constraint] | None, Field(max_length=16, description=
            "checked on sampled frames: floor, stay_within, return_to_rest, stationary, max_speed, visible_at_end, "
            "hidden_at_end, and for placements ends_at (position), stays_on (support name), no_overlap (others "
            "names, default everything); place_object suggests the last three")] = None,
        animation_id: Annotated[str | None, Field(description="update this animation's plan")] = None,
        track: Annotated[str | None, Field(max_length=32, description="a track name ('ball'): names the first "
                                           "track of a new animation; with animation_id adds or edits that track "
                                           "(with selection_id and the timing below)")] = None,
        track_kind: Literal["selection", "emitter", "generated"] = "selection",
        start: Annotated[float | None, Field(ge=0, le=60, description="track start, seconds (after `after` "
                                                                       "ends, when given)")] = None,
        after: Annotated[str | None, Field(max_length=32, description="the track starts when this track "
                                                                      "ends")] = None,
        track_duration: Annotated[float | None, Field(gt=0, le=60, description="track length, seconds "
                                                                               "(default: to the end)")] = None,
        reads: Annotated[list[str] | None, Field(max_length=4, description="tracks this track's code reads "
                                                 "(ctx.track_*, track_at, track_reaches)")] = None,
        background: Annotated[Literal["auto", "off"] | None, Field(
            description="auto (default): when the object leaves its footprint its baked shadow lifts and the "
                        "hole is filled (a generated track); off: neither")] = None,
    ) -> dict[str, Any]:
        """Start or update an animation with a timed phase plan; add or edit its tracks (several objects on one clock).

        Without `phases`: returns the design-stage instructions and the object's facts (size, bounds, floor, up
        axis, views) so you can write the phases. With `phases` (ordered, non-overlapping, inside [0, duration]):
        validates and stores the plan and returns the animation_id plus how to write the field code (the
        contract, this selection's ctx values, the helpers). With animation_id, `phases` and `constraints` replace
        the whole animation's plan (every track, on the shared clock): give them all, not only a new track's.
        With animation_id + track: adds/edits that track; a selection overlapping another track's is refused
        with the overlap count."""
        out = await run_blocking(
            ctx, studio_of(ctx).propose_phases, scene_id, description, duration=duration,
            phases=[p.model_dump(mode="json") for p in phases] if phases else None,
            constraints=[c.model_dump(mode="json") for c in constraints] if constraints else None,
            selection_id=selection_id, animation_id=animation_id, track=track, track_kind=track_kind,
            start=start, after=after, track_duration=track_duration, reads=reads, background=background,
            owner=owner_of(ctx))
        return out

    @tool("Set field code", WRITE)
    async def set_field(
        ctx: Context, animation_id: str,
        code: Annotated[str, Field(max_length=20000, description="Python source defining centers(t, xyz, ctx), "
                                   "colors(t, rgb, ctx) and/or opacities(t, alpha, ctx)")],
        hypothesis: Annotated[str, Field(max_length=32, description="variant name, e.g. 'A', 'B'")] = "A",
        parent_version: Annotated[int | None, Field(ge=1, description="the version this refines")] = None,
        feedback: Annotated[str | None, Field(max_length=4000, description="the user's own words it answers "
                                              "(recorded as origin 'feedback'); leave it out when the "
                                              "rewrite follows your own critique or score")] = None,
        track: Annotated[str | None, Field(max_length=32, description="the track this code drives (default: "
                                           "the first); other tracks keep their code")] = None,
    ) -> dict[str, Any]:
        """Validate field code, dry-run it at the phase boundaries, and store it as a new version of a hypothesis.

        Returns what each function does in numbers per phase (centroid path and speed, bounding box, how far points
        moved, mean colour and opacity, share still visible, points below the floor), the plan's constraint checks
        and a flicker check — or an error naming the rule and line to fix. A track's code runs on its own clock
        (t from 0 when the track starts); its diagnostics are its own motion."""
        out = await run_blocking(ctx, studio_of(ctx).set_field, animation_id, code, hypothesis=hypothesis,
                                 parent_version=parent_version, feedback=feedback, track=track,
                                 owner=owner_of(ctx))
        return out

    @tool("Render snapshots", READ)
    async def render_snapshots(
        ctx: Context,
        animation_id: str | None = None,
        scene_id: Annotated[str | None, Field(description="render a scene (no animation)")] = None,
        hypotheses: Annotated[list[str] | None, Field(max_length=8, description="default: all (up to 4)")] = None,
        times: Annotated[list[float] | None, Field(max_length=12, description="seconds; default: where it moves "
                                                   "most (the diagnostics' key times: t=0, the end unless it "
                                                   "is rest again, one inside every phase)")] = None,
        views: Annotated[list[ViewName] | None, Field(max_length=9, description="default ['front']")] = None,
        size: Annotated[int, Field(ge=96, le=768, description="cell size in pixels")] = 256,
        version: Annotated[int | None, Field(ge=1, description="a version (with one hypothesis)")] = None,
        selection_id: Annotated[str | None, Field(description="with scene_id: highlight this selection (id or "
                                                                "name)")] = None,
        overlay: Annotated[Literal["difference", "onion"] | None, Field(
            description="difference: tint what changed from the rest pose (small motions); onion: add a cell per "
                        "row with all times ghosted")] = None,
        margin: Annotated[float | None, Field(ge=0, le=4, description="room around where the object goes over the "
                                                                      "clip, a fraction of it (default 0.2)")] = None,
        zoom: Annotated[float | None, Field(ge=0.1, le=10, description="> 1 closer, < 1 farther")] = None,
    ) -> ImageResult:
        """Render an animation (hypotheses side by side) at given times from given views, as one labelled contact
        sheet (JPEG, rows = hypothesis x view, columns = time). Each view frames where the object goes over the
        whole clip, the same for every cell of a row; `in_frame` says, per hypothesis, the worst share of what
        moves that is inside the cells (under 1: part of it leaves the frame); `shape_maps` how the moved
        Gaussians' shapes followed the motion (rest: unchanged, affine: one map for all, per-gaussian: each its
        own); `simplified` (large scenes) what level of detail left out and its measured error. Look at it,
        then score each hypothesis."""
        info, images = await run_blocking(
            ctx, studio_of(ctx).render_snapshots, animation_id=animation_id, scene_id=scene_id,
            hypotheses=hypotheses, times=times, views=views, size=size, version=version, selection_id=selection_id,
            owner=owner_of(ctx), progress=None, overlay=overlay, margin=margin, zoom=zoom)
        return content_blocks(info, images)

    @tool("Score a hypothesis", WRITE)
    async def score(
        ctx: Context, animation_id: str, hypothesis: str,
        score: Annotated[int, Field(ge=0, le=100)],
        critique: Annotated[str, Field(max_length=4000)] = "",
        by: Literal["model", "user"] = "model",
        version: Annotated[int | None, Field(ge=1)] = None,
    ) -> dict[str, Any]:
        """Record a 0-100 score and critique for a hypothesis' current version (or `version`). Returns the ranking
        and the current best hypothesis."""
        return await run_blocking(ctx, studio_of(ctx).score, animation_id, hypothesis, score, critique, by=by,
                                  version=version, owner=owner_of(ctx))

    @tool("Refine a hypothesis", READ)
    async def refine(
        ctx: Context, animation_id: str,
        hypothesis: Annotated[str | None, Field(description="default: the best-scored")] = None,
        feedback: Annotated[str | None, Field(max_length=4000, description="the user's own words, for "
                                              "conversational refinement; leave it out for the automatic "
                                              "loop (your critique goes to score)")] = None,
        views: Annotated[list[ViewName] | None, Field(max_length=4)] = None,
        zoom: Annotated[float | None, Field(ge=0.1, le=10, description="> 1 closer, < 1 farther")] = None,
    ) -> ImageResult:
        """Everything needed to improve a hypothesis: description, plan, current code, diagnostics, fresh frames
        and the refinement instructions (automatic, or following the user's `feedback`). Submit the rewrite with
        set_field(..., parent_version=N) so it becomes a child version."""
        out, images = await run_blocking(ctx, studio_of(ctx).refine, animation_id, hypothesis=hypothesis,
                                         feedback=feedback, views=views, owner=owner_of(ctx), progress=None,
                                         zoom=zoom)
        return content_blocks(out, images)

    @tool("Diagnose a version", READ)
    async def diagnose(ctx: Context, animation_id: str, hypothesis: str = "A",
                       version: Annotated[int | None, Field(ge=1)] = None,
                       track: Annotated[str | None, Field(max_length=32, description="one track (default: "
                                                                                   "each with code)")] = None,
                       ) -> dict[str, Any]:
        """The diagnostics of a version: per phase numbers, constraint checks, flicker; per track with several."""
        return await run_blocking(ctx, studio_of(ctx).diagnose, animation_id, hypothesis,
                                               version=version, track=track, owner=owner_of(ctx))

    @tool("List animations", READ)
    async def list_animations(ctx: Context) -> dict[str, Any]:
        """The animations of this session with their hypotheses."""
        return {"animations": studio_of(ctx).list_animations(owner_of(ctx))}

    @tool("Describe an animation", READ)
    async def describe_animation(ctx: Context, animation_id: str) -> dict[str, Any]:
        """An animation's tracks (kind, selection, timing), plan, hypotheses (versions, latest scores) and ranking."""
        return studio_of(ctx).describe_animation(animation_id, owner_of(ctx))

    @tool("List versions", READ)
    async def list_versions(ctx: Context, animation_id: str, hypothesis: str = "A") -> dict[str, Any]:
        """The versions of a hypothesis: number, parent, origin (initial/auto_refine/feedback/revert), scores."""
        return studio_of(ctx).versions(animation_id, hypothesis, owner_of(ctx))

    @tool("Compare two versions", READ)
    async def compare_versions(ctx: Context, animation_id: str, hypothesis: str,
                               a: Annotated[int, Field(ge=1)], b: Annotated[int, Field(ge=1)]) -> dict[str, Any]:
        """Code diff and diagnostics side by side for two versions of a hypothesis."""
        return studio_of(ctx).compare_versions(animation_id, hypothesis, a, b, owner_of(ctx))

    @tool("Revert to a version", WRITE)
    async def revert_version(ctx: Context, animation_id: str, hypothesis: str,
                             version: Annotated[int, Field(ge=1)]) -> dict[str, Any]:
        """Make an earlier version current again (stored as a new version copying its code)."""
        return await run_blocking(ctx, studio_of(ctx).revert, animation_id, hypothesis, version, owner_of(ctx))

    # ------------------------------------------------------------------ exports and jobs
    @tool("Export an animation", WRITE)
    async def export_animation(
        ctx: Context, animation_id: str,
        format: Literal["mp4", "gif", "ply_frames", "spz_frames", "splat_frames", "bundle", "html"] = "mp4",
        hypothesis: Annotated[str | None, Field(description="default: the best-scored")] = None,
        fps: Annotated[int, Field(ge=1, le=60)] = 24,
        width: Annotated[int, Field(ge=64, le=1920)] = 512,
        height: Annotated[int, Field(ge=64, le=1920)] = 512,
        camera: Annotated[Literal["fixed", "orbit"], Field(description="fixed view or one orbit")] = "fixed",
        view: ViewName = "front",
    ) -> dict[str, Any]:
        """Export an animation as MP4 or GIF (fixed view or orbit), a PLY/.spz/.splat per frame (file's own frame),
        a bundle (plan, code, scores, diagnostics as JSON, loadable with import_bundle), or html (the interactive
        3D player as one self-contained file that opens from disk; fps up to 30). Runs as a background job:
        returns a job_id at once; poll job_status."""
        return await run_blocking(ctx, studio_of(ctx).export, animation_id, format=format, hypothesis=hypothesis,
                                  fps=fps, width=width, height=height, camera=camera, view=view,
                                  owner=owner_of(ctx))

    @tool("Export job status", WRITE)
    async def job_status(
        ctx: Context, job_id: str,
        wait_s: Annotated[float, Field(ge=0, le=50, description="wait up to this long for it to finish, "
                                                                "with progress notifications")] = 0,
        cancel: Annotated[bool, Field(description="stop the job (no file is written)")] = False,
    ) -> dict[str, Any]:
        """State (queued/running/done/failed/cancelled), progress and result paths of an export job; wait_s
        waits for it (reporting progress), cancel stops it."""
        if wait_s <= 0:
            return studio_of(ctx).job_status(job_id, owner_of(ctx), cancel=cancel)
        return await run_blocking(ctx, studio_of(ctx).job_status, job_id, owner_of(ctx), wait_s=wait_s,
                                  cancel=cancel, progress=None)

    @tool("Import a bundle", WRITE)
    async def import_bundle(ctx: Context, path: Annotated[str, Field(max_length=4096)]) -> dict[str, Any]:
        """Load an animation bundle written by export_animation(format='bundle'): its scene, selection, plan,
        every version and score come back as a new animation."""
        return await run_blocking(ctx, studio_of(ctx).import_bundle, path, owner=owner_of(ctx))

    # ------------------------------------------------------------------ prompts
    def _stage_prompt(stage: str):
        def fn(description: str = "") -> str:
            text = prompts.render(stage, contract=_contract())
            return text + (f"\n\nThe user's description: {description}" if description else "")

        fn.__name__ = stage
        return fn

    for stage, summary in prompts.STAGES.items():
        mcp.prompt(name=stage, description=summary)(_stage_prompt(stage))

    # ------------------------------------------------------------------ resources
    # Resources are read as the caller's owner, like tools: each is a template, since the SDK passes a
    # Context (and so the caller's headers) to templates only.
    async def read_as_caller(ctx: Context, method: str, *args) -> Any:
        try:
            return await run_blocking(ctx, getattr(studio_of(ctx), method), *args, owner=owner_of(ctx))
        except PvfxError as exc:
            raise ResourceNotFoundError(str(exc)) from None

    @mcp.resource("pvfx://scenes{?name}", name="scenes", title="Scenes in this session", mime_type="application/json",
                  description="The scenes this client loaded (or that were shared with it), with their selections "
                              "and animations; ?name=TEXT keeps those whose name contains TEXT")
    async def scenes_resource(ctx: Context, name: str = "") -> str:
        scenes = await read_as_caller(ctx, "list_scenes")
        return to_json_text([s for s in scenes if name.lower() in s["name"].lower()])

    @mcp.resource("pvfx://scene/{scene_id}", name="scene", title="A scene's facts", mime_type="application/json",
                  description="A scene's facts (count, bounds, up axis, labels), selections and animations")
    async def scene_resource(ctx: Context, scene_id: str) -> str:
        return to_json_text(await read_as_caller(ctx, "describe_scene", scene_id))

    @mcp.resource("pvfx://animation/{animation_id}", name="animation", title="An animation",
                  mime_type="application/json", description="An animation: plan, hypotheses, versions, scores")
    async def animation_resource(ctx: Context, animation_id: str) -> str:
        return to_json_text(await read_as_caller(ctx, "describe_animation", animation_id))

    @mcp.resource("pvfx://render/{object_id}/latest", name="latest render", title="Latest render",
                  mime_type="image/jpeg",
                  description="The latest contact sheet rendered for one of your scenes or animations")
    async def render_resource(ctx: Context, object_id: str) -> bytes:
        data = await read_as_caller(ctx, "latest_render", object_id)
        if data is None:
            raise ResourceNotFoundError(f"no render for {object_id} yet: call render_snapshots first")
        return data

    return mcp


def _contract() -> str:
    from pvfx_mcp.executor.contract import CONTRACT_MARKDOWN

    return CONTRACT_MARKDOWN

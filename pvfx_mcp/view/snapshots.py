"""The images a client sees: scene overviews, selection previews, static and animation contact sheets.

Every view is framed on what the model is looking at (``view.framing``): the
scene, the selection, or the rest pose plus where the animated selection goes
over the sampled times. An animation sheet shares its work: one executor round
trip per hypothesis for all times, one covariance map per frame for every view
(``animation.motion``), one static pass per view for everything that does not
move (``view.canvas``), and level of detail on large scenes (``view.lod``),
reported with its measured error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from pvfx_mcp.errors import PvfxError
from pvfx_mcp.imaging import EncodedImage, encode_for_client
from pvfx_mcp.renderer.timing import stage
from pvfx_mcp.scene import Scene

from . import lod as lod_mod
from .canvas import BACKGROUND, view_for
from .framing import motion_bounds, robust_bounds, view_camera
from .layer import moved_layer
from .sheet import SheetMap, view_sheet
from .words import view_caption

MAX_CELLS = 36
# A whole tool result stays under ~1 MB of base64 (Claude Desktop's cap).
RESULT_IMAGE_BUDGET = 700_000

Progress = Callable[[float, float, str], None]
ShouldStop = Callable[[], bool]


class RenderCancelled(PvfxError):
    """The client cancelled the call; the work stopped between two cells."""


@dataclass
class SheetImage:
    caption: str
    encoded: EncodedImage
    map: SheetMap


def _no_progress(*_a) -> None:
    return None


def _never() -> bool:
    return False


def encode(sheet: np.ndarray, caption: str, sheet_map: SheetMap, budget: int = RESULT_IMAGE_BUDGET) -> SheetImage:
    with stage("encoding"):
        enc = encode_for_client(sheet, budget_bytes=budget)
    return SheetImage(caption, enc, sheet_map.shown(enc.width, enc.height))


def _sheet(images, labels, cameras, columns, title, caption) -> SheetImage:
    with stage("encoding"):
        sheet, smap = view_sheet(images, labels, cameras, columns=columns, title=title)
    return encode(sheet, caption, smap)


def scene_overview(scene: Scene, size: int = 320, views: Sequence[str] = ("front", "front-left", "top")) -> SheetImage:
    sv = view_for(scene)
    with stage("framing"):
        lo, hi = robust_bounds(scene.cloud.means)
        cams = [view_camera(v, lo, hi, size) for v in views]
    images = [sv.image(c) for c in cams]
    return _sheet(images, [view_caption(v) for v in views], cams, len(cams), f"{scene.name}: overview",
                  f"{scene.name}: " + ", ".join(views))


def selection_preview(scene: Scene, mask: np.ndarray, size: int = 320,
                      views: Sequence[str] = ("front", "front-left", "top")) -> SheetImage:
    """The selection highlighted and the rest dimmed, from views framed on the selection."""
    from pvfx_mcp.selection.marks import preview_views

    shots = preview_views(scene.cloud, mask, views=views, size=size)
    return _sheet([img for _, img, _ in shots], [v for v, _, _ in shots], [c for _, _, c in shots], len(shots),
                  f"selection: {int(mask.sum())} Gaussians (rest dimmed)", "selection preview: " + ", ".join(views))


def static_sheet(scene: Scene, views: Sequence[str], size: int, mask: np.ndarray | None = None,
                 progress: Progress = _no_progress, should_stop: ShouldStop = _never) -> SheetImage:
    if mask is not None:
        return selection_preview(scene, mask, size=size, views=views)
    sv = view_for(scene)
    with stage("framing"):
        lo, hi = robust_bounds(scene.cloud.means)
        cams = [view_camera(v, lo, hi, size) for v in views]
    images = []
    for i, (v, cam) in enumerate(zip(views, cams)):
        if should_stop():
            raise RenderCancelled(f"cancelled after {i} of {len(views)} views")
        progress(i, len(views), f"rendering {v}")
        images.append(sv.image(cam))
    return _sheet(images, list(views), cams, min(len(cams), 4), scene.name, f"{scene.name}: {', '.join(views)}")


def animation_sheet(scene: Scene, mask: np.ndarray, programs: Sequence[tuple[str, object]], executor,
                    times: Sequence[float], views: Sequence[str], size: int, duration: float, seed: int,
                    progress: Progress = _no_progress, title: str = "", should_stop: ShouldStop = _never,
                    lod: bool = True):
    """One selection moved by each program (a one-track timeline per hypothesis): see ``timeline_sheet``."""
    return timeline_sheet(scene, one_track_timelines(scene, mask, programs, executor, duration, seed), times,
                          views, size, progress=progress, title=title, should_stop=should_stop, lod=lod)


def timeline_sheet(scene: Scene, timelines: Sequence[tuple[str, object]], times: Sequence[float],
                   views: Sequence[str], size: int, progress: Progress = _no_progress, title: str = "",
                   should_stop: ShouldStop = _never, lod: bool = True):
    """Rows = (hypothesis, view), columns = times. Returns (image, facts about the frames).

    ``timelines``: (label, ``animation.timeline.Timeline``) per hypothesis. ``lod``: simplify large scenes
    to this preview's resolution (``view.lod``; the result says what was simplified and the error
    measured); exports never do.
    """
    frames = timeline_frames(scene, timelines, times, views, size, progress, should_stop, lod)
    times = [float(t) for t in times]
    images, labels, cams = [], [], []
    for label in frames.labels:
        for v in views:
            for j, t in enumerate(times):
                images.append(frames.cells[(label, v, j)])
                labels.append(f"{label} · {v} · t={t:g}s")
                cams.append(frames.cameras[v])
    image = _sheet(images, labels, cams, len(times), title[:120], f"{title[:60]}: {len(images)} frames")
    meta = {"cells": len(images), "layout": "rows = hypothesis x view, columns = time", **frames.facts}
    return image, meta


@dataclass
class AnimationFrames:
    labels: list[str]
    cameras: dict  # view -> Camera
    cells: dict  # (label, view, time index) -> (H, W, 3) uint8
    facts: dict


def one_track_timelines(scene: Scene, mask: np.ndarray, programs: Sequence[tuple[str, object]], executor,
                        duration: float, seed: int) -> list[tuple[str, object]]:
    """Each program moving ``mask`` over the whole clip, sharing one rest pose."""
    from pvfx_mcp.animation.motion import RestPose
    from pvfx_mcp.animation.timeline import SelectionTrack, Timeline

    rest = RestPose(scene.cloud, mask)
    return [(label, Timeline(scene.cloud, [SelectionTrack("main", scene.cloud, rest.idx, program, executor,
                                                          (0.0, duration), seed, rest=rest)]))
            for label, program in programs]


def animation_frames(scene: Scene, mask: np.ndarray, programs: Sequence[tuple[str, object]], executor,
                     times: Sequence[float], views: Sequence[str], size: int, duration: float, seed: int,
                     progress: Progress = _no_progress, should_stop: ShouldStop = _never,
                     lod: bool = True) -> AnimationFrames:
    return timeline_frames(scene, one_track_timelines(scene, mask, programs, executor, duration, seed), times,
                           views, size, progress, should_stop, lod)


def timeline_frames(scene: Scene, timelines: Sequence[tuple[str, object]], times: Sequence[float],
                    views: Sequence[str], size: int, progress: Progress = _no_progress,
                    should_stop: ShouldStop = _never, lod: bool = True) -> AnimationFrames:
    """Every cell of an animation sheet: each hypothesis's tracks evaluated once for all times and views,
    drawn as layers over one cached static pass per view (the scene less every driven Gaussian)."""
    from .track_layers import timeline_layers

    times = [float(t) for t in times]
    total = len(timelines) * len(views) * len(times)
    progress(0, total, "evaluating the fields")
    evaluated = []
    for label, tl in timelines:
        if should_stop():
            raise RenderCancelled("cancelled while evaluating the fields")
        with stage("field evaluation"):
            evaluated.append((label, timeline_layers(tl, times)))
    with stage("framing"):
        rest_xyz = [ev.rest_xyz for _, ev in evaluated if len(ev.rest_xyz)]
        rest_xyz = np.concatenate(rest_xyz) if rest_xyz else scene.cloud.means
        moved = [m for _, ev in evaluated for m in ev.moved_points]
        lo, hi = motion_bounds(rest_xyz, moved)
        cameras = {v: view_camera(v, lo, hi, size) for v in views}
    sv = view_for(scene)
    plan = None
    cells: dict = {}
    done = 0
    for label, ev in evaluated:
        for j in range(len(times)):
            with stage("covariance"):
                layers = ev.layers(j)
            # Level of detail simplifies one moving selection over the static scene (one track).
            single = ev.single_rest is not None and len(layers) == 1
            if lod and single and plan is None and not done:  # checked on the first cell: full and simplified
                plan = lod_mod.plan_for(sv, ev.single_rest, list(cameras.values()), size, probe=layers[0])
            for v in views:
                if should_stop():
                    raise RenderCancelled(f"cancelled after {done} of {total} cells")
                progress(done, total, f"{label} {v} t={times[j]:g}s")
                cam = cameras[v]
                simplified = isinstance(plan, lod_mod.LodPlan) and single and \
                    np.array_equal(ev.single_rest.idx, plan.rest.idx)
                cells[(label, v, j)] = plan.image(cam, layers[0]) if simplified else sv.image(cam, layers)
                done += 1
    facts = {"shape_maps": sorted({k for _, ev in evaluated for k in ev.kinds})}
    if plan is not None:
        facts["simplified"] = plan.report()
    counts = sorted({ev.count(j) for _, ev in evaluated for j in range(len(times))})
    if counts and (len(counts) > 1 or counts[0] != scene.cloud.n):
        facts["gaussians_per_frame"] = {"min": counts[0], "max": counts[-1]}
    return AnimationFrames([label for label, _ in evaluated], cameras, cells, facts)

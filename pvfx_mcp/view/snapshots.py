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

import threading
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from pvfx_mcp.errors import PvfxError, RenderCancelled
from pvfx_mcp.imaging import EncodedImage, encode_for_client
from pvfx_mcp.imaging.highlight import difference_from_rest, onion_skin
from pvfx_mcp.renderer.timing import stage
from pvfx_mcp.scene import Scene

from . import lod as lod_mod
from . import visibility
from .canvas import view_for
from .framing import FRAME_MARGIN, motion_bounds, robust_bounds, view_camera
from .parallel import render_each
from .sheet import SheetMap, view_sheet
from .words import view_caption

MAX_CELLS = 36
OVERLAYS = (None, "difference", "onion")
# A whole tool result stays under ~1 MB of base64 (Claude Desktop's cap).
RESULT_IMAGE_BUDGET = 700_000

Progress = Callable[[float, float, str], None]
ShouldStop = Callable[[], bool]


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


def _sheet(images, labels, cameras, columns, title, caption, frame_times=None) -> SheetImage:
    with stage("encoding"):
        sheet, smap = view_sheet(images, labels, cameras, columns=columns, title=title, frame_times=frame_times)
    return encode(sheet, caption, smap)


def scene_overview(scene: Scene, size: int = 320, views: Sequence[str] = ("front", "front-left", "top")) -> SheetImage:
    sv = view_for(scene)
    with stage("framing"):
        lo, hi = robust_bounds(scene.cloud.means)
        cams = [view_camera(v, lo, hi, size) for v in views]
    images = render_each(sv.image, cams, gaussians=scene.cloud.n)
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
    progress(0, len(views), "rendering " + ", ".join(views))
    images = render_each(sv.image, cams, should_stop, lambda k: progress(k, len(views), f"{k} of {len(views)} views"),
                         what="views", gaussians=scene.cloud.n)
    return _sheet(images, list(views), cams, min(len(cams), 4), scene.name, f"{scene.name}: {', '.join(views)}")


def animation_sheet(scene: Scene, mask: np.ndarray, programs: Sequence[tuple[str, object]], executor,
                    times: Sequence[float], views: Sequence[str], size: int, duration: float, seed: int,
                    progress: Progress = _no_progress, title: str = "", should_stop: ShouldStop = _never,
                    lod: bool = True, overlay: str | None = None, margin: float = FRAME_MARGIN):
    """One selection moved by each program (a one-track timeline per hypothesis): see ``timeline_sheet``."""
    return timeline_sheet(scene, one_track_timelines(scene, mask, programs, executor, duration, seed), times,
                          views, size, progress=progress, title=title, should_stop=should_stop, lod=lod,
                          overlay=overlay, margin=margin)


def timeline_sheet(scene: Scene, timelines: Sequence[tuple[str, object]], times: Sequence[float],
                   views: Sequence[str], size: int, progress: Progress = _no_progress, title: str = "",
                   should_stop: ShouldStop = _never, lod: bool = True, overlay: str | None = None,
                   margin: float = FRAME_MARGIN):
    """Rows = (hypothesis, view), columns = times. Returns (image, facts about the frames).

    ``timelines``: (label, ``animation.timeline.Timeline``) per hypothesis. ``lod``: simplify large scenes
    to this preview's resolution (``view.lod``; the result says what was simplified and the error
    measured); exports never do. ``overlay``: "difference" tints what differs from the rest pose in every
    cell; "onion" adds a cell per row with all its times ghosted together. ``margin``: the cameras' margin
    factor around where everything goes over the clip.
    """
    if overlay not in OVERLAYS:
        raise PvfxError(f"unknown overlay {overlay!r}; overlays: {', '.join(o for o in OVERLAYS if o)}")
    frames = timeline_frames(scene, timelines, times, views, size, progress, should_stop, lod, margin)
    times = [float(t) for t in times]
    rest = {v: view_for(scene).image(frames.cameras[v]) for v in views} if overlay == "difference" else {}
    images, labels, cams, cell_times = [], [], [], []
    for label in frames.labels:
        for v in views:
            row = [frames.cells[(label, v, j)] for j in range(len(times))]
            for j, t in enumerate(times):
                images.append(difference_from_rest(row[j], rest[v]) if rest else row[j])
                labels.append(f"{label} · {v} · t={t:g}s" + (" · vs rest" if rest else ""))
                cams.append(frames.cameras[v])
                cell_times.append(t)
            if overlay == "onion":
                images.append(onion_skin(row))
                labels.append(f"{label} · {v} · all times")
                cams.append(frames.cameras[v])
                cell_times.append(times[-1])
    columns = len(times) + (overlay == "onion")
    image = _sheet(images, labels, cams, columns, title[:120], f"{title[:60]}: {len(images)} frames", cell_times)
    layout = "rows = hypothesis x view, columns = time" + (", last column = all times ghosted" if overlay == "onion"
                                                           else "")
    meta = {"cells": len(images), "layout": layout, **frames.facts}
    if overlay == "difference":
        meta["overlay"] = "magenta = changed from the rest pose (stronger = more), blue outline = where it changed"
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


CLIP_PROBES = 9  # times the framing samples over the whole clip
CLIP_POINTS = 20_000  # of a selection track's Gaussians (a fixed subsample)


def clip_path(rest, program, executor, duration: float, seed: int, ctx_extra: dict | None = None) -> list[np.ndarray]:
    """Where (a subsample of) a selection's centres go at a few times over its whole clip (own clock);
    ``ctx_extra``: the track's ctx fields (its code may land on the supports, read other tracks)."""
    from pvfx_mcp.animation.apply import frozen_inputs
    from pvfx_mcp.animation.sampling import subsample_index

    if program is None or "centers" not in getattr(program, "functions", ()):
        return []
    keep = subsample_index(rest.n, CLIP_POINTS)
    xyz, rgb, alpha = frozen_inputs(rest.rest.subset(keep)) if len(keep) < rest.n else (rest.xyz, rest.rgb,
                                                                                        rest.alpha)
    probes = np.linspace(0.0, float(duration), CLIP_PROBES).tolist()
    frames = executor.evaluate(program, xyz, rgb, alpha, probes, duration, seed, functions={"centers"},
                               ctx_extra=ctx_extra or None)
    return [f["centers"] for f in frames if "centers" in f]


def timeline_clip_points(tl) -> list[np.ndarray]:
    """Where every track's Gaussians go over the whole clip: the framing of every cell of a sheet."""
    from pvfx_mcp.animation.timeline import SelectionTrack

    out: list[np.ndarray] = []
    for src in tl.sources:
        if isinstance(src, SelectionTrack):
            out += clip_path(src.rest, src.program, src.executor, src.duration, src.seed, src.ctx_extra)
    return out


def animation_frames(scene: Scene, mask: np.ndarray, programs: Sequence[tuple[str, object]], executor,
                     times: Sequence[float], views: Sequence[str], size: int, duration: float, seed: int,
                     progress: Progress = _no_progress, should_stop: ShouldStop = _never,
                     lod: bool = True, margin: float = FRAME_MARGIN) -> AnimationFrames:
    return timeline_frames(scene, one_track_timelines(scene, mask, programs, executor, duration, seed), times,
                           views, size, progress, should_stop, lod, margin)


class _Frame:
    """One frame's layers, built on first use by whichever thread needs them (the covariance work of one
    hypothesis overlaps the cells of another) and shared by that frame's views."""

    def __init__(self, ev, j: int):
        self.ev, self.j, self._layers = ev, j, None
        self._lock = threading.Lock()

    def get(self):
        with self._lock:
            if self._layers is None:
                with stage("covariance"):
                    self._layers = self.ev.layers(self.j)
            return self._layers


def in_frame_facts(evaluated, cameras: dict) -> dict:
    """Per hypothesis, the worst share over the shown times and views of what moves (or is added) that is
    inside the image: a subject that leaves the frame reads as such, not only in the picture."""
    from .framing import in_frame_share

    out = {}
    for label, ev in evaluated:
        shares = [in_frame_share(m, cam) for m in ev.moved_points for cam in cameras.values() if len(m)]
        if shares:
            out[label] = round(min(shares), 3)
    return out


def timeline_frames(scene: Scene, timelines: Sequence[tuple[str, object]], times: Sequence[float],
                    views: Sequence[str], size: int, progress: Progress = _no_progress,
                    should_stop: ShouldStop = _never, lod: bool = True,
                    margin: float = FRAME_MARGIN) -> AnimationFrames:
    """Every cell of an animation sheet: each hypothesis's tracks evaluated once for all times and views,
    drawn as layers over one cached static pass per view (the scene less every driven Gaussian). Every
    view's camera frames where everything goes over the whole clip (``margin``: its margin factor)."""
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
        for _, tl in timelines:  # the whole clip, not only the times shown: every cell frames the same
            moved += timeline_clip_points(tl)
        lo, hi = motion_bounds(rest_xyz, moved)
        cameras = {v: view_camera(v, lo, hi, size, margin=margin) for v in views}
    sv = view_for(scene)
    frames = {(h, j): _Frame(ev, j) for h, (_, ev) in enumerate(evaluated) for j in range(len(times))}
    plan, cells, full_detail = None, {}, []  # full_detail: (hypothesis, time) of cells the check drew in full
    # Level of detail simplifies one moving selection over the static scene (one track: layer 0 of a frame
    # is the selection, any others only add), checked on every hypothesis that moves that selection.
    if lod and evaluated and evaluated[0][1].single_rest is not None:
        rest0 = evaluated[0][1].single_rest
        checked = [h for h, (_, ev) in enumerate(evaluated)
                   if ev.single_rest is not None and np.array_equal(ev.single_rest.idx, rest0.idx)]
        # Each hypothesis is checked at one frame, one alone at two, spread by ``probe_frames``: as many full
        # renders as one hypothesis's two frames took (a 3M scene draws them one at a time). Hypothesis B of
        # bench_scale's sway, unchecked, came to 28 dB where it tilts the floor's edge into view.
        # (Building the other hypotheses' motions beside the check's full renders took 5 s off a 3M first
        # sheet but raised its peak from 3.96 to 4.25 GB.)
        probe_frames = [(checked[k], j) for k, j in lod_mod.probe_frames([evaluated[h][1] for h in checked],
                                                                          len(times))]
        plan, fulls = lod_mod.plan_for(sv, rest0, [cameras[v] for v in views], size,
                                       probes=lambda: [frames[hj].get()[0] for hj in probe_frames],
                                       motions=frozenset(evaluated[h][1].motion_key for h in checked),
                                       probe_names=[f"{evaluated[h][0]} t={times[j]:g}" for h, j in probe_frames])
        for (h, j), imgs in zip(probe_frames, fulls or ()):
            if len(frames[(h, j)].get()) == 1:  # the check's full renders are these very frames' cells
                cells.update({(evaluated[h][0], v, j): img for v, img in zip(views, imgs)})
                full_detail.append([evaluated[h][0], times[j]])
    jobs = []  # (cell key, camera, frame, simplified, hypothesis): rendered side by side below
    for h, (label, ev) in enumerate(evaluated):
        simplified = lod_mod.is_simplified(plan) and ev.single_rest is not None and \
            np.array_equal(ev.single_rest.idx, plan.idx)
        for j in range(len(times)):
            if should_stop():
                raise RenderCancelled("cancelled while preparing the frames")
            if (label, views[0], j) not in cells:
                jobs += [((label, v, j), cameras[v], frames[(h, j)], simplified, h) for v in views]
    # Each hypothesis's first cell goes first: whichever render thread takes it builds that hypothesis's
    # motion (covariance maps) while the other threads draw cells that are ready or build their own.
    firsts, later, started = [], [], set()
    for job in jobs:
        (later if job[4] in started else firsts).append(job)
        started.add(job[4])
    jobs = firsts + later

    def draw(job):
        _, cam, frame, simplified, _h = job
        layers = frame.get()
        return plan.image(cam, layers[0], layers[1:]) if simplified else sv.image(cam, layers)

    progress(len(cells), total, f"rendering {len(jobs)} cells")
    drawn = plan.drawn() if lod_mod.is_simplified(plan) else scene.cloud.n
    images = render_each(draw, jobs, should_stop,
                         lambda k: progress(len(cells) + k, total, f"{k} of {len(jobs)} cells"), what="cells",
                         gaussians=drawn)
    cells.update({job[0]: img for job, img in zip(jobs, images)})
    facts = {"shape_maps": sorted({k for _, ev in evaluated for k in ev.kinds})}
    facts["in_frame"] = in_frame_facts(evaluated, cameras)
    if plan is not None:
        facts["simplified"] = plan.report()
        if full_detail and lod_mod.is_simplified(plan):
            facts["simplified"]["full_detail"] = full_detail
    elif lod and scene.cloud.n >= visibility.MIN_GAUSSIANS and any(ev.single_rest is None for _, ev in evaluated):
        facts["simplified"] = {"what": "nothing simplified: level of detail covers one moving track",
                               "gaussians": int(scene.cloud.n)}
    counts = sorted({ev.count(j) for _, ev in evaluated for j in range(len(times))})
    if counts and (len(counts) > 1 or counts[0] != scene.cloud.n):
        facts["gaussians_per_frame"] = {"min": counts[0], "max": counts[-1]}
    return AnimationFrames([label for label, _ in evaluated], cameras, cells, facts)

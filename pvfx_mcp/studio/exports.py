"""Export jobs: an animation rendered to MP4/GIF, written as PLY frames, or bundled.

``make_job`` checks everything it can up front (so a bad request fails at once,
not in the background) and returns ``job(ctx)`` for the JobRunner: it streams
frames (one batch of field results in memory at a time), reports progress and
honours cancellation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.export import write_bundle, write_gif, write_mp4, write_ply_frames
from pvfx_mcp.export.clip import make_clip, render_frames
from pvfx_mcp.view import motion_bounds, orbit_framing, orbit_path, view_camera

MAX_FRAMES = 1200
MAX_PLY_FRAMES = 240


def frame_times(duration: float, fps: int) -> list[float]:
    n = max(2, int(round(duration * fps)) + 1)
    if n > MAX_FRAMES:
        raise InvalidArgument(f"{n} frames is more than {MAX_FRAMES}: lower fps")
    return [min(duration, i / fps) for i in range(n)]


def _cameras(frames_bounds, camera: str, view: str, width: int, height: int, n: int):
    lo, hi = frames_bounds
    if camera == "fixed":
        return [view_camera(view, lo, hi, width, height)] * n
    centre, distance, el, az0 = orbit_framing(lo, hi, view)
    return orbit_path(centre, distance, el, n, start_azimuth_deg=az0, width=width, height=height)


def _motion_bounds(timeline, duration: float):
    """Where the tracks go over the clip (a few samples), so the camera keeps them in frame."""
    from pvfx_mcp.view.track_layers import timeline_layers

    probe = timeline_layers(timeline, np.linspace(0.0, duration, 9).tolist())  # centres only: no covariances
    rest = probe.rest_xyz if len(probe.rest_xyz) else timeline.cloud.means
    return motion_bounds(rest, probe.moved_points)


OUTPUT_SUFFIX = {"mp4": ".mp4", "gif": ".gif", "ply_frames": "_ply", "spz_frames": "_spz", "splat_frames": "_splat",
                 "bundle": ".pvfx.zip", "html": ".html"}
FRAME_FORMATS = {"ply_frames": "ply", "spz_frames": "spz", "splat_frames": "splat"}


def output_path(out_dir: Path, anim_id: str, hypothesis: str, version: int, format: str) -> Path:
    """Where an export's file (or, for PLY frames, its folder) goes."""
    return out_dir / f"{anim_id}_{hypothesis}_v{version}{OUTPUT_SUFFIX[format]}"


def make_job(studio, anim, hypothesis: str, version: int, timeline, scene, *, format: str, fps: int,
             width: int, height: int, camera: str, view: str, out_dir: Path, selections: dict | None = None,
             tracks=()):
    """``timeline``: the version's tracks (``animation.timeline.Timeline``); ``selections``: each
    track's selection indices (what a bundle carries); ``tracks``: the same tracks as plain data
    (``export.clip.TrackPart``s), what Ray workers rebuild them from."""
    duration = anim.duration
    if format not in OUTPUT_SUFFIX:
        raise InvalidArgument(f"unknown format {format!r}: {', '.join(OUTPUT_SUFFIX)}")
    if camera not in ("fixed", "orbit"):
        raise InvalidArgument("camera must be 'fixed' or 'orbit'")
    times = frame_times(duration, fps)
    if format in FRAME_FORMATS and len(times) > MAX_PLY_FRAMES:
        raise InvalidArgument(f"{len(times)} PLY frames is more than {MAX_PLY_FRAMES}: lower fps")
    ray_frames = getattr(studio, "ray_frames", None) if format in ("mp4", "gif") else None
    rendered_on = "in-process"
    if ray_frames is not None:  # joined (or started) now: a wrong address fails the call, not the job
        res = ray_frames.resources()
        rendered_on = f"ray {ray_frames.address} ({res['nodes']} node(s), {res['cpus']} CPU(s), {res['gpus']} GPU(s))"
    snapshot = anim.model_copy(deep=True)
    owner = studio.registry.animation_owner(anim.id) or "local"
    scene_ref = studio.scene_entry(anim.scene_id, owner).record()
    if format == "html":
        from pvfx_mcp.player import assets

        from pvfx_mcp.player.session import frame_times as player_frame_times

        assets.require_built()  # fail at once, not in the background
        player_frame_times(duration, min(fps, 30))

    def job(ctx):
        out_dir.mkdir(parents=True, exist_ok=True)
        out = output_path(out_dir, anim.id, hypothesis, version, format)
        if format == "bundle":
            first = next((t.id for t in snapshot.tracks if t.kind == "selection"), None)
            others = {k: v for k, v in (selections or {}).items() if k != first}  # selection.npy holds first's
            path = write_bundle(out, snapshot, scene_ref, selection=(selections or {}).get(first),
                                extras={"hypothesis": hypothesis, "version": version},
                                track_selections=others or None)
            ctx.progress(1, 1, "bundle written")
            return {"files": [str(path)]}
        if format == "html":  # the player with its data inlined (pvfx_mcp.player)
            from pvfx_mcp.player.export_html import export_animation_html

            path = export_animation_html(studio, anim.id, hypothesis, version, owner, out,
                                         fps=min(fps, 30), view=view, progress=ctx.progress,
                                         should_cancel=ctx.cancelled)
            return {"files": [str(path)], "frames": int(round(duration * min(fps, 30))) + 1,
                    "opens": "in any current browser, from disk"}
        if format in FRAME_FORMATS:  # whole-scene frames; the count varies where tracks add Gaussians
            counts: list[int] = []

            def frames():
                for f in timeline.iter_frames(times):
                    counts.append(f.n)
                    yield f

            paths = write_ply_frames(frames(), out, to_file=scene.frame.to_file, format=FRAME_FORMATS[format],
                                     total=len(times), progress=ctx.progress, should_cancel=ctx.cancelled)
            return {"files": [str(paths[0].parent)], "frames": len(paths),
                    "gaussians_per_frame": {"min": min(counts), "max": max(counts)}}
        bounds = _motion_bounds(timeline, duration)
        cams = _cameras(bounds, camera, view, width, height, len(times))
        clip = make_clip(tracks, times, duration, anim.seed, cams)
        if ray_frames is not None:
            images = ray_frames.frames(scene, clip, studio.executor)
        else:
            images = render_frames(scene, clip, range(clip.n_frames), studio.executor, timeline=timeline)
        write = write_mp4 if format == "mp4" else write_gif
        try:
            path = write(images, out, fps=fps, total=len(times), progress=ctx.progress, should_cancel=ctx.cancelled)
        finally:
            images.close()  # cancelled or failed: Ray's remaining tasks are cancelled now, not when collected
        return {"files": [str(path)], "frames": len(times), "fps": fps, "rendered_on": rendered_on}

    return job

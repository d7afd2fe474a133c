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
from pvfx_mcp.export.clip import make_clip, render_frames, timeline_of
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


def _motion_bounds(scene, tracks, executor, duration: float, seed: int):
    """Where the moving Gaussians go over the clip (a few samples of the composed frames' moving part), so
    the camera keeps them in frame."""
    probe = np.linspace(0.0, duration, 9).tolist()
    tl = timeline_of(scene, tracks, seed, executor, faithful=False)
    pts = [f.means for f in tl.iter_frames(probe, dynamic_only=True) if f.n]
    rest = scene.cloud.means[tl.driven] if len(tl.driven) else scene.cloud.means
    return motion_bounds(rest, pts)


OUTPUT_SUFFIX = {"mp4": ".mp4", "gif": ".gif", "ply_frames": "_ply", "bundle": ".pvfx.zip", "html": ".html"}


def output_path(out_dir: Path, anim_id: str, hypothesis: str, version: int, format: str) -> Path:
    """Where an export's file (or, for PLY frames, its folder) goes."""
    return out_dir / f"{anim_id}_{hypothesis}_v{version}{OUTPUT_SUFFIX[format]}"


def make_job(studio, anim, hypothesis: str, version: int, tracks, scene, mask, *, format: str, fps: int,
             width: int, height: int, camera: str, view: str, out_dir: Path):
    """``tracks``: the clip's ``export.clip.TrackPart``s (every track of the animation at this version);
    ``mask``: the first track's selection (what a bundle keeps)."""
    duration, seed = anim.duration, anim.seed
    if format not in OUTPUT_SUFFIX:
        raise InvalidArgument(f"unknown format {format!r}: {', '.join(OUTPUT_SUFFIX)}")
    if camera not in ("fixed", "orbit"):
        raise InvalidArgument("camera must be 'fixed' or 'orbit'")
    times = frame_times(duration, fps)
    if format == "ply_frames" and len(times) > MAX_PLY_FRAMES:
        raise InvalidArgument(f"{len(times)} PLY frames is more than {MAX_PLY_FRAMES}: lower fps")
    executor = studio.executor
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
            path = write_bundle(out, snapshot, scene_ref, selection=mask,
                                extras={"hypothesis": hypothesis, "version": version})
            ctx.progress(1, 1, "bundle written")
            return {"files": [str(path)]}
        if format == "html":  # the player with its data inlined (pvfx_mcp.player)
            from pvfx_mcp.player.export_html import export_animation_html

            path = export_animation_html(studio, anim.id, hypothesis, version, owner, out,
                                         fps=min(fps, 30), view=view, progress=ctx.progress,
                                         should_cancel=ctx.cancelled)
            return {"files": [str(path)], "frames": int(round(duration * min(fps, 30))) + 1,
                    "opens": "in any current browser, from disk"}
        if format == "ply_frames":
            frames = timeline_of(scene, tracks, seed, executor).iter_frames(times)
            paths = write_ply_frames(frames, out, to_file=scene.frame.to_file,
                                     total=len(times), progress=ctx.progress, should_cancel=ctx.cancelled)
            return {"files": [str(paths[0].parent)], "frames": len(paths)}
        bounds = _motion_bounds(scene, tracks, executor, duration, seed)
        cams = _cameras(bounds, camera, view, width, height, len(times))
        clip = make_clip(tracks, times, duration, seed, cams)
        if ray_frames is not None:
            images = ray_frames.frames(scene, clip, executor)
        else:
            images = render_frames(scene, clip, range(clip.n_frames), executor)
        if format == "mp4":
            path = write_mp4(images, out, fps=fps, total=len(times), progress=ctx.progress,
                             should_cancel=ctx.cancelled)
        else:
            path = write_gif(images, out, fps=fps, total=len(times), progress=ctx.progress,
                             should_cancel=ctx.cancelled)
        return {"files": [str(path)], "frames": len(times), "fps": fps, "rendered_on": rendered_on}

    return job

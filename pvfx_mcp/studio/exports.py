"""Export jobs: an animation rendered to MP4/GIF, written as PLY frames, or bundled.

``make_job`` checks everything it can up front (so a bad request fails at once,
not in the background) and returns ``job(ctx)`` for the JobRunner: it streams
frames (one batch of field results in memory at a time), reports progress and
honours cancellation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pvfx_mcp.animation import iter_frames
from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.export import orbit, write_bundle, write_gif, write_mp4, write_ply_frames
from pvfx_mcp.studio import snapshots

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
        return [snapshots.view_camera(view, lo, hi, width, height)] * n
    centre = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo)) / 2 + 1e-6
    az0, el = snapshots.NAMED_VIEWS[view]
    distance = radius / np.tan(np.radians(20.0)) * 1.05
    return orbit(centre, distance, el, n, start_azimuth_deg=az0, width=width, height=height)


def _motion_bounds(scene, mask, program, executor, duration: float, seed: int):
    """Where the selection goes over the clip (a few samples), so the camera keeps it in frame."""
    probe = np.linspace(0.0, duration, 9).tolist()
    pts = [f.means[mask] for f in iter_frames(scene.cloud, mask, program, executor, probe, duration, seed,
                                             faithful=False)]
    return snapshots.motion_bounds(scene.cloud.means[mask], pts)


OUTPUT_SUFFIX = {"mp4": ".mp4", "gif": ".gif", "ply_frames": "_ply", "bundle": ".pvfx.zip"}


def output_path(out_dir: Path, anim_id: str, hypothesis: str, version: int, format: str) -> Path:
    """Where an export's file (or, for PLY frames, its folder) goes."""
    return out_dir / f"{anim_id}_{hypothesis}_v{version}{OUTPUT_SUFFIX[format]}"


def make_job(studio, anim, hypothesis: str, version: int, program, scene, mask, *, format: str, fps: int,
             width: int, height: int, camera: str, view: str, out_dir: Path):
    duration, seed = anim.duration, anim.seed
    if format not in ("mp4", "gif", "ply_frames", "bundle"):
        raise InvalidArgument(f"unknown format {format!r}: mp4, gif, ply_frames or bundle")
    if camera not in ("fixed", "orbit"):
        raise InvalidArgument("camera must be 'fixed' or 'orbit'")
    times = frame_times(duration, fps)
    if format == "ply_frames" and len(times) > MAX_PLY_FRAMES:
        raise InvalidArgument(f"{len(times)} PLY frames is more than {MAX_PLY_FRAMES}: lower fps")
    executor = studio.executor
    snapshot = anim.model_copy(deep=True)
    scene_ref = studio.scene_entry(anim.scene_id, studio.registry.animation_owner(anim.id) or "local").record()

    def job(ctx):
        out_dir.mkdir(parents=True, exist_ok=True)
        out = output_path(out_dir, anim.id, hypothesis, version, format)
        if format == "bundle":
            path = write_bundle(out, snapshot, scene_ref, selection=mask,
                                extras={"hypothesis": hypothesis, "version": version})
            ctx.progress(1, 1, "bundle written")
            return {"files": [str(path)]}
        frames = iter_frames(scene.cloud, mask, program, executor, times, duration, seed)
        if format == "ply_frames":
            paths = write_ply_frames(frames, out, to_file=scene.frame.to_file,
                                     total=len(times), progress=ctx.progress, should_cancel=ctx.cancelled)
            return {"files": [str(paths[0].parent)], "frames": len(paths)}
        bounds = _motion_bounds(scene, mask, program, executor, duration, seed)
        cams = _cameras(bounds, camera, view, width, height, len(times))
        images = (snapshots.render_cloud(f, cams[i], scene) for i, f in enumerate(frames))
        if format == "mp4":
            path = write_mp4(images, out, fps=fps, total=len(times), progress=ctx.progress,
                             should_cancel=ctx.cancelled)
        else:
            path = write_gif(images, out, fps=fps, total=len(times), progress=ctx.progress,
                             should_cancel=ctx.cancelled)
        return {"files": [str(path)], "frames": len(times), "fps": fps}

    return job

"""Exports: MP4/GIF, per-frame PLY, animation bundles, background jobs."""

from pvfx_mcp.export.bundle import Bundle, load_bundle, write_bundle
from pvfx_mcp.export.jobs import JobCancelled, JobContext, JobRunner
from pvfx_mcp.export.ply_frames import frame_name, write_ply_frames
from pvfx_mcp.export.video import (
    ExportCancelled,
    export_video,
    fixed,
    orbit,
    rendered_frames,
    write_gif,
    write_mp4,
    write_video,
)

__all__ = [
    "Bundle",
    "ExportCancelled",
    "JobCancelled",
    "JobContext",
    "JobRunner",
    "export_video",
    "fixed",
    "frame_name",
    "load_bundle",
    "orbit",
    "rendered_frames",
    "write_bundle",
    "write_gif",
    "write_mp4",
    "write_ply_frames",
    "write_video",
]

"""A scene file per animation frame, in the scene file's own frame.

Files are ``frame_0000.ply``, ``frame_0001.ply``... (or ``.spz`` / ``.splat``:
any format the scene registry writes, through the same writers as
``pvfx-mcp convert``), so common splat viewers open them and tools that
expect the source's axes see them unchanged.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterable

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.export.video import ExportCancelled, Progress, ShouldCancel
from pvfx_mcp.workspace.atomic import commit_temp, temp_path_for


def frame_name(i: int, suffix: str = ".ply") -> str:
    return f"frame_{i:04d}{suffix}"


def write_ply_frames(
    clouds: Iterable,
    out_dir: str | os.PathLike,
    to_file: Callable | None = None,
    save: Callable | None = None,
    total: int | None = None,
    progress: Progress | None = None,
    should_cancel: ShouldCancel | None = None,
    format: str = "ply",
) -> list[Path]:
    """Write each canonical-frame ``GaussianCloud`` as ``out_dir/frame_NNNN.<format>``.

    ``to_file``: canonical -> file frame (``scene.frame.to_file``); identity if None.
    ``format``: a writable registry format (``ply``, ``spz``, ``splat``).
    ``save``: ``save(cloud, path)``, default the registry's writer for ``format``.
    Each file appears atomically; a cancelled export keeps the frames already written.
    """
    from pvfx_mcp.scene.formats import BY_NAME, write_scene, writable_text

    fmt = BY_NAME.get(format)
    if fmt is None or fmt.writer is None:
        raise InvalidArgument(f"frames can be written as {writable_text()}, not {format!r}")
    suffix = fmt.suffixes[0]
    if save is None:
        def save(cloud, path):
            return write_scene(cloud, path, format=fmt.name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for i, cloud in enumerate(clouds):
        if should_cancel is not None and should_cancel():
            raise ExportCancelled(f"{fmt.name} frame export cancelled after {i} frames (kept in {out})")
        dest = out / frame_name(i, suffix)
        tmp = temp_path_for(dest, keep_suffix=True)
        try:
            save(to_file(cloud) if to_file else cloud, tmp)
            written.append(commit_temp(tmp, dest))
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        if progress is not None:
            progress(i + 1, total or 0, f"{fmt.name}: frame {i + 1}" + (f"/{total}" if total else ""))
    if not written:
        raise InvalidArgument("no frames to write")
    return written

"""A PLY per animation frame, in the scene file's own frame.

Files are ``frame_0000.ply``, ``frame_0001.ply``... in the standard Inria
3DGS layout (what ``pvfx_mcp.scene.save_ply`` writes), so common splat
viewers open them and tools that expect the source's axes see them unchanged.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterable

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.export.video import ExportCancelled, Progress, ShouldCancel
from pvfx_mcp.workspace.atomic import commit_temp, temp_path_for


def frame_name(i: int) -> str:
    return f"frame_{i:04d}.ply"


def write_ply_frames(
    clouds: Iterable,
    out_dir: str | os.PathLike,
    to_file: Callable | None = None,
    save: Callable | None = None,
    total: int | None = None,
    progress: Progress | None = None,
    should_cancel: ShouldCancel | None = None,
) -> list[Path]:
    """Write each canonical-frame ``GaussianCloud`` as ``out_dir/frame_NNNN.ply``.

    ``to_file``: canonical -> file frame (``scene.frame.to_file``); identity if None.
    ``save``: ``save(cloud, path)``, default ``pvfx_mcp.scene.save_ply``.
    Each file appears atomically; a cancelled export keeps the frames already written.
    """
    if save is None:
        from pvfx_mcp.scene import save_ply as save
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for i, cloud in enumerate(clouds):
        if should_cancel is not None and should_cancel():
            raise ExportCancelled(f"PLY export cancelled after {i} frames (kept in {out})")
        dest = out / frame_name(i)
        tmp = temp_path_for(dest, keep_suffix=True)
        try:
            save(to_file(cloud) if to_file else cloud, tmp)
            written.append(commit_temp(tmp, dest))
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        if progress is not None:
            progress(i + 1, total or 0, f"ply: frame {i + 1}" + (f"/{total}" if total else ""))
    if not written:
        raise InvalidArgument("no frames to write")
    return written

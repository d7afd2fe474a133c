"""The player as one self-contained HTML file: the built page with every chunk of the stream inlined.

It opens from disk (file://) in any current browser: no server, no network, nothing fetched. The data
sits in a ``<script type="application/json">`` element (the page reads it instead of asking a host).
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

from pvfx_mcp.player import assets
from pvfx_mcp.workspace.atomic import commit_temp, temp_path_for

DATA_MARK = "<!--PVFX_DATA-->"


def player_document(streams: list[tuple[dict, list[bytes]]]) -> str:
    """The page with ``streams`` ([(manifest, chunks)], the first one shown first) inlined."""
    page = assets.require_built()
    data = {"manifest": streams[0][0],
            "streams": [{"manifest": m, "chunks": [base64.b64encode(c).decode("ascii") for c in chunks]}
                        for m, chunks in streams]}
    # "<" escaped: text from the model (a description with "</script>") cannot end the element early.
    text = json.dumps(data, separators=(",", ":")).replace("<", "\\u003c")
    return page.replace(DATA_MARK, f'<script type="application/json" id="pvfx-data">{text}</script>', 1)


def write_player_html(path: Path, streams: list[tuple[dict, list[bytes]]]) -> Path:
    dest = Path(path)
    tmp = temp_path_for(dest, keep_suffix=True)
    try:
        tmp.write_text(player_document(streams), encoding="utf-8")
        return commit_temp(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def export_animation_html(studio, animation_id: str, hypothesis: str, version: int, owner: str, path: Path,
                          fps: int, view: str, progress=None, should_cancel=None) -> Path:
    """Make the stream (in the background, reporting progress) and write the file."""
    from pvfx_mcp.export.video import ExportCancelled
    from pvfx_mcp.player.session import open_animation

    assets.require_built()
    ps = open_animation(studio, animation_id, hypothesis, version, owner=owner, fps=fps, view=view)
    total = ps.manifest["frames"]
    while not ps.stream.wait(0.25):
        if should_cancel is not None and should_cancel():
            ps.stream.close()
            raise ExportCancelled(f"html cancelled after {ps.stream.stats.frames_done} frames")
        if progress is not None:
            progress(ps.stream.stats.frames_done, total, f"html: frame {ps.stream.stats.frames_done}/{total}")
    chunks = ps.stream.all_chunks()
    out = write_player_html(path, [(ps.manifest, chunks)])
    if progress is not None:
        progress(total, total, "html written")
    return out

"""Checks shared by everything that opens a scene path: say what is wrong before any parser sees it."""

from __future__ import annotations

from pathlib import Path

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene.formats.registry import check_path_text, readable_text


def check_readable_file(path: Path | str) -> None:
    """NUL in the path, missing, empty: a clear SceneFormatError (a folder is fine: an unbundled SOG)."""
    check_path_text(path)
    path = Path(path)
    try:
        if not path.exists():
            raise SceneFormatError(f"{path}: no such file (pvfx reads {readable_text()})")
        if path.is_file() and path.stat().st_size == 0:
            raise SceneFormatError(f"{path}: the file is empty")
    except OSError as exc:
        raise SceneFormatError(f"{path}: cannot read ({exc.strerror or exc})") from None

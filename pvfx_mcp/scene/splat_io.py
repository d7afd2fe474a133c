"""antimatter15 ``.splat``: ``load_splat`` and ``save_splat`` (the format itself is ``formats/splat.py``)."""

from __future__ import annotations

from pathlib import Path

from pvfx_mcp.scene.formats import read_scene
from pvfx_mcp.scene.formats.splat import RECORD
from pvfx_mcp.scene.formats.splat import write as save_splat
from pvfx_mcp.scene.model import GaussianCloud

__all__ = ["RECORD", "load_splat", "save_splat"]


def load_splat(path: str | Path) -> GaussianCloud:
    return read_scene(path).cloud

"""Standard 3DGS PLY: ``load_ply``, ``read_ply``, ``save_ply`` (the format itself is ``formats/ply.py``)."""

from __future__ import annotations

from pathlib import Path

from pvfx_mcp.scene.formats import read_scene
from pvfx_mcp.scene.formats.ply import LABEL_COMMENT, REQUIRED, parse_label_comments
from pvfx_mcp.scene.formats.ply import write as save_ply
from pvfx_mcp.scene.model import GaussianCloud

__all__ = ["LABEL_COMMENT", "REQUIRED", "load_ply", "parse_label_comments", "read_ply", "save_ply"]


def load_ply(path: str | Path) -> GaussianCloud:
    """A 3DGS PLY as a GaussianCloud in the file's own frame (dirty data dropped or clamped)."""
    return read_ply(path)[0]


def read_ply(path: str | Path) -> tuple[GaussianCloud, dict[int, str]]:
    """The cloud and the label names stored in its header comments."""
    loaded = read_scene(path)
    return loaded.cloud, loaded.label_names

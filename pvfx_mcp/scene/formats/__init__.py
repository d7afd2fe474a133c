"""Scene file formats: one registry (``registry.FORMATS``) and one module per format.

    loaded = read_scene(path)            # any format; .cloud (file frame), .notes, .format, .label_names
    write_scene(cloud, "out.spz")        # the writer the name picks (.ply, .splat, .spz)
    readable_text(), writable_text()     # the words every message and tool description uses
"""

from pvfx_mcp.scene.formats.limits import ReadLimits, current_limits
from pvfx_mcp.scene.formats.registry import (
    BY_NAME,
    FORMATS,
    Loaded,
    SceneFormat,
    check_path_text,
    detect,
    format_for_name,
    formats_table,
    read_scene,
    readable_text,
    writable_text,
    write_scene,
)

__all__ = [
    "BY_NAME",
    "FORMATS",
    "Loaded",
    "ReadLimits",
    "SceneFormat",
    "check_path_text",
    "current_limits",
    "detect",
    "format_for_name",
    "formats_table",
    "read_scene",
    "readable_text",
    "writable_text",
    "write_scene",
]

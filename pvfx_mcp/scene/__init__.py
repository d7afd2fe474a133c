"""Scenes: the GaussianCloud contract, file formats (``formats``), the canonical frame, the default scene.

    loaded = read_scene(path)                                # any format, file frame, + notes
    write_scene(cloud, "out.spz")                            # the writer the name picks
    cloud = load_ply(path)                                   # file frame
    scene = load_scene_file(path, up=None, center=False)     # canonical frame + CanonicalFrame
    scene = load_default_scene("tabletop")                   # built-in, labelled
    scene = load_scene("tabletop" | "builtin:tabletop" | path)
"""

from pvfx_mcp.scene.default_scene import DEFAULT_SCENE_NAMES, LABEL_NAMES, load_default_scene
from pvfx_mcp.scene.formats import FORMATS, read_scene, readable_text, writable_text, write_scene
from pvfx_mcp.scene.frame import AXES, CanonicalFrame
from pvfx_mcp.scene.model import SH_C0, GaussianCloud
from pvfx_mcp.scene.ply_io import load_ply, read_ply, save_ply
from pvfx_mcp.scene.scene import Scene, load_scene, load_scene_file, scene_from_cloud
from pvfx_mcp.scene.splat_io import load_splat, save_splat
from pvfx_mcp.scene.up_detect import UpDetection, detect_up

__all__ = [
    "AXES",
    "DEFAULT_SCENE_NAMES",
    "FORMATS",
    "LABEL_NAMES",
    "SH_C0",
    "CanonicalFrame",
    "GaussianCloud",
    "Scene",
    "UpDetection",
    "detect_up",
    "load_default_scene",
    "load_ply",
    "load_scene",
    "load_scene_file",
    "load_splat",
    "read_ply",
    "read_scene",
    "readable_text",
    "save_ply",
    "save_splat",
    "scene_from_cloud",
    "writable_text",
    "write_scene",
]

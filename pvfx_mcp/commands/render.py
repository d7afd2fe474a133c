"""`pvfx-mcp render SCENE --out OUT.png`: one still image of a scene.

Named views and azimuth/elevation speak the canonical frame (+z up, +x
forward) and frame the scene's bounding box. ``--camera CAM.json`` is a
camera in the file's own coordinates (OpenCV axes), so it renders the
file-frame cloud directly.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene import Scene, load_scene

from pvfx_mcp.commands.scene_args import add_scene_argument, add_up_argument

NAME = "render"
HELP = "Render a still image of a 3DGS scene from a named view, an orbit angle or a camera file."
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scene_argument(parser)
    parser.add_argument("--view", help="named view: front, left, back, right, the diagonals (front-left...), top")
    parser.add_argument("--azimuth", type=float, help="degrees around +z; 0 = front (+x), 90 = left (+y)")
    parser.add_argument("--elevation", type=float, help="degrees above the horizon (default 20)")
    parser.add_argument("--distance", type=float, help="camera distance from the bbox centre (default: fit the bbox)")
    parser.add_argument("--camera", help="camera JSON {fx, fy, cx, cy, width, height, viewmat} in the file's frame")
    parser.add_argument("--width", type=int, default=None, help="image width in pixels (default 512)")
    parser.add_argument("--height", type=int, default=None, help="image height in pixels (default 512)")
    parser.add_argument("--fov", type=float, default=40.0, help="vertical field of view in degrees (default 40)")
    add_up_argument(parser)
    parser.add_argument("--background", default="0,0,0", help="R,G,B in 0..1 (or 0..255 integers), default 0,0,0")
    parser.add_argument("--out", required=True, help="output image (.png or .jpg)")


def parse_background(text: str) -> tuple[float, float, float]:
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(np.isfinite(values)) or min(values) < 0:
        raise InvalidArgument(f"--background {text!r}: expected three numbers R,G,B in 0..1 (e.g. 1,1,1 for white)")
    if max(values) > 1.0:  # 0..255 integers
        if max(values) > 255:
            raise InvalidArgument(f"--background {text!r}: values must be in 0..1, or 0..255")
        values = [v / 255.0 for v in values]
    return values[0], values[1], values[2]


def build_camera(scene: Scene, args: argparse.Namespace):
    """(camera, cloud to draw, sh_dir_transform) for the arguments."""
    from pvfx_mcp.renderer import NAMED_VIEWS, Camera
    from pvfx_mcp.view.framing import framed_camera, orbit_at

    width = 512 if args.width is None else args.width
    height = 512 if args.height is None else args.height
    if not (1 <= width <= 8192 and 1 <= height <= 8192):
        raise InvalidArgument(f"--width/--height must be in 1..8192, got {width}x{height}")
    if args.camera:
        if args.view or args.azimuth is not None or args.elevation is not None or args.distance is not None:
            raise InvalidArgument("--camera cannot be combined with --view/--azimuth/--elevation/--distance")
        path = Path(args.camera)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise InvalidArgument(f"--camera {path}: no such file") from None
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InvalidArgument(f"--camera {path}: not readable JSON ({exc})") from None
        try:
            cam = Camera.from_json(data)
        except ValueError as exc:
            raise InvalidArgument(f"--camera {path}: {exc}") from None
        if args.width is not None or args.height is not None:
            cam = cam.with_size(width, height)
        return cam, scene.file_cloud(), None  # file-frame camera, file-frame cloud: SH as stored

    if args.view and (args.azimuth is not None or args.elevation is not None):
        raise InvalidArgument("give either --view or --azimuth/--elevation, not both")
    if args.view:
        if args.view not in NAMED_VIEWS:
            raise InvalidArgument(f"unknown view {args.view!r}; valid views: {', '.join(NAMED_VIEWS)}")
        az, el = NAMED_VIEWS[args.view]
    else:
        az = 0.0 if args.azimuth is None else args.azimuth
        el = 20.0 if args.elevation is None else args.elevation
    if not -90.0 < el < 90.0:  # the orbit's up vector degenerates at the poles
        raise InvalidArgument(f"--elevation must be strictly between -90 and 90, got {el}")
    lo, hi = scene.cloud.bbox()
    try:
        if args.distance is not None:
            if not args.distance > 0:
                raise InvalidArgument(f"--distance must be > 0, got {args.distance}")
            cam = orbit_at((lo + hi) / 2, az, el, args.distance, width, height, fov_deg=args.fov)
        else:
            cam = framed_camera(az, el, lo, hi, width, height, fov_deg=args.fov)
    except ValueError as exc:
        raise InvalidArgument(str(exc)) from None
    return cam, scene.cloud, scene.frame.sh_dir_transform


def render_image(scene: Scene, args: argparse.Namespace) -> np.ndarray:
    """(H, W, 3) uint8."""
    from pvfx_mcp.renderer import to_uint8
    from pvfx_mcp.view import render_gaussians

    background = parse_background(args.background)
    cam, cloud, sh_dir = build_camera(scene, args)
    out = render_gaussians(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh, cam,
                           background=background, sh_dir_transform=sh_dir)
    return to_uint8(out.rgb)


def run(args: argparse.Namespace) -> int:
    import imageio.v3 as iio

    out = Path(args.out)
    if out.suffix.lower() not in IMAGE_SUFFIXES:
        raise InvalidArgument(f"--out {out}: use a .png or .jpg file name")
    if not out.parent.is_dir():
        raise InvalidArgument(f"--out {out}: directory {out.parent} does not exist")
    parse_background(args.background)  # fail before the slow part
    scene = load_scene(args.scene, up=args.up)
    image = render_image(scene, args)
    iio.imwrite(out, image)
    print(f"wrote {out} ({image.shape[1]}x{image.shape[0]}, scene {scene.name}, up {scene.frame.up_axis})")
    return 0

"""antimatter15 ``.splat``: 32 bytes per Gaussian, little-endian, no header.

    position f32 x3 | scale f32 x3 (linear) | RGBA u8 x4 | quaternion u8 x4 (w, x, y, z)

Colour is the degree-0 SH colour (rgb / 255 = SH_C0 * f_dc + 0.5), alpha the
activated opacity (a / 255). Quaternion bytes map 0 -> -1 and 255 -> 1, i.e.
(q - 127.5) / 127.5: checked against the PLY that was converted from the same
``.splat`` (the (q - 128) / 128 variant is off by up to 6e-3 there).

The count is the file size / 32, checked against the cap before the file is
memory-mapped (never read whole).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene import stored
from pvfx_mcp.scene.formats.base import Decoded, check_parent, file_size
from pvfx_mcp.scene.formats.limits import ReadLimits
from pvfx_mcp.scene.model import SH_C0, GaussianCloud

RECORD = np.dtype(
    [("position", "<f4", 3), ("scale", "<f4", 3), ("rgba", "u1", 4), ("rot", "u1", 4)]
)
assert RECORD.itemsize == 32


def read(path: Path, limits: ReadLimits) -> Decoded:
    size = file_size(path)
    if size % RECORD.itemsize:
        raise SceneFormatError(
            f"{path}: {size} bytes is not a multiple of 32, so this is not an antimatter15 "
            ".splat file (or it is truncated)"
        )
    limits.check_count(path, size // RECORD.itemsize)
    rec = np.memmap(path, dtype=RECORD, mode="r")
    means = np.array(rec["position"], dtype=np.float32)
    scales = np.array(rec["scale"], dtype=np.float32)
    rgba = rec["rgba"].astype(np.float32) / 255.0
    dc = ((rgba[:, :3].astype(np.float64) - 0.5) / SH_C0).astype(np.float32)
    quats = stored.normalize_quats((rec["rot"].astype(np.float64) - 127.5) / 127.5)
    cloud = GaussianCloud(means=means, quats=quats, scales=scales, opacities=rgba[:, 3].copy(), sh=dc[:, None, :])
    return Decoded(cloud, detail=".splat")


def write(cloud: GaussianCloud, path: str | Path, **_ignored) -> Path:
    """Write the cloud as .splat (degree-0 colour only; higher SH bands are dropped)."""
    path = Path(path)
    check_parent(path)
    rec = np.empty(cloud.n, dtype=RECORD)
    rec["position"] = cloud.means
    rec["scale"] = cloud.scales
    rgb = SH_C0 * cloud.sh[:, 0, :].astype(np.float64) + 0.5
    rec["rgba"][:, :3] = np.clip(np.round(rgb * 255.0), 0, 255)
    rec["rgba"][:, 3] = np.clip(np.round(cloud.opacities.astype(np.float64) * 255.0), 0, 255)
    q = stored.normalize_quats(cloud.quats).astype(np.float64)
    rec["rot"] = np.clip(np.round(q * 127.5 + 127.5), 0, 255)
    try:
        rec.tofile(path)
    except OSError as exc:
        raise SceneFormatError(f"cannot write {path}: {exc.strerror}") from None
    return path

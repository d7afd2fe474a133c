"""PlayCanvas ``.compressed.ply``: chunks of 256 Gaussians, each quantised within its chunk's bounds.

A binary PLY with three elements (layout as splat-transform reads it):

- ``chunk``: float ``min_/max_x y z``, ``min_/max_scale_x y z`` (log-scales)
  and optionally ``min_/max_r g b``, one row per 256 Gaussians;
- ``vertex``: uint ``packed_position`` (11-10-11 bit lerps within the chunk),
  ``packed_rotation`` (2-bit index of the largest of rot_0..3, three 10-bit
  components scaled by 1/sqrt(2)), ``packed_scale`` (11-10-11),
  ``packed_color`` (8-8-8-8: rgb colour, then opacity as a byte);
- ``sh`` (optional): uchar ``f_rest_*``, (byte + 0.5) / 256 mapped to [-4, 4].

Axes as in a standard PLY.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene import stored
from pvfx_mcp.scene.formats.base import Decoded, file_size, sh_from_rest
from pvfx_mcp.scene.formats.limits import ReadLimits
from pvfx_mcp.scene.formats.ply_header import PlyHeader, check_binary_size, read_header
from pvfx_mcp.scene.model import SH_C0, GaussianCloud

CHUNK = 256
CHUNK_PROPS = ("min_x", "min_y", "min_z", "max_x", "max_y", "max_z",
               "min_scale_x", "min_scale_y", "min_scale_z", "max_scale_x", "max_scale_y", "max_scale_z")
COLOR_PROPS = ("min_r", "min_g", "min_b", "max_r", "max_g", "max_b")
VERTEX_PROPS = ("packed_position", "packed_rotation", "packed_scale", "packed_color")


def sniff(head: bytes) -> bool:
    end = head.find(b"end_header")
    text = head[:end if end >= 0 else len(head)]
    return head[:3] == b"ply" and b"element chunk" in text and b"packed_position" in text


def read(path: Path, limits: ReadLimits) -> Decoded:
    return read_with_header(path, read_header(path, limits), limits)


def _table(path: Path, header: PlyHeader, name: str, size: int) -> np.ndarray:
    element = header.element(name)
    offset = check_binary_size(path, header, name, size)
    return np.memmap(path, dtype=element.row_dtype(header.byte_order), mode="r", offset=offset, shape=(element.count,))


def read_with_header(path: Path, header: PlyHeader, limits: ReadLimits) -> Decoded:
    if header.byte_order is None:
        raise SceneFormatError(f"{path}: a compressed PLY must be binary, this one is ASCII")
    chunk_el, vertex_el, sh_el = header.element("chunk"), header.element("vertex"), header.element("sh")
    if chunk_el is None or vertex_el is None:
        raise SceneFormatError(f"{path}: a compressed PLY needs 'chunk' and 'vertex' elements (has {header.element_names()})")
    missing = [p for p in CHUNK_PROPS if p not in chunk_el.names()] + \
              [p for p in VERTEX_PROPS if p not in vertex_el.names()]
    if missing:
        raise SceneFormatError(f"{path}: compressed PLY without {', '.join(missing)}")
    n = vertex_el.count
    if n == 0:
        raise SceneFormatError(f"{path}: the PLY holds 0 Gaussians")
    limits.check_count(path, n)
    if chunk_el.count != (n + CHUNK - 1) // CHUNK:
        raise SceneFormatError(
            f"{path}: compressed PLY with {chunk_el.count:,} chunks for {n:,} Gaussians "
            f"(needs {(n + CHUNK - 1) // CHUNK:,}, one per {CHUNK})"
        )
    if sh_el is not None and sh_el.count != n:
        raise SceneFormatError(f"{path}: compressed PLY 'sh' element has {sh_el.count:,} rows for {n:,} Gaussians")
    size = file_size(path)
    chunks = _table(path, header, "chunk", size)
    verts = _table(path, header, "vertex", size)
    sh_table = _table(path, header, "sh", size) if sh_el is not None else None

    ci = np.arange(n) // CHUNK

    def lerp(lo: str, hi: str, t: np.ndarray) -> np.ndarray:
        a = chunks[lo].astype(np.float64)[ci]
        b = chunks[hi].astype(np.float64)[ci]
        return a * (1 - t) + b * t

    def unorm(v: np.ndarray, shift: int, bits: int) -> np.ndarray:
        return ((v >> np.uint32(shift)) & np.uint32((1 << bits) - 1)).astype(np.float64) / ((1 << bits) - 1)

    pos = verts["packed_position"].astype(np.uint32)
    means = np.stack([lerp("min_x", "max_x", unorm(pos, 21, 11)),
                      lerp("min_y", "max_y", unorm(pos, 11, 10)),
                      lerp("min_z", "max_z", unorm(pos, 0, 11))], axis=1).astype(np.float32)
    sc = verts["packed_scale"].astype(np.uint32)
    log_s = np.stack([lerp("min_scale_x", "max_scale_x", unorm(sc, 21, 11)),
                      lerp("min_scale_y", "max_scale_y", unorm(sc, 11, 10)),
                      lerp("min_scale_z", "max_scale_z", unorm(sc, 0, 11))], axis=1)
    rot = verts["packed_rotation"].astype(np.uint32)
    abc = np.stack([(unorm(rot, s, 10) - 0.5) * np.sqrt(2.0) for s in (20, 10, 0)], axis=1)
    largest = (rot >> np.uint32(30)).astype(np.int64)
    q = np.empty((n, 4), np.float64)  # rot_0..rot_3 (w x y z)
    for comp in range(4):
        others = [i for i in range(4) if i != comp]
        rows = largest == comp
        q[np.ix_(rows, others)] = abc[rows]
    q[np.arange(n), largest] = np.sqrt(np.maximum(0.0, 1.0 - (abc * abc).sum(axis=1)))
    col = verts["packed_color"].astype(np.uint32)
    rgb = np.stack([unorm(col, 24, 8), unorm(col, 16, 8), unorm(col, 8, 8)], axis=1)
    if all(p in chunk_el.names() for p in COLOR_PROPS):
        rgb = np.stack([lerp("min_r", "max_r", rgb[:, 0]), lerp("min_g", "max_g", rgb[:, 1]),
                        lerp("min_b", "max_b", rgb[:, 2])], axis=1)
    dc = ((rgb - 0.5) / SH_C0).astype(np.float32)
    opacities = unorm(col, 0, 8).astype(np.float32)
    rest = None
    if sh_table is not None:
        names = sh_table.dtype.names
        if len(names) not in (9, 24, 45) or any(f"f_rest_{i}" not in names for i in range(len(names))):
            raise SceneFormatError(f"{path}: compressed PLY 'sh' element needs f_rest_0..8, 0..23 or 0..44")
        if any(sh_table.dtype[f"f_rest_{i}"] != np.uint8 for i in range(len(names))):
            raise SceneFormatError(f"{path}: compressed PLY 'sh' properties must be uchar")
        # One byte a coefficient: 0 and 255 are the ends, the rest bucket centres; a table does the mapping.
        byte = np.arange(256, dtype=np.float64)
        table = ((np.where(byte == 0, 0.0, np.where(byte == 255, 1.0, (byte + 0.5) / 256.0)) - 0.5) * 8.0)
        order = [sh_table.dtype.names.index(f"f_rest_{i}") for i in range(len(names))]
        raw = np.asarray(sh_table).view(np.uint8).reshape(n, len(names))[:, order]
        rest = table.astype(np.float32)[raw]
    with np.errstate(all="ignore"):
        cloud = GaussianCloud(means=means, quats=stored.normalize_quats(q), scales=stored.exp_scales(log_s),
                              opacities=opacities, sh=sh_from_rest(dc, rest))
    return Decoded(cloud, detail="PlayCanvas compressed PLY")

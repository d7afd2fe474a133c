"""Niantic ``.spz``: read versions 1-4, write version 3 (gzip) by default.

Layout (Niantic's spec, github.com/nianticlabs/spz): a header (magic "NGSP",
version, count, SH degree, fractional bits, flags), then per-attribute
arrays: positions (24-bit fixed point; float16 in v1), alphas (u8, the
activated opacity), colours (u8, SH DC * 0.15 + 0.5), scales (u8, (log + 10)
* 16), rotations (v1-v2: x y z as u8, w derived; v3+: "smallest three" in
32 bits), SH rest (u8, (x * 128) + 128, coefficient-major, channel inner).
v1-v3 gzip the header and arrays as one stream; v4 has a plain 32-byte header,
a table of contents and one zstd stream per attribute.

Axes: the spec calls RUB (three.js) the storage convention, but nothing in a
v1-v3 file says which frame it was packed from, and the converters people use
(Niantic's own ply_to_spz / spz_to_ply, PlayCanvas's splat-transform) store
and read raw, without a flip. pvfx reads raw too, so a PLY converted by those
tools loads exactly as the PLY does; a file packed from RDF data into RUB
(y and z negated, e.g. from a three.js app) is the same scene turned 180
degrees about x, which up detection handles (the canonical frame that comes
out is the same). A v4 coordinate-system extension, when present, is said in
the load notes.

Written here rather than through a package: the PyPI spz packages are young
(0.0.x bindings, or one that pulls in numba), none bounds decompression by
the header it has just checked, and the codec is ~200 lines of numpy.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene import stored
from pvfx_mcp.scene.formats.base import Decoded, check_parent, file_size
from pvfx_mcp.scene.formats.inflate import GZIP_MAGIC, BoundedGunzip, zstd_exact
from pvfx_mcp.scene.formats.limits import ReadLimits
from pvfx_mcp.scene.model import GaussianCloud

MAGIC = 0x5053474E  # "NGSP" little-endian
V4_MAGIC = b"NGSP"
LEGACY_HEADER = struct.Struct("<IIIBBBB")  # 16 bytes
V4_HEADER = struct.Struct("<IIIBBBBI12s")  # 32 bytes
COLOR_SCALE = 0.15
FLAG_ANTIALIASED = 0x1
FLAG_EXTENSIONS = 0x2
EXT_COORDINATE_SYSTEM = 0xADBE0003
COORDINATE_SYSTEMS = ["unspecified", "LDB", "RDB", "LUB", "RUB", "LDF", "RDF", "LUF", "RUF",
                      "LFD", "RFD", "LFU", "RFU", "LBD", "RBD", "LBU", "RBU"]
SQRT1_2 = np.sqrt(0.5)
WRITE_VERSION = 3  # gzip: read by every spz reader in use (v4 needs zstd and a 2025+ reader)
ATTRIBUTES = ("positions", "alphas", "colors", "scales", "rotations", "sh")


def sniff(head: bytes) -> bool:
    return head[:4] == V4_MAGIC


def sh_dim(degree: int) -> int:
    """SH coefficients per channel above the DC term."""
    return (degree + 1) ** 2 - 1


def layout(version: int, n: int, degree: int) -> dict[str, int]:
    """Byte size of each attribute array, in file order."""
    return {
        "positions": n * 3 * (2 if version == 1 else 3),
        "alphas": n,
        "colors": n * 3,
        "scales": n * 3,
        "rotations": n * (4 if version >= 3 else 3),
        "sh": n * sh_dim(degree) * 3,
    }


def _check_header(path: Path, version: int, n: int, degree: int, fractional_bits: int, limits: ReadLimits,
                  allowed: range) -> None:
    if version not in allowed:
        container = "a gzip stream" if allowed.start == 1 else "an uncompressed NGSP header"
        raise SceneFormatError(
            f"{path}: spz version {version} in {container} is not one pvfx reads (versions 1-3 are gzip "
            "streams, version 4 has an uncompressed NGSP header)"
        )
    if n == 0:
        raise SceneFormatError(f"{path}: the spz file holds 0 Gaussians")
    limits.check_count(path, n)
    if degree > 4:
        raise SceneFormatError(f"{path}: spz SH degree {degree} (the format allows 0-4)")
    if fractional_bits > 24:
        raise SceneFormatError(f"{path}: spz fractional bits {fractional_bits} (a 24-bit position has at most 24)")


def read(path: Path, limits: ReadLimits) -> Decoded:
    size = file_size(path)
    with open(path, "rb") as f:
        head = f.read(4)
        f.seek(0)
        if head[:2] == GZIP_MAGIC:
            return _read_legacy(path, f, size, limits)
        if head == V4_MAGIC:
            return _read_v4(path, f, size, limits)
    raise SceneFormatError(
        f"{path}: not an spz file: it starts neither with gzip data (spz v1-v3) nor with 'NGSP' (spz v4)"
    )


def _read_legacy(path: Path, f, size: int, limits: ReadLimits) -> Decoded:
    g = BoundedGunzip(f, path)
    hdr = g.read(LEGACY_HEADER.size)
    if len(hdr) < LEGACY_HEADER.size:
        raise SceneFormatError(f"{path}: gzip data ends before the 16-byte spz header")
    magic, version, n, degree, fbits, flags, _ = LEGACY_HEADER.unpack(hdr)
    if magic != MAGIC:
        raise SceneFormatError(
            f"{path}: gzip-compressed, but not an spz file (no 'NGSP' header inside); "
            "a gzipped PLY or .splat must be unpacked first"
        )
    _check_header(path, version, n, degree, fbits, limits, range(1, 4))
    sizes = layout(version, n, degree)
    total = sum(sizes.values())
    limits.check_ratio(path, LEGACY_HEADER.size + total, size, "the gzip stream")
    payload = g.read(total)
    if len(payload) < total:
        raise SceneFormatError(
            f"{path}: truncated spz: the header promises {n:,} Gaussians ({total:,} bytes of data) but the "
            f"gzip stream holds {len(payload):,}"
        )
    arrays, at = {}, 0
    for name, nbytes in sizes.items():
        arrays[name] = memoryview(payload)[at:at + nbytes]
        at += nbytes
    notes = []
    if flags & FLAG_EXTENSIONS:
        notes += _extension_notes(g.read(64 * 1024))
    return _decode(path, version, n, degree, fbits, flags, arrays, notes)


def _read_v4(path: Path, f, size: int, limits: ReadLimits) -> Decoded:
    hdr = f.read(V4_HEADER.size)
    if len(hdr) < V4_HEADER.size:
        raise SceneFormatError(f"{path}: truncated spz: shorter than the 32-byte v4 header")
    magic, version, n, degree, fbits, flags, n_streams, toc_at, _ = V4_HEADER.unpack(hdr)
    _check_header(path, version, n, degree, fbits, limits, range(4, 5))
    sizes = {k: v for k, v in layout(version, n, degree).items() if v}
    if n_streams != len(sizes):
        raise SceneFormatError(f"{path}: spz v4 header names {n_streams} streams where SH degree {degree} has {len(sizes)}")
    toc_end = toc_at + 16 * n_streams
    if toc_at < V4_HEADER.size or toc_end > size or toc_at > 1 << 20:
        raise SceneFormatError(f"{path}: corrupt spz v4: its table of contents at byte {toc_at:,} is not in the file")
    f.seek(toc_at)
    toc = np.frombuffer(f.read(16 * n_streams), dtype="<u8").reshape(n_streams, 2)
    compressed_total = int(toc[:, 0].sum(dtype=np.float64)) if n_streams else 0
    if compressed_total > size - toc_end:
        raise SceneFormatError(
            f"{path}: truncated spz v4: its streams need {compressed_total:,} bytes after the table of contents, "
            f"the file holds {size - toc_end:,}"
        )
    for (name, want), (_, got) in zip(sizes.items(), toc):
        if int(got) != want:
            raise SceneFormatError(
                f"{path}: corrupt spz v4: the {name} stream claims {int(got):,} bytes where {n:,} Gaussians "
                f"need {want:,}"
            )
    limits.check_ratio(path, sum(sizes.values()), compressed_total, "the zstd streams")
    notes = []
    if flags & FLAG_EXTENSIONS and toc_at > V4_HEADER.size:
        f.seek(V4_HEADER.size)
        notes += _extension_notes(f.read(toc_at - V4_HEADER.size))
    arrays = {}
    f.seek(toc_end)
    for (name, want), (comp, _) in zip(sizes.items(), toc):
        arrays[name] = zstd_exact(path, f.read(int(comp)), want, name)
    arrays.setdefault("sh", b"")
    return _decode(path, version, n, degree, fbits, flags, arrays, notes)


def _extension_notes(blob: bytes) -> list[str]:
    """What the extension records say that matters to a reader (the coordinate system)."""
    notes, at = [], 0
    while at + 8 <= len(blob):
        kind, length = struct.unpack_from("<II", blob, at)
        payload = blob[at + 8:at + 8 + length]
        if kind == EXT_COORDINATE_SYSTEM and len(payload) >= 4:
            code = struct.unpack_from("<I", payload)[0]
            name = COORDINATE_SYSTEMS[code] if code < len(COORDINATE_SYSTEMS) else f"unknown ({code})"
            notes.append(f"the spz file says its axes are {name}; pvfx reads it as stored and detects up from "
                         "the geometry (state up= to override)")
        at += 8 + length
    return notes


def _decode(path: Path, version: int, n: int, degree: int, fbits: int, flags: int, arrays, notes) -> Decoded:
    if version == 1:
        means = np.frombuffer(arrays["positions"], dtype="<f2").reshape(n, 3).astype(np.float32)
    else:
        b = np.frombuffer(arrays["positions"], dtype=np.uint8).reshape(n * 3, 3).astype(np.int32)
        fixed = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
        fixed = (fixed ^ 0x800000) - 0x800000  # sign-extend 24 bits
        means = (fixed.astype(np.float64) / (1 << fbits)).astype(np.float32).reshape(n, 3)
    opacities = np.frombuffer(arrays["alphas"], dtype=np.uint8).astype(np.float32) / np.float32(255.0)
    colors = np.frombuffer(arrays["colors"], dtype=np.uint8).reshape(n, 3).astype(np.float64)
    dc = ((colors / 255.0 - 0.5) / COLOR_SCALE).astype(np.float32)
    log_s = np.frombuffer(arrays["scales"], dtype=np.uint8).reshape(n, 3).astype(np.float32) / np.float32(16.0)
    scales = stored.exp_scales(log_s - np.float32(10.0))
    if version >= 3:
        xyzw = _unpack_smallest_three(np.frombuffer(arrays["rotations"], dtype="<u4"))
    else:
        xyz = np.frombuffer(arrays["rotations"], dtype=np.uint8).reshape(n, 3).astype(np.float64) / 127.5 - 1.0
        w = np.sqrt(np.maximum(0.0, 1.0 - (xyz * xyz).sum(axis=1)))
        xyzw = np.concatenate([xyz, w[:, None]], axis=1)
    quats = stored.normalize_quats(xyzw[:, [3, 0, 1, 2]])
    dim = sh_dim(degree)
    sh = np.empty((n, 1 + min(dim, 15), 3), np.float32)
    sh[:, 0, :] = dc
    if dim:
        rest = np.frombuffer(arrays["sh"], dtype=np.uint8).reshape(n, dim, 3)[:, :15, :]
        sh[:, 1:, :] = (rest.astype(np.float32) - np.float32(128.0)) / np.float32(128.0)
    if degree == 4:
        notes.append("SH band 4 dropped (pvfx renders SH degrees 0-3)")
    if flags & FLAG_ANTIALIASED:
        notes.append("the spz file was trained with antialiasing (mip-splatting); pvfx renders it as plain 3DGS")
    cloud = GaussianCloud(means=means, quats=quats, scales=scales, opacities=opacities, sh=sh)
    return Decoded(cloud, notes=notes, detail=f"SPZ v{version}")


def _unpack_smallest_three(packed: np.ndarray) -> np.ndarray:
    """(N, 4) x y z w from spz v3's 2-bit index of the largest + three 10-bit (sign, 9-bit magnitude)."""
    p = packed.astype(np.uint32)
    largest = (p >> np.uint32(30)).astype(np.int64)
    q = np.zeros((len(p), 4), np.float64)
    for j in range(4):
        # Components are packed from the last index down, the lowest bits holding the highest index.
        k = (3 - j) - (largest > j)
        value = (p >> (10 * k).astype(np.uint32)) & np.uint32(1023)
        mag = (value & np.uint32(511)).astype(np.float64) * (SQRT1_2 / 511.0)
        q[:, j] = np.where(largest == j, 0.0, np.where(value & np.uint32(512), -mag, mag))
    rest = np.sqrt(np.maximum(0.0, 1.0 - (q * q).sum(axis=1)))
    q[np.arange(len(p)), largest] = rest
    return q


# ---------------------------------------------------------------------------- writing
def _to_u8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.round(x), 0, 255).astype(np.uint8)


def _quantize_sh(x: np.ndarray, bits: int) -> np.ndarray:
    bucket = 1 << (8 - bits)
    q = np.round(x.astype(np.float64) * 128.0) + 128.0
    q = np.floor((np.clip(q, 0, 255) + bucket // 2) / bucket) * bucket
    return np.clip(q, 0, 255).astype(np.uint8)


def _pack_smallest_three(xyzw: np.ndarray) -> np.ndarray:
    q = xyzw / np.maximum(np.linalg.norm(xyzw, axis=1, keepdims=True), 1e-30)
    largest = np.argmax(np.abs(q), axis=1)
    negate = q[np.arange(len(q)), largest] < 0
    comp = largest.astype(np.uint32)
    for i in range(4):
        mag = np.minimum((511.0 * np.abs(q[:, i]) / SQRT1_2 + 0.5).astype(np.uint32), 511)
        bits = (((q[:, i] < 0) ^ negate).astype(np.uint32) << 9) | mag
        comp = np.where(largest == i, comp, (comp << np.uint32(10)) | bits)
    return comp.astype("<u4")


def pack(cloud: GaussianCloud, version: int = WRITE_VERSION) -> tuple[bytes, dict[str, np.ndarray]]:
    """The header fields (as the legacy 16-byte header) and each attribute array, as spz stores them."""
    if version not in (2, 3, 4):
        raise SceneFormatError(f"pvfx writes spz versions 2, 3 and 4, not {version}")
    n, degree = cloud.n, cloud.sh_degree
    reach = float(np.abs(cloud.means).max()) if n else 0.0
    # 12 fractional bits (~0.25 mm in metres) as Niantic writes, fewer where the scene reaches past 2048 units.
    fbits = 12
    while fbits > 0 and reach * (1 << fbits) >= (1 << 23) - 1:
        fbits -= 1
    if reach * (1 << fbits) >= (1 << 23) - 1:
        raise SceneFormatError(f"cannot write spz: coordinates reach {reach:,.0f}, beyond spz's 24-bit range")
    fixed = np.round(cloud.means.astype(np.float64) * (1 << fbits)).astype(np.int32)
    positions = fixed.astype("<i4").view(np.uint8).reshape(-1, 4)[:, :3]
    xyzw = stored.normalize_quats(cloud.quats).astype(np.float64)[:, [1, 2, 3, 0]]
    if version >= 3:
        rotations = _pack_smallest_three(xyzw).view(np.uint8)
    else:
        xyzw = np.where(xyzw[:, 3:4] < 0, -xyzw, xyzw)
        rotations = _to_u8(xyzw[:, :3] * 127.5 + 127.5)
    sh_bytes = np.empty((n, 0), np.uint8)
    if degree:
        rest = cloud.sh[:, 1:, :]  # (N, dim, 3): coefficient-major, channel inner, as spz stores it
        sh_bytes = np.concatenate([_quantize_sh(rest[:, :3], 5), _quantize_sh(rest[:, 3:], 4)], axis=1)
    arrays = {
        "positions": positions,
        "alphas": _to_u8(cloud.opacities.astype(np.float64) * 255.0),
        "colors": _to_u8(cloud.sh[:, 0, :].astype(np.float64) * (COLOR_SCALE * 255.0) + 127.5),
        "scales": _to_u8((stored.log_scales(cloud.scales).astype(np.float64) + 10.0) * 16.0),
        "rotations": rotations,
        "sh": sh_bytes,
    }
    header = LEGACY_HEADER.pack(MAGIC, version, n, degree, fbits, 0, 0)
    return header, {k: np.ascontiguousarray(v) for k, v in arrays.items()}


def write(cloud: GaussianCloud, path: str | Path, version: int = WRITE_VERSION, **_ignored) -> Path:
    """Write ``.spz`` (v3 gzip by default; raw axes, as splat-transform and Niantic's CLI do)."""
    path = Path(path)
    check_parent(path)
    header, arrays = pack(cloud, version)
    try:
        with open(path, "wb") as out:
            if version < 4:
                z = zlib.compressobj(6, zlib.DEFLATED, 16 + zlib.MAX_WBITS)
                out.write(z.compress(header))
                for name in ATTRIBUTES:
                    out.write(z.compress(arrays[name].tobytes()))
                out.write(z.flush())
            else:
                import zstandard

                _, _, n, degree, fbits, _, _ = LEGACY_HEADER.unpack(header)
                streams = [zstandard.ZstdCompressor(level=9).compress(arrays[k].tobytes())
                           for k in ATTRIBUTES if arrays[k].size]
                out.write(V4_HEADER.pack(MAGIC, 4, n, degree, fbits, 0, len(streams), V4_HEADER.size, b"\0" * 12))
                sizes = [arrays[k].size for k in ATTRIBUTES if arrays[k].size]
                out.write(np.array([[len(s), u] for s, u in zip(streams, sizes)], dtype="<u8").tobytes())
                for s in streams:
                    out.write(s)
    except OSError as exc:
        raise SceneFormatError(f"cannot write {path}: {exc.strerror}") from None
    return path

"""Generated hostile scene files, one function per class; each returns (path, expected message fragment).

The fragment is what the SceneFormatError must say; ``None`` means the file
loads (dirty data dropped or clamped, with a note). Used by
test_formats_hostile.py, which loads them all in a child process and checks
time and peak memory.
"""

from __future__ import annotations

import gzip
import json
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

PROPS = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
         "rot_0", "rot_1", "rot_2", "rot_3"]


def ply_header(count: int, fmt: str = "binary_little_endian", props=PROPS, extra: str = "") -> bytes:
    lines = ["ply", f"format {fmt} 1.0", extra, f"element vertex {count}"]
    lines += [f"property float {p}" for p in props] + ["end_header"]
    return ("\n".join(line for line in lines if line) + "\n").encode()


def gaussians(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    table = np.zeros(n, dtype=[(p, "<f4") for p in PROPS])
    for p in ("x", "y", "z"):
        table[p] = rng.uniform(-1, 1, n)
    for p in ("scale_0", "scale_1", "scale_2"):
        table[p] = rng.uniform(-5, -3, n)
    table["opacity"] = rng.normal(size=n)
    table["rot_0"] = 1.0
    return table


def spz_legacy(n: int, payload: bytes, version: int = 3, degree: int = 0) -> bytes:
    header = struct.pack("<IIIBBBB", 0x5053474E, version, n, degree, 12, 0, 0)
    return gzip.compress(header + payload, 1)


# ---------------------------------------------------------------------------- PLY
def ply_ascii_claims_1e12(d: Path):
    p = d / "ascii_1e12.ply"
    p.write_bytes(ply_header(10**12, "ascii") + b"0 " * 13 + b"0\n")
    return p, "more than the limit"


def ply_binary_claims_1e12(d: Path):
    p = d / "binary_1e12.ply"
    p.write_bytes(ply_header(10**12) + gaussians(10).tobytes())
    return p, "more than the limit"


def ply_binary_claims_more(d: Path):
    p = d / "binary_more.ply"
    p.write_bytes(ply_header(2_000_000) + gaussians(10).tobytes())
    return p, "more Gaussians than the file holds"


def ply_ascii_claims_more(d: Path):
    p = d / "ascii_more.ply"
    rows = "\n".join(" ".join("0.5" for _ in PROPS) for _ in range(5))
    p.write_bytes(ply_header(2_000_000, "ascii") + rows.encode() + b"\n")
    return p, "more Gaussians than the file holds"


def ply_all_coordinates_3e38(d: Path):
    p = d / "huge_coords.ply"
    t = gaussians(1000)
    t["x"] = 3e38
    p.write_bytes(ply_header(len(t)) + t.tobytes())
    return p, "none of its 1,000 Gaussians is usable"


def ply_some_coordinates_3e38(d: Path):
    p = d / "some_huge_coords.ply"
    t = gaussians(1000)
    t["y"][[3, 30, 300]] = -3e38
    p.write_bytes(ply_header(len(t)) + t.tobytes())
    return p, None


def ply_dirty_opacities_and_scales(d: Path):
    p = d / "dirty.ply"
    t = gaussians(1000)
    t["opacity"][[1, 2]] = np.nan
    t["opacity"][3] = -np.inf
    t["opacity"][4] = np.inf
    t["scale_1"][5] = -np.inf
    t["scale_2"][6] = np.nan
    t["scale_0"][7] = np.inf
    p.write_bytes(ply_header(len(t)) + t.tobytes())
    return p, None


def ply_header_without_end(d: Path):
    p = d / "no_end.ply"
    p.write_bytes(b"ply\nformat ascii 1.0\n" + b"comment padding padding padding\n" * 70_000)
    return p, "no 'end_header'"


def ply_mesh_not_3dgs(d: Path):
    p = d / "mesh.ply"
    head = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n")
    p.write_bytes(head.encode() + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    return p, "not a 3DGS PLY"


def ply_big_endian_truncated(d: Path):
    p = d / "be_cut.ply"
    t = gaussians(100).astype([(n, ">f4") for n in PROPS])
    p.write_bytes(ply_header(100, "binary_big_endian") + t.tobytes()[:-7])
    return p, "truncated"


# ---------------------------------------------------------------------------- SPZ
def spz_gzip_bomb(d: Path):
    p = d / "bomb.spz"
    n, degree = 1_000_000, 3
    payload = bytes(n * (9 + 1 + 3 + 3 + 4 + 45))  # 65 MB of zeros: ~64 KB of gzip
    p.write_bytes(spz_legacy(n, payload, degree=degree))
    return p, "decompression bomb"


def spz_claims_4g(d: Path):
    p = d / "count.spz"
    p.write_bytes(spz_legacy(2**32 - 1, bytes(1000)))
    return p, "more than the limit"


def spz_truncated_stream(d: Path):
    p = d / "short.spz"
    n = 10_000
    rng = np.random.default_rng(1)
    payload = rng.integers(0, 256, n * 20, dtype=np.uint8).tobytes()
    p.write_bytes(spz_legacy(n, payload[: len(payload) // 2]))
    return p, "truncated spz"


def spz_cut_gzip(d: Path):
    p = d / "cut.spz"
    n = 10_000
    rng = np.random.default_rng(2)
    data = spz_legacy(n, rng.integers(0, 256, n * 20, dtype=np.uint8).tobytes())
    p.write_bytes(data[: len(data) // 3])
    return p, "truncated spz"


def spz_gzip_not_spz(d: Path):
    p = d / "text.spz"
    p.write_bytes(gzip.compress(b"hello, I am a gzipped text file, not a splat\n" * 100))
    return p, "not an spz file"


def spz_v4_toc_lies(d: Path):
    p = d / "v4_toc.spz"
    n = 1000
    header = struct.pack("<IIIBBBBI12s", 0x5053474E, 4, n, 0, 12, 0, 5, 32, b"\0" * 12)
    toc = np.array([[10, 10**15]] * 5, dtype="<u8").tobytes()
    p.write_bytes(header + toc + bytes(50))
    return p, "corrupt spz v4"


def spz_v4_stream_longer_than_promised(d: Path):
    import zstandard

    p = d / "v4_long.spz"
    n = 1000
    sizes = [n * 9, n, n * 3, n * 3, n * 4]
    streams = [zstandard.ZstdCompressor().compress(bytes(s * 100)) for s in sizes]
    header = struct.pack("<IIIBBBBI12s", 0x5053474E, 4, n, 0, 12, 0, 5, 32, b"\0" * 12)
    toc = np.array([[len(c), s] for c, s in zip(streams, sizes)], dtype="<u8").tobytes()
    p.write_bytes(header + toc + b"".join(streams))
    return p, "more than the header promises"


def spz_v4_bomb(d: Path):
    import zstandard

    p = d / "v4_bomb.spz"
    n = 5_000_000
    sizes = [n * 9, n, n * 3, n * 3, n * 4]
    streams = [zstandard.ZstdCompressor(level=1).compress(bytes(s)) for s in sizes]
    header = struct.pack("<IIIBBBBI12s", 0x5053474E, 4, n, 0, 12, 0, 5, 32, b"\0" * 12)
    toc = np.array([[len(c), s] for c, s in zip(streams, sizes)], dtype="<u8").tobytes()
    p.write_bytes(header + toc + b"".join(streams))
    return p, "decompression bomb"


# ---------------------------------------------------------------------------- SOG
def _meta(count: int = 1000) -> dict:
    return {"version": 2, "count": count,
            "means": {"mins": [0, 0, 0], "maxs": [1, 1, 1], "files": ["means_l.webp", "means_u.webp"]},
            "scales": {"codebook": [0.0] * 256, "files": ["scales.webp"]}, "quats": {"files": ["quats.webp"]},
            "sh0": {"codebook": [0.0] * 256, "files": ["sh0.webp"]}}


def sog_member_bomb(d: Path):
    p = d / "member_bomb.sog"
    with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("meta.json", json.dumps(_meta()))
        z.writestr("means_l.webp", bytes(300 * 2**20))  # 300 MB of zeros, ~300 KB deflated
    return p, "zip bomb"


def sog_meta_bomb(d: Path):
    p = d / "meta_bomb.sog"
    with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("meta.json", b"{" + b" " * (200 * 2**20) + b"}")
    return p, "zip bomb"


def sog_many_entries(d: Path):
    p = d / "entries.sog"
    with zipfile.ZipFile(p, "w", zipfile.ZIP_STORED) as z:
        z.writestr("meta.json", json.dumps(_meta()))
        for i in range(3000):
            z.writestr(f"e{i}", b"")
    return p, "3,001 entries"


def sog_count_1e12(d: Path):
    p = d / "count.sog"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("meta.json", json.dumps(_meta(10**12)))
    return p, "more than the limit"


def _vp8l_header(width: int, height: int) -> bytes:
    bits = (width - 1) | ((height - 1) << 14) | (1 << 28)
    body = b"\x2f" + struct.pack("<I", bits) + bytes(16)
    chunk = b"VP8L" + struct.pack("<I", len(body)) + body
    return b"RIFF" + struct.pack("<I", 4 + len(chunk)) + b"WEBP" + chunk


def sog_webp_dimensions(d: Path):
    p = d / "webp_dims.sog"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("meta.json", json.dumps(_meta()))
        z.writestr("means_l.webp", _vp8l_header(16383, 16383))
    return p, "16383 x 16383"


def sog_path_traversal(d: Path):
    folder = d / "traversal"
    folder.mkdir()
    meta = _meta()
    meta["means"]["files"] = ["../../../../etc/passwd", "means_u.webp"]
    (folder / "meta.json").write_text(json.dumps(meta))
    return folder / "meta.json", "plain names"


def sog_symlink_out(d: Path):
    folder = d / "symlinked"
    folder.mkdir()
    (folder / "meta.json").write_text(json.dumps(_meta()))
    (folder / "means_l.webp").symlink_to("/etc/hostname")
    return folder, "leads out of its folder"


def sog_deep_json(d: Path):
    folder = d / "deep"
    folder.mkdir()
    (folder / "meta.json").write_bytes(b"[" * 200_000 + b"]" * 200_000)
    return folder, "not valid JSON"


def sog_meta_wrong_types(d: Path):
    folder = d / "types"
    folder.mkdir()
    meta = _meta()
    meta["count"] = "lots"
    (folder / "meta.json").write_text(json.dumps(meta))
    return folder / "meta.json", "no valid Gaussian count"


# ---------------------------------------------------------------------------- .splat, compressed PLY, misc
def splat_1gib(d: Path):
    p = d / "huge.splat"
    with open(p, "wb") as f:
        f.truncate(2**30)  # sparse: 1 GiB that takes no disk
    return p, "33,554,432 Gaussians, more than the limit"


def splat_not_multiple(d: Path):
    p = d / "odd.splat"
    p.write_bytes(bytes(32 * 10 + 5))
    return p, "not a multiple of 32"


def compressed_ply_wrong_chunks(d: Path):
    p = d / "chunks.compressed.ply"
    head = ["ply", "format binary_little_endian 1.0", "element chunk 1"]
    head += [f"property float {k}" for k in ("min_x", "min_y", "min_z", "max_x", "max_y", "max_z", "min_scale_x",
                                              "min_scale_y", "min_scale_z", "max_scale_x", "max_scale_y", "max_scale_z")]
    head += ["element vertex 100000"] + [f"property uint {k}" for k in
                                         ("packed_position", "packed_rotation", "packed_scale", "packed_color")]
    p.write_bytes(("\n".join(head + ["end_header"]) + "\n").encode() + bytes(48 + 16 * 100_000))
    return p, "chunks for 100,000 Gaussians"


def random_bytes_as_each_format(d: Path):
    rng = np.random.default_rng(3)
    out = []
    for name in ("noise.ply", "noise.spz", "noise.sog", "noise.compressed.ply"):
        p = d / name
        p.write_bytes(rng.integers(0, 256, 5000, dtype=np.uint8).tobytes())
        out.append(p)
    return out, "noise"


def zlib_is_not_gzip(d: Path):
    p = d / "zlib.spz"
    p.write_bytes(zlib.compress(b"NGSP" + bytes(100)))
    return p, "not an spz file"


CASES = [v for k, v in dict(globals()).items()
         if callable(v) and k.split("_")[0] in ("ply", "spz", "sog", "splat", "compressed", "random", "zlib")
         and k not in ("ply_header", "spz_legacy")]

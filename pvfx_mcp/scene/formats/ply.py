"""Standard (Inria) 3DGS PLY: read into a GaussianCloud, write one back.

Layout: ``x y z [nx ny nz] f_dc_0..2 [f_rest_*] opacity scale_0..2 rot_0..3``
in any order, binary (either byte order) or ASCII. ``f_rest`` is
channel-major (all R coefficients, then G, then B) and maps to
``sh[:, 1:, c]``. Other scalar vertex properties (normals, ``label``...) are
kept verbatim in ``cloud.extra``; object label names travel in header
comments ``pvfx_label <int> <name>``.

Reading: the header is parsed here (``ply_header``) so counts and sizes are
checked before anything is allocated; binary vertex data is memory-mapped and
ASCII parsed by numpy's C ``loadtxt`` (plyfile's pure-Python ASCII path takes
~30 us a vertex). Writing uses plyfile. The stored parameters (logits,
log-scales, raw quaternions) are kept so load -> save -> load is bit-exact.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import plyfile

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene import stored
from pvfx_mcp.scene.formats.base import Decoded, check_parent, file_size
from pvfx_mcp.scene.formats.limits import ReadLimits
from pvfx_mcp.scene.formats.ply_header import PlyHeader, check_binary_size, read_header
from pvfx_mcp.scene.model import GaussianCloud

POSITION = ("x", "y", "z")
DC = ("f_dc_0", "f_dc_1", "f_dc_2")
SCALE = ("scale_0", "scale_1", "scale_2")
ROT = ("rot_0", "rot_1", "rot_2", "rot_3")
REQUIRED = POSITION + DC + ("opacity",) + SCALE + ROT
NORMALS = ("nx", "ny", "nz")
LABEL_COMMENT = "pvfx_label"
_F_REST = re.compile(r"^f_rest_(\d+)$")
_VALID_REST_COUNTS = {0: 0, 9: 1, 24: 2, 45: 3}  # f_rest count -> SH degree


def is_compressed_header(header: PlyHeader) -> bool:
    """PlayCanvas's chunked, quantised PLY (read by ``compressed_ply``)."""
    vertex, chunk = header.element("vertex"), header.element("chunk")
    return chunk is not None and vertex is not None and "packed_position" in vertex.names()


def read(path: Path, limits: ReadLimits) -> Decoded:
    header = read_header(path, limits)
    if is_compressed_header(header):
        from pvfx_mcp.scene.formats import compressed_ply

        return compressed_ply.read_with_header(path, header, limits)
    data = read_vertex_table(path, header, limits, required=REQUIRED)
    cloud = cloud_from_table(path, data)
    return Decoded(cloud, parse_label_comments(header.comments), detail=f"PLY ({header.format.replace('_', ' ')})")


def read_vertex_table(path: Path, header: PlyHeader, limits: ReadLimits, required=()) -> np.ndarray:
    """The 'vertex' element as a structured array (a read-only memory map for binary files)."""
    vertex = header.element("vertex")
    if vertex is None:
        raise SceneFormatError(f"{path}: PLY has no 'vertex' element (elements: {header.element_names()})")
    if vertex.count == 0:
        raise SceneFormatError(f"{path}: the PLY holds 0 Gaussians")
    missing = [p for p in required if p not in vertex.names()]
    if missing:
        raise SceneFormatError(
            f"{path}: not a 3DGS PLY: missing vertex properties {', '.join(missing)} "
            "(needs x y z, f_dc_0..2, opacity, scale_0..2, rot_0..3)"
        )
    if vertex.has_lists:
        lists = ", ".join(p.name for p in vertex.properties if p.is_list)
        raise SceneFormatError(f"{path}: not a 3DGS PLY: vertex list properties ({lists}); Gaussians have scalars only")
    limits.check_count(path, vertex.count)
    size = file_size(path)
    if header.byte_order is not None:
        offset = check_binary_size(path, header, "vertex", size)
        return np.memmap(path, dtype=vertex.row_dtype(header.byte_order), mode="r", offset=offset,
                         shape=(vertex.count,))
    return _read_ascii_vertices(path, header, size, limits)


def _read_ascii_vertices(path: Path, header: PlyHeader, size: int, limits: ReadLimits) -> np.ndarray:
    if size > limits.max_ascii_bytes:
        raise SceneFormatError(
            f"{path}: an ASCII PLY of {size / 2**20:,.0f} MB is more than the {limits.max_ascii_bytes / 2**20:,.0f} MB "
            "pvfx parses as text (minutes of work); save it as binary_little_endian PLY "
            "(PVFX_MAX_ASCII_BYTES raises the limit)"
        )
    vertex = header.element("vertex")
    skip = 0
    for e in header.elements:
        if e is vertex:
            break
        skip += e.count
    # Every value is at least one character and a separator.
    need = header.data_offset + 2 * (skip + vertex.count * len(vertex.properties))
    if need > size:
        raise SceneFormatError(
            f"{path}: truncated or corrupt PLY data: the header claims {vertex.count:,} vertices of "
            f"{len(vertex.properties)} values, more than the {size:,}-byte file can hold; the header claims "
            "more Gaussians than the file holds, or the file was cut short"
        )
    with open(path, "rb") as f:
        f.seek(header.data_offset)
        try:
            values = np.loadtxt(f, dtype=np.float64, skiprows=skip, max_rows=vertex.count, ndmin=2,
                                comments=None, encoding="ascii")
        except (ValueError, UnicodeDecodeError) as exc:
            raise SceneFormatError(f"{path}: corrupt ASCII PLY data ({_short(exc)})") from None
    if values.shape != (vertex.count, len(vertex.properties)):
        raise SceneFormatError(
            f"{path}: truncated or corrupt PLY data: {values.shape[0]:,} rows of {values.shape[1]} values "
            f"where the header claims {vertex.count:,} rows of {len(vertex.properties)}; the header claims "
            "more Gaussians than the file holds, or the file was cut short"
        )
    table = np.empty(vertex.count, dtype=vertex.row_dtype("<"))
    with np.errstate(invalid="ignore", over="ignore"):
        for i, p in enumerate(vertex.properties):
            table[p.name] = values[:, i]
    return table


def _short(exc: Exception) -> str:
    text = str(exc)
    return text if len(text) < 200 else text[:200] + "..."


CHUNK_ROWS = 1 << 17  # rows copied from the file at a time: one sequential pass, cache-sized pieces


def cloud_from_table(path: Path, data: np.ndarray) -> GaussianCloud:
    """Activated cloud + the stored arrays (for bit-exact writes) from a 3DGS vertex table.

    The table (often a memory map) is read once, front to back, in chunks: picking 40 columns one at
    a time out of a 500 MB map would stride through the whole file 40 times.
    """
    names = data.dtype.names
    rest_names = _f_rest_names(path, names)
    n, k_rest = len(data), len(rest_names) // 3
    used = set(REQUIRED) | set(rest_names)
    extra_names = [name for name in names if name not in used]
    means = np.empty((n, 3), np.float32)
    sh = np.empty((n, 1 + k_rest, 3), np.float32)
    raw_opacity = np.empty(n, np.float32)
    raw_scales = np.empty((n, 3), np.float32)
    raw_quats = np.empty((n, 4), np.float32)
    extra = {name: np.empty(n, data.dtype[name].newbyteorder("=")) for name in extra_names}
    if all(data.dtype[name] == np.dtype("<f4") for name in names):
        # The usual 3DGS layout, all little-endian float32: each chunk is a 2-D array, columns by index.
        col = {name: i for i, name in enumerate(names)}
        pick = {key: [col[n_] for n_ in group] for key, group in
                (("pos", POSITION), ("dc", DC), ("rest", rest_names), ("scale", SCALE), ("rot", ROT))}
        for s in range(0, n, CHUNK_ROWS):
            e = min(n, s + CHUNK_ROWS)
            block = np.array(data[s:e]).view("<f4").reshape(e - s, len(names))
            means[s:e] = block[:, pick["pos"]]
            sh[s:e, 0] = block[:, pick["dc"]]
            if k_rest:
                sh[s:e, 1:] = block[:, pick["rest"]].reshape(e - s, 3, k_rest).transpose(0, 2, 1)
            raw_opacity[s:e] = block[:, col["opacity"]]
            raw_scales[s:e] = block[:, pick["scale"]]
            raw_quats[s:e] = block[:, pick["rot"]]
            for name in extra_names:
                extra[name][s:e] = block[:, col[name]]
        return _activate(means, sh, raw_opacity, raw_scales, raw_quats, extra)
    for s in range(0, n, CHUNK_ROWS):
        e = min(n, s + CHUNK_ROWS)
        chunk = np.array(data[s:e])
        for i, name in enumerate(POSITION):
            means[s:e, i] = chunk[name]
        for i, name in enumerate(DC):
            sh[s:e, 0, i] = chunk[name]
        for c in range(3):
            for j in range(k_rest):
                sh[s:e, 1 + j, c] = chunk[rest_names[c * k_rest + j]]  # f_rest is channel-major
        raw_opacity[s:e] = chunk["opacity"]
        for i, name in enumerate(SCALE):
            raw_scales[s:e, i] = chunk[name]
        for i, name in enumerate(ROT):
            raw_quats[s:e, i] = chunk[name]
        for name in extra_names:
            extra[name][s:e] = chunk[name]
    return _activate(means, sh, raw_opacity, raw_scales, raw_quats, extra)


def _activate(means, sh, raw_opacity, raw_scales, raw_quats, extra) -> GaussianCloud:
    extra[stored.RAW_OPACITY] = raw_opacity
    extra[stored.RAW_SCALES] = raw_scales
    extra[stored.RAW_QUATS] = raw_quats
    with np.errstate(all="ignore"):  # non-finite values are the dirty-data pass's business
        return GaussianCloud(
            means=means,
            quats=stored.normalize_quats(raw_quats),
            scales=stored.exp_scales(raw_scales),
            opacities=stored.sigmoid(raw_opacity),
            sh=sh,
            extra=extra,
        )


def _f_rest_names(path: Path, props) -> list[str]:
    indices = sorted(int(m.group(1)) for p in props if (m := _F_REST.match(p)))
    if len(indices) not in _VALID_REST_COUNTS:
        raise SceneFormatError(
            f"{path}: {len(indices)} f_rest_* properties; a 3DGS PLY has 0, 9, 24 or 45 "
            "(SH degree 0, 1, 2 or 3)"
        )
    if indices != list(range(len(indices))):
        raise SceneFormatError(f"{path}: f_rest_* properties are not numbered 0..{len(indices) - 1}")
    return [f"f_rest_{i}" for i in indices]


def parse_label_comments(comments: list[str]) -> dict[int, str]:
    names: dict[int, str] = {}
    for line in comments:
        parts = line.split(None, 2)
        if len(parts) == 3 and parts[0] == LABEL_COMMENT:
            try:
                names[int(parts[1])] = parts[2].strip()
            except ValueError:
                continue
    return names


def write(
    cloud: GaussianCloud,
    path: str | Path,
    label_names: dict[int, str] | None = None,
    comments: list[str] | tuple[str, ...] = (),
    text: bool = False,
) -> Path:
    """Write the cloud as a standard 3DGS PLY (binary little-endian unless ``text``).

    Normals are written (zeros where the cloud has none) so tools expecting the
    Inria layout read it; every other array in ``cloud.extra`` (e.g. ``label``)
    follows as a vertex property. Label names go into header comments.
    """
    path = Path(path)
    check_parent(path)
    n = cloud.n
    k = cloud.sh.shape[1]
    extra = {name: arr for name, arr in cloud.extra.items() if not stored.is_private_key(name)}
    rest_names = [f"f_rest_{i}" for i in range(3 * (k - 1))]
    columns: list[tuple[str, np.ndarray]] = [(n_, cloud.means[:, i]) for i, n_ in enumerate(POSITION)]
    for i, name in enumerate(NORMALS):
        columns.append((name, extra.pop(name) if name in extra else np.zeros(n, np.float32)))
    columns += [(name, cloud.sh[:, 0, i]) for i, name in enumerate(DC)]
    rest = np.concatenate([cloud.sh[:, 1:, c] for c in range(3)], axis=1) if k > 1 else None
    columns += [(name, rest[:, i]) for i, name in enumerate(rest_names)]
    opacity = stored.stored_or_inverse(
        cloud.opacities, cloud.extra.get(stored.RAW_OPACITY), stored.sigmoid, stored.logit
    )
    scales = stored.stored_or_inverse(
        cloud.scales, cloud.extra.get(stored.RAW_SCALES), stored.exp_scales, stored.log_scales
    )
    quats = stored.stored_or_inverse(
        cloud.quats, cloud.extra.get(stored.RAW_QUATS), stored.normalize_quats, lambda q: q
    )
    columns.append(("opacity", opacity))
    columns += [(name, scales[:, i]) for i, name in enumerate(SCALE)]
    columns += [(name, quats[:, i]) for i, name in enumerate(ROT)]
    for name, arr in extra.items():
        arr = np.asarray(arr)
        if arr.shape != (n,):
            continue  # only per-Gaussian scalars are PLY vertex properties
        columns.append((name, arr))

    dtype = [(name, _ply_dtype(arr)) for name, arr in columns]
    table = np.empty(n, dtype=dtype)
    for name, arr in columns:
        table[name] = arr
    all_comments = list(comments)
    for label, lname in sorted((label_names or {}).items()):
        all_comments.append(f"{LABEL_COMMENT} {int(label)} {lname}")
    element = plyfile.PlyElement.describe(table, "vertex")
    try:
        plyfile.PlyData([element], text=text, byte_order="<", comments=all_comments).write(str(path))
    except OSError as exc:
        raise SceneFormatError(f"cannot write {path}: {exc.strerror}") from None
    return path


def _ply_dtype(arr: np.ndarray) -> str:
    """float32 for floats, the array's own type for integers (PLY has no int64)."""
    kind = np.asarray(arr).dtype
    if np.issubdtype(kind, np.floating):
        return "<f4" if kind.itemsize <= 4 else "<f8"
    if kind == np.bool_:
        return "u1"
    if np.issubdtype(kind, np.integer):
        if kind.itemsize > 4:
            return "<i4" if np.issubdtype(kind, np.signedinteger) else "<u4"
        return kind.newbyteorder("<").str
    raise SceneFormatError(f"cannot write a PLY property of type {kind}")

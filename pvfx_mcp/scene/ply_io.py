"""Standard (Inria) 3DGS PLY: read into a GaussianCloud, write one back.

Layout: ``x y z [nx ny nz] f_dc_0..2 [f_rest_*] opacity scale_0..2 rot_0..3``
in any order, binary or ASCII. ``f_rest`` is channel-major (all R
coefficients, then G, then B) and maps to ``sh[:, 1:, c]``. Other scalar
vertex properties (normals, ``label``...) are kept verbatim in
``cloud.extra``; object label names travel in header comments
``pvfx_label <int> <name>``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import plyfile

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene import stored
from pvfx_mcp.scene.model import GaussianCloud
from pvfx_mcp.scene.validate import check_finite, check_readable_file

POSITION = ("x", "y", "z")
DC = ("f_dc_0", "f_dc_1", "f_dc_2")
SCALE = ("scale_0", "scale_1", "scale_2")
ROT = ("rot_0", "rot_1", "rot_2", "rot_3")
REQUIRED = POSITION + DC + ("opacity",) + SCALE + ROT
NORMALS = ("nx", "ny", "nz")
LABEL_COMMENT = "pvfx_label"
_F_REST = re.compile(r"^f_rest_(\d+)$")
_VALID_REST_COUNTS = {0: 0, 9: 1, 24: 2, 45: 3}  # f_rest count -> SH degree


def load_ply(path: str | Path) -> GaussianCloud:
    """A 3DGS PLY as a GaussianCloud in the file's own frame."""
    cloud, _ = read_ply(path)
    return cloud


def read_ply(path: str | Path) -> tuple[GaussianCloud, dict[int, str]]:
    """The cloud and the label names stored in its header comments."""
    path = Path(path)
    check_readable_file(path)
    try:
        # Memory-mapped reading is ~300x faster than plyfile's mmap=False path;
        # every column is copied out below, so the map is dropped on return.
        ply = plyfile.PlyData.read(str(path), mmap="r")
    except plyfile.PlyHeaderParseError as exc:
        raise SceneFormatError(f"{path}: not a valid PLY header ({exc})") from None
    except plyfile.PlyElementParseError as exc:
        raise SceneFormatError(
            f"{path}: truncated or corrupt PLY data ({exc}); the header claims more "
            "Gaussians than the file holds, or the file was cut short"
        ) from None
    except (ValueError, OSError, EOFError, UnicodeDecodeError) as exc:
        raise SceneFormatError(f"{path}: cannot parse as PLY ({exc})") from None
    if "vertex" not in ply:
        names = ", ".join(e.name for e in ply.elements) or "none"
        raise SceneFormatError(f"{path}: PLY has no 'vertex' element (elements: {names})")
    vertex = ply["vertex"]
    if vertex.count == 0:
        raise SceneFormatError(f"{path}: the PLY holds 0 Gaussians")
    data = vertex.data
    props = {p.name for p in vertex.properties if not isinstance(p, plyfile.PlyListProperty)}
    missing = [p for p in REQUIRED if p not in props]
    if missing:
        raise SceneFormatError(
            f"{path}: not a 3DGS PLY: missing vertex properties {', '.join(missing)} "
            "(needs x y z, f_dc_0..2, opacity, scale_0..2, rot_0..3)"
        )
    rest_names = _f_rest_names(path, props)

    def cols(names) -> np.ndarray:
        return np.stack([np.array(data[n], dtype=np.float32) for n in names], axis=1)

    means = cols(POSITION)
    dc = cols(DC)
    rest = cols(rest_names) if rest_names else np.zeros((len(data), 0), np.float32)
    raw_opacity = np.array(data["opacity"], dtype=np.float32)
    raw_scales = cols(SCALE)
    raw_quats = cols(ROT)
    check_finite(
        path,
        {"position (x, y, z)": means, "f_dc": dc, "f_rest": rest, "opacity": raw_opacity,
         "scale": raw_scales, "rot": raw_quats},
    )
    k_rest = rest.shape[1] // 3
    sh = np.empty((len(data), 1 + k_rest, 3), np.float32)
    sh[:, 0, :] = dc
    for c in range(3):
        sh[:, 1:, c] = rest[:, c * k_rest:(c + 1) * k_rest]

    used = set(REQUIRED) | set(rest_names)
    extra = {
        p.name: np.array(data[p.name])
        for p in vertex.properties
        if p.name not in used and not isinstance(p, plyfile.PlyListProperty)
    }
    extra[stored.RAW_OPACITY] = raw_opacity
    extra[stored.RAW_SCALES] = raw_scales
    extra[stored.RAW_QUATS] = raw_quats
    cloud = GaussianCloud(
        means=means,
        quats=stored.normalize_quats(raw_quats),
        scales=stored.exp_scales(raw_scales),
        opacities=stored.sigmoid(raw_opacity),
        sh=sh,
        extra=extra,
    )
    return cloud, parse_label_comments(ply.comments)


def _f_rest_names(path: Path, props: set[str]) -> list[str]:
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


def save_ply(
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
    if not path.parent.is_dir():
        raise SceneFormatError(f"cannot write {path}: directory {path.parent} does not exist")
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

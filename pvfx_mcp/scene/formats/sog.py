"""PlayCanvas SOG: a ``meta.json`` plus lossless WebP images, read as v1 or v2.

Three forms: a bundled ``.sog`` (a zip of meta.json and the images), an
unbundled folder holding them, or that folder's ``meta.json``. Every image
holds one texel per Gaussian (row-major):

- ``means_l`` / ``means_u``: low / high bytes of 16-bit positions, a lerp
  between ``means.mins`` and ``maxs`` of ``sign(x) * ln(|x| + 1)``.
- ``quats``: "smallest three" rotation, RGB = the three smaller components
  (byte / 255 * 2 - 1) / sqrt(2), A = 252 + the index (w x y z) of the largest.
- ``scales``: log-scales; v2: byte -> 256-entry codebook, v1: a per-axis lerp.
- ``sh0``: RGB = SH DC (v2 codebook, v1 lerp), A = opacity (v2: sigmoid as a
  byte; v1: a lerp of the logit).
- ``shN`` (optional): ``labels`` (16-bit palette index per Gaussian) and
  ``centroids`` (64 palette entries per row, one texel per coefficient).

Coordinates are stored as in the PLY they came from (PlayCanvas's
``Transform.PLY``), so no axes change here. Pillow decodes the WebP images
(lossless WebP is exact); the layout follows splat-transform's readers.

Defences: the zip's directory, each member's declared size and every image's
dimensions are checked against the Gaussian count before anything is
inflated or decoded; names in meta.json must be plain file names, found
beside it (never a path out of the folder).
"""

from __future__ import annotations

import io
import json
import struct
import warnings
import zipfile
from pathlib import Path

import numpy as np

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene import stored
from pvfx_mcp.scene.formats.base import Decoded, file_size
from pvfx_mcp.scene.formats.limits import ReadLimits
from pvfx_mcp.scene.model import GaussianCloud

META = "meta.json"
ZIP_MAGIC = b"PK\x03\x04"
MAX_ZIP_ENTRIES = 256
MAX_ZIP_DIRECTORY = 1 << 20
PALETTE_MAX_TEXELS = 64 * 15 * 1024  # 65,536 palette entries of up to 15 coefficients
SH_COEFFS = {1: 3, 2: 8, 3: 15}
V1_BANDS_BY_WIDTH = {192: 1, 512: 2, 960: 3}
QUAT_SLOTS = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))  # the three stored components per largest index


def sniff_zip(head: bytes) -> bool:
    return head[:4] == ZIP_MAGIC


def sniff_meta(head: bytes) -> bool:
    text = head.lstrip()[:1]
    return text == b"{" and b'"means"' in head


def read(path: Path, limits: ReadLimits) -> Decoded:
    if path.is_dir():
        source, form = _Folder(path / META), "unbundled folder"
    elif path.name.lower().endswith(".json"):
        source, form = _Folder(path), "unbundled meta.json"
    else:
        source, form = _Zip(path, limits), "bundled"
    try:
        meta = _parse_meta(source.where, source.read(META, limits.max_meta_bytes))
        version = meta.get("version")
        if version is None:
            cloud, notes = _decode_v1(source, meta, limits)
            label = "SOG v1"
        elif version == 2:
            cloud, notes = _decode_v2(source, meta, limits)
            label = "SOG v2"
        else:
            raise SceneFormatError(f"{source.where}: SOG meta.json version {version!r}; pvfx reads versions 1 and 2")
    finally:
        source.close()
    return Decoded(cloud, notes=notes, detail=f"{label} ({form})")


# ---------------------------------------------------------------------------- containers
class _Folder:
    def __init__(self, meta_path: Path):
        self.where = meta_path
        self.folder = meta_path.parent.resolve()

    def read(self, name: str, max_bytes: int) -> bytes:
        if name != META:
            _check_plain_name(self.where, name)
        member = (self.folder / name) if name != META else self.where
        if not member.is_file():
            raise SceneFormatError(f"{self.where}: SOG file {name!r} is missing beside meta.json")
        if member.resolve().parent != self.folder:
            raise SceneFormatError(f"{self.where}: SOG file {name!r} leads out of its folder (a symlink?)")
        size = member.stat().st_size
        if size > max_bytes:
            raise SceneFormatError(
                f"{self.where}: SOG file {name!r} is {size:,} bytes, more than the {max_bytes:,} its Gaussians can need"
            )
        return member.read_bytes()

    def close(self) -> None:
        pass


class _Zip:
    def __init__(self, path: Path, limits: ReadLimits):
        self.where = path
        self.limits = limits
        _check_zip_directory(path)
        try:
            self.zip = zipfile.ZipFile(path)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
            raise SceneFormatError(f"{path}: not a readable .sog (zip) file ({exc})") from None

    def read(self, name: str, max_bytes: int) -> bytes:
        if name != META:
            _check_plain_name(self.where, name)
        try:
            info = self.zip.getinfo(name)
        except KeyError:
            raise SceneFormatError(f"{self.where}: the .sog archive has no {name!r}") from None
        if info.flag_bits & 0x1:
            raise SceneFormatError(f"{self.where}: {name!r} in the .sog archive is encrypted")
        if info.file_size > max_bytes:
            raise SceneFormatError(
                f"{self.where}: {name!r} in the .sog archive inflates to {info.file_size:,} bytes, more than the "
                f"{max_bytes:,} its Gaussians can need (a zip bomb?)"
            )
        if info.compress_type != zipfile.ZIP_STORED:
            self.limits.check_ratio(self.where, info.file_size, info.compress_size, f"{name!r} in the .sog archive")
        try:
            with self.zip.open(info) as member:
                data = member.read(max_bytes + 1)  # zipfile stops at the declared size
        except (zipfile.BadZipFile, NotImplementedError, OSError, EOFError, ValueError) as exc:
            raise SceneFormatError(f"{self.where}: cannot read {name!r} from the .sog archive ({exc})") from None
        if len(data) > max_bytes:
            raise SceneFormatError(f"{self.where}: {name!r} in the .sog archive is larger than it declares")
        return data

    def close(self) -> None:
        self.zip.close()


def _check_plain_name(where: Path, name) -> None:
    if (not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name
            or "\x00" in name or ":" in name or len(name) > 255):
        raise SceneFormatError(
            f"{where}: SOG meta.json names the file {name!r}; SOG files must be plain names beside meta.json"
        )


def _check_zip_directory(path: Path) -> None:
    """Entry count and central-directory size from the end record, before zipfile parses the directory."""
    size = file_size(path)
    with open(path, "rb") as f:
        f.seek(max(0, size - 65_557))
        tail = f.read()
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or at + 22 > len(tail):
        raise SceneFormatError(f"{path}: not a readable .sog file: no zip end record (truncated?)")
    entries, directory = struct.unpack_from("<xxxxxxxxxxHI", tail, at)
    if entries == 0xFFFF or directory == 0xFFFFFFFF:
        return  # zip64: zipfile reads the real counts; the per-member checks still apply
    if entries > MAX_ZIP_ENTRIES or directory > MAX_ZIP_DIRECTORY:
        raise SceneFormatError(
            f"{path}: the .sog archive lists {entries:,} entries ({directory:,} bytes of directory); "
            f"a SOG holds a meta.json and a few images"
        )


# ---------------------------------------------------------------------------- meta.json
def _parse_meta(where: Path, blob: bytes) -> dict:
    try:
        meta = json.loads(blob.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise SceneFormatError(f"{where}: SOG meta.json is not valid JSON ({str(exc)[:120]})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("means"), dict):
        raise SceneFormatError(f"{where}: not a SOG meta.json (no 'means' object)")
    return meta


def _section(where: Path, meta: dict, key: str) -> dict:
    value = meta.get(key)
    if not isinstance(value, dict):
        raise SceneFormatError(f"{where}: SOG meta.json has no '{key}' object")
    return value


def _numbers(where: Path, section: dict, key: str, name: str, length: int | None = None) -> np.ndarray:
    value = section.get(key)
    ok = isinstance(value, (list, int, float)) and not isinstance(value, bool)
    if isinstance(value, list):
        ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value) and len(value) <= 65536
    if not ok:
        raise SceneFormatError(f"{where}: SOG meta.json '{name}.{key}' must be a number or a list of numbers")
    arr = np.asarray(value, dtype=np.float64)
    if length is not None and arr.shape != (length,):
        raise SceneFormatError(f"{where}: SOG meta.json '{name}.{key}' must hold {length} numbers")
    return arr


def _files(where: Path, section: dict, name: str, n: int) -> list[str]:
    files = section.get("files")
    if not isinstance(files, list) or len(files) < n or not all(isinstance(f, str) for f in files[:n]):
        raise SceneFormatError(f"{where}: SOG meta.json '{name}.files' must list {n} file name(s)")
    return files[:n]


def _count(where: Path, value, limits: ReadLimits) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise SceneFormatError(f"{where}: SOG meta.json gives no valid Gaussian count ({value!r})")
    if value == 0:
        raise SceneFormatError(f"{where}: the SOG holds 0 Gaussians")
    limits.check_count(where, value)
    return value


# ---------------------------------------------------------------------------- images
def _image(source, name: str, min_texels: int, max_texels: int) -> tuple[np.ndarray, int, int]:
    """(H*W, 4) uint8 RGBA of one lossless WebP, its width and height; dimensions checked before decoding."""
    from PIL import Image, UnidentifiedImageError

    where = source.where
    # Lossless WebP needs at most ~4 bytes a texel plus headers.
    data = source.read(name, 5 * max_texels + 65_536)
    if data[:4] != b"RIFF" or data[8:12] != b"WEBP":
        raise SceneFormatError(f"{where}: SOG image {name!r} is not a WebP file")
    if data[12:16] == b"VP8 ":
        raise SceneFormatError(f"{where}: SOG image {name!r} is lossy WebP; SOG data images must be lossless")
    declared = _webp_size(data)
    if declared is not None:
        _check_texels(where, name, *declared, min_texels, max_texels)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            img = Image.open(io.BytesIO(data), formats=["WEBP"])
            w, h = img.size
            _check_texels(where, name, w, h, min_texels, max_texels)
            if getattr(img, "n_frames", 1) != 1:
                raise SceneFormatError(f"{where}: SOG image {name!r} is animated; SOG images are single frames")
            rgba = np.asarray(img.convert("RGBA"))
    except SceneFormatError:
        raise
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, Image.DecompressionBombError,
            Image.DecompressionBombWarning) as exc:
        raise SceneFormatError(f"{where}: SOG image {name!r} cannot be decoded ({exc})") from None
    return rgba.reshape(-1, 4), w, h


def _webp_size(data: bytes) -> tuple[int, int] | None:
    """Width and height from a WebP's first chunk header (VP8L or VP8X), before any decoder runs."""
    kind = data[12:16]
    if kind == b"VP8L" and len(data) >= 25 and data[20] == 0x2F:
        bits = int.from_bytes(data[21:25], "little")
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if kind == b"VP8X" and len(data) >= 30:
        return int.from_bytes(data[24:27], "little") + 1, int.from_bytes(data[27:30], "little") + 1
    return None


def _check_texels(where: Path, name: str, w: int, h: int, min_texels: int, max_texels: int) -> None:
    if w * h < min_texels or w * h > max_texels:
        raise SceneFormatError(
            f"{where}: SOG image {name!r} is {w} x {h} ({w * h:,} texels) where {min_texels:,}..{max_texels:,} "
            "are expected for its Gaussians"
        )


def _texels(count: int) -> tuple[int, int]:
    """Bounds on a per-Gaussian image's texel count (splat-transform pads to multiples of 4)."""
    return count, 2 * count + 65_536


def _means(source, section: dict, count: int) -> np.ndarray:
    where = source.where
    lo_name, hi_name = _files(where, section, "means", 2)
    lo_t, hi_t = _texels(count)
    lo = _image(source, lo_name, lo_t, hi_t)[0][:count, :3].astype(np.uint32)
    hi = _image(source, hi_name, lo_t, hi_t)[0][:count, :3].astype(np.uint32)
    mins = _numbers(where, section, "mins", "means", 3)
    maxs = _numbers(where, section, "maxs", "means", 3)
    span = np.where(maxs - mins == 0, 1.0, maxs - mins)  # as PlayCanvas decodes a flat axis
    v = mins + span * ((lo | (hi << 8)).astype(np.float64) / 65535.0)
    with np.errstate(over="ignore", invalid="ignore"):
        return (np.sign(v) * np.expm1(np.abs(v))).astype(np.float32)


def _quats(source, section: dict, count: int) -> np.ndarray:
    name = _files(source.where, section, "quats", 1)[0]
    q = _image(source, name, *_texels(count))[0][:count]
    abc = (q[:, :3].astype(np.float64) / 255.0 * 2.0 - 1.0) / np.sqrt(2.0)
    tag = q[:, 3].astype(np.int64)
    valid = (tag >= 252) & (tag <= 255)
    largest = np.where(valid, tag - 252, 0)
    out = np.zeros((count, 4), np.float64)  # w x y z
    for comp, slots in enumerate(QUAT_SLOTS):
        rows = largest == comp
        out[np.ix_(rows, slots)] = abc[rows]
    out[np.arange(count), largest] = np.sqrt(np.maximum(0.0, 1.0 - (abc * abc).sum(axis=1)))
    out[~valid] = (1.0, 0.0, 0.0, 0.0)
    return stored.normalize_quats(out)


def _codebook(where: Path, section: dict, name: str) -> np.ndarray:
    book = _numbers(where, section, "codebook", name)
    if book.ndim != 1 or len(book) != 256:
        raise SceneFormatError(f"{where}: SOG meta.json '{name}.codebook' must hold 256 numbers")
    return book


def _palette_image(source, section: dict, count: int, coeffs: int | None):
    """Labels per Gaussian and the centroid texels (H, W, 4) of the SH palette."""
    where = source.where
    centroids_name, labels_name = _files(where, section, "shN", 2)
    cen, cw, ch = _image(source, centroids_name, 1, PALETTE_MAX_TEXELS)
    lab = _image(source, labels_name, *_texels(count))[0][:count]
    labels = lab[:, 0].astype(np.int64) | (lab[:, 1].astype(np.int64) << 8)
    if coeffs is not None and cw != 64 * coeffs:
        raise SceneFormatError(f"{where}: SOG centroids image is {cw} wide where {coeffs} SH coefficients need {64 * coeffs}")
    return labels, cen.reshape(ch, cw, 4)


def _apply_palette(labels: np.ndarray, centroids: np.ndarray, coeffs: int, palette_count: int, lookup) -> np.ndarray:
    """(N, coeffs, 3) SH rest: each Gaussian's palette entry, zeros for a label past the palette."""
    ch, cw = centroids.shape[:2]
    entries = np.arange(palette_count)
    cy = entries // 64
    cx = (entries % 64)[:, None] * coeffs + np.arange(coeffs)[None, :]
    inside = (cy[:, None] < ch) & (cx < cw)
    texel = centroids[np.minimum(cy, ch - 1)[:, None], np.minimum(cx, cw - 1), :3]  # (P, coeffs, 3)
    palette = np.where(inside[..., None], lookup(texel), 0.0).astype(np.float32)
    rest = np.zeros((len(labels), coeffs, 3), np.float32)
    ok = labels < palette_count
    rest[ok] = palette[labels[ok]]
    return rest


def _decode_v2(source, meta: dict, limits: ReadLimits) -> tuple[GaussianCloud, list[str]]:
    where = source.where
    count = _count(where, meta.get("count"), limits)
    means = _means(source, _section(where, meta, "means"), count)
    quats = _quats(source, _section(where, meta, "quats"), count)
    scales_sec = _section(where, meta, "scales")
    sl = _image(source, _files(where, scales_sec, "scales", 1)[0], *_texels(count))[0][:count, :3]
    log_s = _codebook(where, scales_sec, "scales")[sl]
    sh0_sec = _section(where, meta, "sh0")
    c0 = _image(source, _files(where, sh0_sec, "sh0", 1)[0], *_texels(count))[0][:count]
    dc = _codebook(where, sh0_sec, "sh0")[c0[:, :3]].astype(np.float32)
    opacities = c0[:, 3].astype(np.float32) / np.float32(255.0)
    rest = None
    sh_n = meta.get("shN")
    if isinstance(sh_n, dict) and sh_n.get("bands") in SH_COEFFS:
        coeffs = SH_COEFFS[sh_n["bands"]]
        palette_count = sh_n.get("count")
        if not isinstance(palette_count, int) or isinstance(palette_count, bool) or not 0 < palette_count <= 65536:
            raise SceneFormatError(f"{where}: SOG meta.json 'shN.count' must be 1..65536, not {palette_count!r}")
        book = _codebook(where, sh_n, "shN")
        labels, centroids = _palette_image(source, sh_n, count, coeffs)
        rest = _apply_palette(labels, centroids, coeffs, palette_count, lambda t: book[t])
    notes = []
    model = meta.get("model")
    if model not in (None, "default"):
        notes.append(f"the SOG says its splat model is {str(model)[:40]!r}; pvfx renders it as plain 3DGS")
    return _cloud(means, quats, log_s, opacities, dc, rest), notes


def _decode_v1(source, meta: dict, limits: ReadLimits) -> tuple[GaussianCloud, list[str]]:
    where = source.where
    means_sec = _section(where, meta, "means")
    shape = means_sec.get("shape")
    if not isinstance(shape, list) or not shape:
        raise SceneFormatError(f"{where}: SOG v1 meta.json has no 'means.shape' (and no 'version')")
    count = _count(where, shape[0], limits)
    means = _means(source, means_sec, count)
    quats = _quats(source, _section(where, meta, "quats"), count)
    scales_sec = _section(where, meta, "scales")
    sl = _image(source, _files(where, scales_sec, "scales", 1)[0], *_texels(count))[0][:count, :3]
    s_min = _numbers(where, scales_sec, "mins", "scales", 3)
    s_max = _numbers(where, scales_sec, "maxs", "scales", 3)
    log_s = s_min + (s_max - s_min) * (sl.astype(np.float64) / 255.0)
    sh0_sec = _section(where, meta, "sh0")
    c0 = _image(source, _files(where, sh0_sec, "sh0", 1)[0], *_texels(count))[0][:count].astype(np.float64) / 255.0
    c_min = _numbers(where, sh0_sec, "mins", "sh0", 4)
    c_max = _numbers(where, sh0_sec, "maxs", "sh0", 4)
    lerped = c_min + (c_max - c_min) * c0
    dc = lerped[:, :3].astype(np.float32)
    with np.errstate(all="ignore"):
        opacities = stored.sigmoid(lerped[:, 3].astype(np.float32))
    rest = None
    sh_n = meta.get("shN")
    if isinstance(sh_n, dict):
        lo = float(_numbers(where, sh_n, "mins", "shN"))
        hi = float(_numbers(where, sh_n, "maxs", "shN"))
        labels, centroids = _palette_image(source, sh_n, count, None)
        bands = V1_BANDS_BY_WIDTH.get(centroids.shape[1])
        if bands is None:
            raise SceneFormatError(
                f"{where}: SOG v1 centroids image is {centroids.shape[1]} wide; expected 192, 512 or 960"
            )
        coeffs = SH_COEFFS[bands]
        palette_count = (centroids.shape[1] // coeffs) * centroids.shape[0]
        rest = _apply_palette(labels, centroids, coeffs, palette_count, lambda t: lo + (hi - lo) * (t / 255.0))
    return _cloud(means, quats, log_s, opacities, dc, rest), []


def _cloud(means, quats, log_s, opacities, dc, rest) -> GaussianCloud:
    n = len(means)
    sh = np.empty((n, 1 + (0 if rest is None else rest.shape[1]), 3), np.float32)
    sh[:, 0] = dc
    if rest is not None:
        sh[:, 1:] = rest
    with np.errstate(all="ignore"):
        scales = stored.exp_scales(np.asarray(log_s, dtype=np.float64))
    return GaussianCloud(means=means, quats=quats, scales=scales, opacities=opacities, sh=sh)

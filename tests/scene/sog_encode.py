"""A SOG v1 / v2 encoder for tests, written from the layout in pvfx_mcp/scene/formats/sog.py.

pvfx reads SOG but does not write it; tests need SOG v1 files (splat-transform
writes only v2 now) and small valid files to mutate. splat-transform reading
what this writes is the check that the layout is the real one.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np
from PIL import Image

from pvfx_mcp.scene import stored
from pvfx_mcp.scene.model import GaussianCloud

SQRT2 = math.sqrt(2.0)
SLOTS = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))


def webp(texels: np.ndarray, width: int, height: int) -> bytes:
    img = np.zeros((height * width, 4), np.uint8)
    img[:, 3] = 255
    img[: len(texels), : texels.shape[1]] = texels
    buf = io.BytesIO()
    Image.fromarray(img.reshape(height, width, 4), "RGBA").save(buf, "WEBP", lossless=True, exact=True, quality=0)
    return buf.getvalue()


def _dims(n: int) -> tuple[int, int]:
    w = int(math.ceil(math.sqrt(n) / 4)) * 4
    return w, int(math.ceil(n / w / 4)) * 4


def _codebook(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    book = np.quantile(values.ravel(), np.linspace(0, 1, 256))
    idx = np.clip(np.searchsorted(book, values), 0, 255)
    lower = np.clip(idx - 1, 0, 255)
    idx = np.where(np.abs(book[lower] - values) < np.abs(book[idx] - values), lower, idx)
    return book, idx.astype(np.uint8)


def _quat_texels(quats: np.ndarray) -> np.ndarray:
    q = stored.normalize_quats(quats).astype(np.float64)
    largest = np.argmax(np.abs(q), axis=1)
    q = np.where(q[np.arange(len(q)), largest][:, None] < 0, -q, q)
    out = np.empty((len(q), 4), np.uint8)
    for comp, slots in enumerate(SLOTS):
        rows = largest == comp
        out[rows, :3] = np.clip(np.round((q[rows][:, slots] * SQRT2 + 1) / 2 * 255), 0, 255)
    out[:, 3] = 252 + largest
    return out


def _mean_texels(means: np.ndarray):
    v = np.sign(means) * np.log1p(np.abs(means.astype(np.float64)))
    mins, maxs = v.min(axis=0), v.max(axis=0)
    q = np.round((v - mins) / np.where(maxs > mins, maxs - mins, 1) * 65535).astype(np.uint32)
    return (q & 255).astype(np.uint8), (q >> 8).astype(np.uint8), mins, maxs


def _palette(cloud: GaussianCloud):
    """v1 shN: unique 8-bit-quantised SH rows as the palette (tests use small clouds)."""
    rest = cloud.sh[:, 1:, :].astype(np.float64)  # (N, coeffs, 3)
    lo, hi = float(rest.min()), float(rest.max())
    q = np.round((rest - lo) / max(hi - lo, 1e-12) * 255).astype(np.uint8)
    rows, labels = np.unique(q.reshape(len(q), -1), axis=0, return_inverse=True)
    assert len(rows) <= 65536
    coeffs = rest.shape[1]
    height = int(math.ceil(len(rows) / 64))
    cen = np.zeros((height, 64 * coeffs, 4), np.uint8)
    cen[..., 3] = 255
    for p, row in enumerate(rows.reshape(len(rows), coeffs, 3)):
        cen[p // 64, (p % 64) * coeffs:(p % 64 + 1) * coeffs, :3] = row
    lab = np.zeros((len(q), 3), np.uint8)
    lab[:, 0] = labels.ravel() & 255
    lab[:, 1] = labels.ravel() >> 8
    return cen, lab, lo, hi


def _palette_v2(cloud: GaussianCloud, files: dict, w: int, h: int) -> dict:
    """v2 shN: a 256-entry codebook and a palette of (at most 65,536) codebook-index rows.

    Small clouds get their exact unique rows. Larger ones (benchmarks) get a palette of full size and
    layout whose entries are the first 65,536 Gaussians' rows, assigned in turn: the decoding work is
    that of a fitted palette, the colours are not (splat-transform fits one with k-means on a GPU).
    """
    rest = cloud.sh[:, 1:, :].astype(np.float64)
    coeffs = rest.shape[1]
    book, idx = _codebook(rest)
    flat = idx.reshape(len(idx), -1)
    rows, labels = np.unique(flat, axis=0, return_inverse=True) if len(flat) <= 200_000 else (None, None)
    if rows is None or len(rows) > 65536:
        rows, labels = flat[:65536], np.arange(len(flat)) % min(65536, len(flat))
    height = int(math.ceil(len(rows) / 64))
    cen = np.zeros((height, 64 * coeffs, 4), np.uint8)
    cen[..., 3] = 255
    entries = np.arange(len(rows))
    for j in range(coeffs):
        cen[entries // 64, (entries % 64) * coeffs + j, :3] = rows.reshape(len(rows), coeffs, 3)[:, j]
    labels = labels.ravel()
    lab = np.stack([labels & 255, labels >> 8], axis=1).astype(np.uint8)
    files["shN_centroids.webp"] = webp(cen.reshape(-1, 4), cen.shape[1], cen.shape[0])
    files["shN_labels.webp"] = webp(lab, w, h)
    return {"count": len(rows), "bands": {3: 1, 8: 2, 15: 3}[coeffs], "codebook": book.tolist(),
            "files": ["shN_centroids.webp", "shN_labels.webp"]}


def encode(cloud: GaussianCloud, version: int = 2) -> dict[str, bytes]:
    """{file name: bytes} of a SOG (meta.json and its WebP images)."""
    n = cloud.n
    w, h = _dims(n)
    lo, hi, mins, maxs = _mean_texels(cloud.means)
    files = {"means_l.webp": webp(lo, w, h), "means_u.webp": webp(hi, w, h), "quats.webp": webp(_quat_texels(cloud.quats), w, h)}
    log_s = stored.log_scales(cloud.scales).astype(np.float64)
    alpha = np.round(cloud.opacities.astype(np.float64) * 255).astype(np.uint8)
    meta: dict = {"means": {"mins": mins.tolist(), "maxs": maxs.tolist(), "files": ["means_l.webp", "means_u.webp"]},
                  "quats": {"files": ["quats.webp"]}}
    if version == 2:
        s_book, s_idx = _codebook(log_s)
        c_book, c_idx = _codebook(cloud.sh[:, 0, :].astype(np.float64))
        files["scales.webp"] = webp(s_idx, w, h)
        files["sh0.webp"] = webp(np.concatenate([c_idx, alpha[:, None]], axis=1), w, h)
        meta.update(version=2, count=n, scales={"codebook": s_book.tolist(), "files": ["scales.webp"]},
                    sh0={"codebook": c_book.tolist(), "files": ["sh0.webp"]})
        if cloud.sh_degree:
            meta["shN"] = _palette_v2(cloud, files, w, h)
    else:
        meta["means"]["shape"] = [n, 3]
        s_min, s_max = log_s.min(axis=0), log_s.max(axis=0)
        s_idx = np.round((log_s - s_min) / np.maximum(s_max - s_min, 1e-12) * 255).astype(np.uint8)
        logit = stored.logit(cloud.opacities).astype(np.float64)
        c = np.concatenate([cloud.sh[:, 0, :].astype(np.float64), logit[:, None]], axis=1)
        c_min, c_max = c.min(axis=0), c.max(axis=0)
        c_idx = np.round((c - c_min) / np.maximum(c_max - c_min, 1e-12) * 255).astype(np.uint8)
        files["scales.webp"] = webp(s_idx, w, h)
        files["sh0.webp"] = webp(c_idx, w, h)
        meta["scales"] = {"mins": s_min.tolist(), "maxs": s_max.tolist(), "files": ["scales.webp"]}
        meta["sh0"] = {"mins": c_min.tolist(), "maxs": c_max.tolist(), "files": ["sh0.webp"]}
        if cloud.sh_degree:
            cen, lab, lo_sh, hi_sh = _palette(cloud)
            files["shN_centroids.webp"] = webp(cen.reshape(-1, 4), cen.shape[1], cen.shape[0])
            files["shN_labels.webp"] = webp(lab, w, h)
            meta["shN"] = {"mins": lo_sh, "maxs": hi_sh, "files": ["shN_centroids.webp", "shN_labels.webp"]}
    files["meta.json"] = json.dumps(meta).encode()
    return files


def write_bundle(files: dict[str, bytes], path: Path) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        for name, data in files.items():
            z.writestr(name, data)
    return path


def write_folder(files: dict[str, bytes], folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return folder / "meta.json"

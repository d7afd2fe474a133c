"""Selection algebra: boolean masks (N,) over the Gaussians of a canonical cloud.

Every selector returns a fresh ``bool`` array of the cloud's length. An empty
result is returned as is (the caller warns); bad arguments (NaN, wrong shape,
ids out of range, unknown labels) raise ``InvalidArgument`` with a message that
says what is allowed. Persist masks with ``mask_to_indices``/``mask_to_packed``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene.model import GaussianCloud


# --- conversion ---------------------------------------------------------------------------

def as_mask(mask, n: int, what: str = "selection") -> np.ndarray:
    """Check that ``mask`` is a boolean (n,) array (indices are not accepted here)."""
    arr = np.asarray(mask)
    if arr.dtype != bool or arr.shape != (n,):
        raise InvalidArgument(
            f"{what} must be a boolean mask of {n} Gaussians, got dtype {arr.dtype} shape {arr.shape}"
        )
    return arr


def mask_to_indices(mask: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.asarray(mask, dtype=bool)).astype(np.int64)


def indices_to_mask(indices, n: int) -> np.ndarray:
    return select_ids(n, indices)


def mask_to_packed(mask: np.ndarray) -> bytes:
    """Compact bytes (1 bit per Gaussian, little bit order); ``n`` must be stored beside it."""
    return np.packbits(np.asarray(mask, dtype=bool), bitorder="little").tobytes()


def packed_to_mask(data: bytes, n: int) -> np.ndarray:
    bits = np.frombuffer(data, dtype=np.uint8)
    if bits.size != (n + 7) // 8:
        raise InvalidArgument(f"packed selection holds {bits.size} bytes, expected {(n + 7) // 8} for {n} Gaussians")
    return np.unpackbits(bits, count=n, bitorder="little").astype(bool)


# --- selectors ------------------------------------------------------------------------------

def _finite_vector(value, size: int, name: str, allow_none: bool = False) -> np.ndarray:
    """A float vector of ``size``; None entries (when allowed) become NaN meaning 'open'."""
    try:
        seq = list(value) if not np.isscalar(value) else None
    except TypeError:
        seq = None
    if seq is None or len(seq) != size:
        raise InvalidArgument(f"{name} must be {size} numbers, got {value!r}")
    out = np.empty(size, dtype=np.float64)
    for i, v in enumerate(seq):
        if v is None and allow_none:
            out[i] = np.nan
            continue
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise InvalidArgument(f"{name}[{i}] must be a number, got {v!r}") from None
        if not np.isfinite(f):
            raise InvalidArgument(f"{name}[{i}] must be finite, got {v!r}" + ("; use None for an open side" if allow_none else ""))
        out[i] = f
    return out


def select_all(cloud: GaussianCloud) -> np.ndarray:
    return np.ones(cloud.n, dtype=bool)


def select_none(cloud: GaussianCloud) -> np.ndarray:
    return np.zeros(cloud.n, dtype=bool)


def select_box(cloud: GaussianCloud, bmin: Sequence[float | None] = (None,) * 3,
               bmax: Sequence[float | None] = (None,) * 3) -> np.ndarray:
    """Gaussians whose centre lies in [bmin, bmax] (inclusive); None leaves a side open."""
    lo = _finite_vector(bmin, 3, "box min", allow_none=True)
    hi = _finite_vector(bmax, 3, "box max", allow_none=True)
    both = ~np.isnan(lo) & ~np.isnan(hi)
    if np.any(lo[both] > hi[both]):
        axes = ",".join("xyz"[i] for i in np.flatnonzero(both & (lo > hi)))
        raise InvalidArgument(f"box min is above box max on axis {axes}: min={bmin}, max={bmax}")
    m = np.ones(cloud.n, dtype=bool)
    for axis in range(3):
        if not np.isnan(lo[axis]):
            m &= cloud.means[:, axis] >= lo[axis]
        if not np.isnan(hi[axis]):
            m &= cloud.means[:, axis] <= hi[axis]
    return m


def select_sphere(cloud: GaussianCloud, center: Sequence[float], radius: float) -> np.ndarray:
    c = _finite_vector(center, 3, "sphere centre")
    r = _finite_vector([radius], 1, "sphere radius")[0]
    if r < 0:
        raise InvalidArgument(f"sphere radius must be >= 0, got {radius}")
    d2 = np.sum((cloud.means.astype(np.float64) - c) ** 2, axis=1)
    return d2 <= r * r


def select_ids(n_or_cloud, ids: Iterable[int]) -> np.ndarray:
    """Mask from Gaussian ids (0-based); every id must be in range."""
    n = n_or_cloud.n if isinstance(n_or_cloud, GaussianCloud) else int(n_or_cloud)
    arr = np.asarray(list(ids) if not isinstance(ids, np.ndarray) else ids)
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if np.issubdtype(arr.dtype, np.floating) and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise InvalidArgument("Gaussian ids must be integers")
    arr = arr.astype(np.int64).ravel()
    bad = (arr < 0) | (arr >= n)
    if bad.any():
        raise InvalidArgument(
            f"{int(bad.sum())} Gaussian id(s) out of range 0..{n - 1}, e.g. {int(arr[bad][0])}"
        )
    m = np.zeros(n, dtype=bool)
    m[arr] = True
    return m


def select_label(labels: np.ndarray | None, label_names: Mapping[int, str] | None, label) -> np.ndarray:
    """Gaussians carrying ``label`` (a name, case-insensitive, or an integer id)."""
    names = dict(label_names or {})
    if labels is None:
        raise InvalidArgument("this scene has no per-Gaussian labels; select by box, sphere, candidate or pick instead")
    labels = np.asarray(labels)
    present = sorted(int(v) for v in np.unique(labels))
    available = ", ".join(f"{names.get(v, str(v))} ({v})" for v in present)
    if isinstance(label, (int, np.integer)) and not isinstance(label, bool):
        lid = int(label)
        if lid not in present and lid not in names:
            raise InvalidArgument(f"unknown label {label!r}; available: {available}")
        return labels == lid
    key = str(label).strip().lower()
    by_name = {v.lower(): k for k, v in names.items()}
    if key in by_name:
        return labels == by_name[key]
    if key.lstrip("-").isdigit() and int(key) in present:
        return labels == int(key)
    raise InvalidArgument(f"unknown label {label!r}; available: {available}")


# --- algebra ---------------------------------------------------------------------------------

def union(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = _pair(a, b)
    return a | b


def intersect(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = _pair(a, b)
    return a & b


def subtract(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = _pair(a, b)
    return a & ~b


def invert(a: np.ndarray) -> np.ndarray:
    return ~np.asarray(a, dtype=bool)


COMBINE_OPS = {"replace": lambda old, new: new, "union": union, "add": union,
               "intersect": intersect, "subtract": subtract, "remove": subtract}


def combine(previous: np.ndarray | None, new: np.ndarray, op: str = "replace") -> np.ndarray:
    """Apply ``op`` (replace, union/add, intersect, subtract/remove) of ``new`` to ``previous``."""
    if op not in COMBINE_OPS:
        raise InvalidArgument(f"unknown selection operation {op!r}; use one of {', '.join(COMBINE_OPS)}")
    if previous is None or op == "replace":
        return np.asarray(new, dtype=bool).copy()
    return COMBINE_OPS[op](previous, new)


def _pair(a, b) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    if a.shape != b.shape or a.ndim != 1:
        raise InvalidArgument(f"selections cover different scenes: {a.shape[0] if a.ndim else '?'} vs {b.shape[0] if b.ndim else '?'} Gaussians")
    return a, b


# --- summary -----------------------------------------------------------------------------------

@dataclass
class MaskSummary:
    count: int
    total: int
    fraction: float
    bbox_min: list[float] | None
    bbox_max: list[float] | None
    center: list[float] | None

    @property
    def empty(self) -> bool:
        return self.count == 0

    def as_dict(self) -> dict:
        return {"count": self.count, "total": self.total, "fraction": self.fraction,
                "bbox_min": self.bbox_min, "bbox_max": self.bbox_max, "center": self.center}


def summarize(cloud: GaussianCloud, mask: np.ndarray) -> MaskSummary:
    """Count, bbox, centre (mean of centres) and fraction of the scene; None fields when empty."""
    mask = as_mask(mask, cloud.n)
    count = int(mask.sum())
    if count == 0:
        return MaskSummary(0, cloud.n, 0.0, None, None, None)
    pts = cloud.means[mask].astype(np.float64)
    return MaskSummary(
        count=count, total=cloud.n, fraction=count / max(cloud.n, 1),
        bbox_min=[round(float(v), 6) for v in pts.min(axis=0)],
        bbox_max=[round(float(v), 6) for v in pts.max(axis=0)],
        center=[round(float(v), 6) for v in pts.mean(axis=0)],
    )


def iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = _pair(a, b)
    u = int((a | b).sum())
    return float((a & b).sum()) / u if u else 1.0

"""Level of detail: which Gaussians a large scene streams with.

A room capture has millions of Gaussians; a chat iframe renders a few hundred
thousand at an interactive rate and the stream should stay a few MB. Above
the budget the player keeps the Gaussians that cover the most of the image:
importance = opacity x (scale volume)^(2/3), the expected projected area.
Tiny, faint splats (most of a trained capture's count) go first; big, opaque
ones (walls, floors, the object's shell) stay, so the view keeps its shape.
The dynamic set (what moves) is kept in proportion, never below its share.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvfx_mcp.scene import GaussianCloud

DEFAULT_MAX_GAUSSIANS = 300_000


@dataclass(frozen=True)
class Detail:
    static_index: np.ndarray  # indices (into the scene) of the static Gaussians streamed
    dynamic_index: np.ndarray  # indices (into the dynamic set) of the moving Gaussians streamed
    static_total: int
    dynamic_total: int

    @property
    def full(self) -> bool:
        return len(self.static_index) == self.static_total and len(self.dynamic_index) == self.dynamic_total

    def to_dict(self) -> dict:
        kept = len(self.static_index) + len(self.dynamic_index)
        total = self.static_total + self.dynamic_total
        return {"full_detail": self.full, "kept": kept, "total": total,
                "static_kept": int(len(self.static_index)), "static_total": self.static_total,
                "dynamic_kept": int(len(self.dynamic_index)), "dynamic_total": self.dynamic_total,
                "fraction": round(kept / total, 4) if total else 1.0}


def importance(cloud: GaussianCloud) -> np.ndarray:
    volume = np.prod(np.asarray(cloud.scales, np.float64), axis=1)
    return np.asarray(cloud.opacities, np.float64) * np.cbrt(volume) ** 2


def _top(cloud: GaussianCloud, index: np.ndarray, keep: int) -> np.ndarray:
    if keep >= len(index):
        return index
    score = importance(cloud.subset(index))
    best = np.argpartition(-score, keep - 1)[:keep]
    return np.sort(index[best])


def choose_detail(cloud: GaussianCloud, dynamic_mask: np.ndarray, max_gaussians: int = DEFAULT_MAX_GAUSSIANS) -> Detail:
    """Static and dynamic indices to stream so that at most ``max_gaussians`` are sent per frame."""
    dynamic = np.flatnonzero(dynamic_mask)
    static = np.flatnonzero(~np.asarray(dynamic_mask, bool))
    total = len(static) + len(dynamic)
    if total <= max_gaussians:
        return Detail(static, np.arange(len(dynamic)), len(static), len(dynamic))
    share = max_gaussians / total
    keep_dynamic = max(1, int(round(len(dynamic) * share))) if len(dynamic) else 0
    keep_static = max_gaussians - keep_dynamic
    kept_dynamic = _top(cloud, dynamic, keep_dynamic)
    positions = np.searchsorted(dynamic, kept_dynamic)  # positions inside the dynamic set
    return Detail(_top(cloud, static, keep_static), positions, len(static), len(dynamic))

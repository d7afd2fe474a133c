"""A fixed subsample of a cloud with the per-Gaussian quantities the orientation cues read.

Every statistic downstream is computed the same way along each of the three
file axes and at both ends of each, so a capture turned by any of the 24
axis-aligned rotations gives the turned answer (the subsample is drawn by
index, so it is the same set of Gaussians in every turned copy).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvfx_mcp.scene.model import SH_C0, GaussianCloud

MAX_SAMPLES = 60_000
FLAT_RATIO = 0.3  # thinnest / middle scale below this = a flat Gaussian (a bit of surface)
ALIGNED_COS = 0.9  # a thin axis within ~25 degrees of a coordinate axis
ROBUST_Q = 0.5  # percentiles that bound the scene (floaters beyond do not count)
LUMA = np.array([0.299, 0.587, 0.114])


def thin_axes(quats: np.ndarray, scales: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit direction of each Gaussian's smallest axis, and thinnest/middle scale ratio."""
    q = quats.astype(np.float64)
    norm = np.linalg.norm(q, axis=1)
    q /= np.where(norm > 0, norm, 1.0)[:, None]
    w, x, y, z = q.T
    order = np.argsort(scales, axis=1)
    k = order[:, 0]
    # Column k of the rotation matrix (the local axis k in world coordinates), for k = 0, 1, 2.
    columns = (
        (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)),
        (2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)),
        (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)),
    )
    thin = np.empty((len(w), 3))
    for j in range(3):
        pick = k == j
        for i in range(3):
            thin[pick, i] = columns[j][i][pick]
    idx = np.arange(len(w))
    ratio = scales[idx, k] / np.maximum(scales[idx, order[:, 1]], 1e-30)
    return thin, ratio


@dataclass(frozen=True)
class OrientationSample:
    means: np.ndarray  # (M, 3) float64, file frame
    weight: np.ndarray  # (M,) opacity
    thin: np.ndarray  # (M, 3) unit thin axis
    flat: np.ndarray  # (M,) bool
    luminance: np.ndarray  # (M,) base colour luminance in [0, 1]
    lo: np.ndarray  # (3,) robust lower bound
    hi: np.ndarray  # (3,) robust upper bound
    n_total: int  # Gaussians in the whole cloud

    @property
    def extent(self) -> np.ndarray:
        return np.maximum(self.hi - self.lo, 1e-12)

    @property
    def size(self) -> float:
        return float(self.extent.max())

    def height(self, axis: int) -> np.ndarray:
        """0 at the robust '-' end of ``axis``, 1 at the '+' end."""
        return (self.means[:, axis] - self.lo[axis]) / self.extent[axis]

    def horizontal_flat(self, axis: int) -> np.ndarray:
        """Flat Gaussians lying across ``axis`` (their thin axis along it)."""
        return self.flat & (np.abs(self.thin[:, axis]) > ALIGNED_COS)


def sample_cloud(cloud: GaussianCloud, max_samples: int = MAX_SAMPLES, seed: int = 0) -> OrientationSample:
    n = cloud.n
    if n <= max_samples:
        idx = np.arange(n)
    else:
        idx = np.sort(np.random.default_rng(seed).choice(n, max_samples, replace=False))
    means = cloud.means[idx].astype(np.float64)
    finite = np.all(np.isfinite(means), axis=1)
    idx, means = idx[finite], means[finite]
    thin, ratio = thin_axes(cloud.quats[idx], cloud.scales[idx].astype(np.float64))
    rgb = np.clip(SH_C0 * cloud.sh[idx, 0, :].astype(np.float64) + 0.5, 0.0, 1.0)
    if len(means):
        lo, hi = np.percentile(means, [ROBUST_Q, 100 - ROBUST_Q], axis=0)
    else:
        lo = hi = np.zeros(3)
    return OrientationSample(
        means=means,
        weight=np.nan_to_num(cloud.opacities[idx].astype(np.float64), nan=0.0),
        thin=thin,
        flat=ratio < FLAT_RATIO,
        luminance=rgb @ LUMA,
        lo=lo,
        hi=hi,
        n_total=n,
    )

"""In-memory 3DGS data: the contract every other module speaks.

A ``GaussianCloud`` holds *activated* parameters (linear scales, opacity in
[0, 1], unit quaternions) and *raw* SH coefficients, as numpy arrays. It says
nothing about which frame it is in; a ``Scene`` pairs the canonical-frame cloud
with the ``CanonicalFrame`` that maps it back to the file's own coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

SH_C0 = 0.28209479177387814


def sh_degree_for(k: int) -> int:
    """SH degree for K coefficients per channel (1, 4, 9, 16 -> 0..3)."""
    for d in range(4):
        if (d + 1) ** 2 == k:
            return d
    raise ValueError(f"{k} SH coefficients per channel is not a degree 0-3 layout")


@dataclass
class GaussianCloud:
    means: np.ndarray  # (N, 3) float32
    quats: np.ndarray  # (N, 4) float32, (w, x, y, z), unit length
    scales: np.ndarray  # (N, 3) float32, linear (exp of the stored log-scale)
    opacities: np.ndarray  # (N,) float32 in [0, 1] (sigmoid of the stored logit)
    sh: np.ndarray  # (N, K, 3) float32 raw SH, K = (degree+1)**2, sh[:, 0] = f_dc
    # Other per-Gaussian PLY properties kept verbatim (e.g. "label", normals).
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.means.shape[0])

    @property
    def sh_degree(self) -> int:
        return sh_degree_for(int(self.sh.shape[1]))

    def base_rgb(self) -> np.ndarray:
        """View-independent colour (degree-0 band), (N, 3) float32 in [0, 1]."""
        return np.clip(SH_C0 * self.sh[:, 0, :] + 0.5, 0.0, 1.0).astype(np.float32)

    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        return column_bounds(self.means)

    def subset(self, index: np.ndarray) -> "GaussianCloud":
        """Gaussians picked by a boolean mask or an integer index array."""
        return GaussianCloud(
            means=self.means[index],
            quats=self.quats[index],
            scales=self.scales[index],
            opacities=self.opacities[index],
            sh=self.sh[index],
            extra={k: v[index] for k, v in self.extra.items()},
        )

    def copy(self) -> "GaussianCloud":
        return replace(
            self,
            means=self.means.copy(),
            quats=self.quats.copy(),
            scales=self.scales.copy(),
            opacities=self.opacities.copy(),
            sh=self.sh.copy(),
            extra={k: v.copy() for k, v in self.extra.items()},
        )


def column_bounds(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) of each column of an (N, C) array. numpy reduces a narrow C-ordered array along axis 0
    slowly (3M x 3 float32: 175 ms for both); torch's aminmax takes 15 ms. Same values, numpy out."""
    a = np.asarray(a)
    if len(a) < 65_536 or a.ndim != 2 or a.dtype not in (np.float32, np.float64) or not a.flags.c_contiguous:
        return a.min(axis=0), a.max(axis=0)
    import warnings

    import torch  # here: the scene model is imported where torch is not needed (field workers)

    with warnings.catch_warnings():  # a read-only array: aminmax only reads it
        warnings.simplefilter("ignore", UserWarning)
        t = torch.from_numpy(a)
    lo, hi = torch.aminmax(t, dim=0)
    return lo.numpy(), hi.numpy()


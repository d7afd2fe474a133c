"""Merging Gaussians by moment matching: the geometry behind the merging level of detail (``view.lod``).

Gaussians no larger than a cell that share one are grouped; a group becomes one Gaussian with the members'
opacity-weighted mean, covariance (their own plus their spread), SH, base colour and band gain, and the
union opacity 1 - prod(1 - o).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .layer import _rest_factors


@dataclass
class Groups:
    """Members of merged groups: ``member`` rows, their group ``inv``; ``keep`` rows stay as they are."""

    member: torch.Tensor  # (Mm,) int64
    inv: torch.Tensor  # (Mm,) int64 group of each member
    n_groups: int
    keep: torch.Tensor  # (Mk,) int64

    @property
    def drawn(self) -> int:
        return self.n_groups + int(self.keep.numel())


def group(means: np.ndarray, scales: np.ndarray, cell: float) -> Groups:
    """Gaussians no larger than ``cell`` grouped by the cell of their centre (groups of one are kept)."""
    m = torch.from_numpy(np.ascontiguousarray(means, np.float32))
    if m.shape[0] == 0:
        e = torch.zeros(0, dtype=torch.long)
        return Groups(e, e, 0, e)
    small = torch.from_numpy(np.ascontiguousarray(scales, np.float32)).amax(1) <= cell
    rows = small.nonzero().squeeze(1)
    if rows.numel() == 0:
        return Groups(rows, rows, 0, torch.arange(m.shape[0]))
    v = torch.floor(m.index_select(0, rows) / cell).long()
    v -= v.min(0).values
    span = v.max(0).values + 1
    key = v[:, 0] + span[0] * (v[:, 1] + span[1] * v[:, 2])
    _, inv, counts = torch.unique(key, return_inverse=True, return_counts=True)
    multi = counts.index_select(0, inv) > 1
    member = rows[multi]
    # renumber the groups that have several members
    used = counts > 1
    renumber = torch.cumsum(used, 0) - 1
    inv = renumber.index_select(0, inv[multi])
    keep = torch.cat([(~small).nonzero().squeeze(1), rows[~multi]]).sort().values
    return Groups(member, inv, int(used.sum()), keep)


def _segment_sum(inv: torch.Tensor, values: torch.Tensor, n: int) -> torch.Tensor:
    out = torch.zeros((n,) + tuple(values.shape[1:]), dtype=values.dtype)
    return out.index_add_(0, inv, values)


def merge(g: Groups, means, opac, sh, quats=None, scales=None, covars=None, base_rgb=None, band_gain=None) -> dict:
    """Moment-matched group Gaussians (torch float32): means, covars, opacities, sh, base_rgb, band_gain."""
    rows, inv, n = g.member, g.inv, g.n_groups
    if n == 0:
        k = np.asarray(sh).shape[1] if not isinstance(sh, torch.Tensor) else sh.shape[1]
        out = {"means": torch.zeros(0, 3), "covars": torch.zeros(0, 3, 3), "opacities": torch.zeros(0),
               "sh": torch.zeros(0, k, 3)}
        if base_rgb is not None:
            out["base_rgb"] = torch.zeros(0, 3)
        if band_gain is not None:
            out["band_gain"] = torch.zeros(0)
        return out
    pick = lambda a: torch.as_tensor(np.asarray(a) if not isinstance(a, torch.Tensor) else a).index_select(0, rows)  # noqa: E731
    mu_i = pick(means).float()
    o_i = pick(opac).float().clamp(1e-4, 0.99)
    W = _segment_sum(inv, o_i, n)
    w = (o_i / W.index_select(0, inv))[:, None]
    mu = _segment_sum(inv, mu_i * w, n)
    d = mu_i - mu.index_select(0, inv)
    if covars is not None:
        cov_i = pick(covars).float().reshape(-1, 9)
    else:
        L = _rest_factors(pick(quats).numpy(), pick(scales).numpy())
        cov_i = (L @ L.transpose(1, 2)).reshape(-1, 9)
    spread = (d[:, :, None] * d[:, None, :]).reshape(-1, 9)
    cov = _segment_sum(inv, (cov_i + spread) * w, n).reshape(n, 3, 3)
    out = {"means": mu, "covars": cov,
           "opacities": 1.0 - torch.exp(_segment_sum(inv, torch.log1p(-o_i), n)),
           "sh": _segment_sum(inv, pick(sh).float().reshape(len(rows), -1) * w, n).reshape(n, -1, 3)}
    if base_rgb is not None:
        out["base_rgb"] = _segment_sum(inv, pick(base_rgb).float() * w, n)
    if band_gain is not None:
        out["band_gain"] = _segment_sum(inv, pick(band_gain).float()[:, None] * w, n)[:, 0]
    return out


def merge_appearance(g: Groups, opac, base_rgb=None, band_gain=None) -> dict:
    """Only what a field changes per frame besides the centres: opacity, base colour, band gain (the
    geometry of a rigidly moved group is merged once at rest)."""
    rows, inv, n = g.member, g.inv, g.n_groups
    if n == 0:
        return {}
    o_i = torch.as_tensor(np.asarray(opac)).index_select(0, rows).float().clamp(1e-4, 0.99)
    out = {"opacities": 1.0 - torch.exp(_segment_sum(inv, torch.log1p(-o_i), n))}
    if base_rgb is None and band_gain is None:
        return out
    W = _segment_sum(inv, o_i, n)
    w = (o_i / W.index_select(0, inv))[:, None]
    if base_rgb is not None:
        out["base_rgb"] = _segment_sum(inv, torch.as_tensor(base_rgb).index_select(0, rows).float() * w, n)
    if band_gain is not None:
        out["band_gain"] = _segment_sum(inv, torch.as_tensor(band_gain).index_select(0, rows).float()[:, None] * w,
                                        n)[:, 0]
    return out


def kept_of(g: Groups, arr):
    if arr is None:
        return None
    t = torch.as_tensor(np.asarray(arr) if not isinstance(arr, torch.Tensor) else arr)
    return t.index_select(0, g.keep)


def concat(a, b):
    if a is None and b is None:
        return None
    return torch.cat([torch.as_tensor(a), torch.as_tensor(b)])

"""Where a screen-space Gaussian is visible: its pixel box and the exact x extent of its ellipse in a row band.

A splat is visible where q = a dx^2 + 2 b dx dy + c dy^2 <= q_max (alpha >= 1/255),
(a, b, c) the conic and (dx, dy) the offset of a pixel centre from its mean. Both
compositors and the tile binning use these, so "which pixels a splat reaches" is
one definition.
"""

from __future__ import annotations

import torch

# The spans are widened by this much (pixels): a pixel the span misses by rounding would
# silently lose a contribution, one it keeps in excess gets alpha < 1/255 and adds nothing.
SPAN_SLACK = 1e-3


def pixel_box(means2d, cov2d, q_max, width: int, height: int):
    """Inclusive pixel index ranges (x0, x1, y0, y1) whose centres (i + 0.5) can lie in the ellipse, clamped
    to the image; float tensors, empty where x1 < x0 or y1 < y0."""
    rx = torch.sqrt(q_max * cov2d[:, 0])
    ry = torch.sqrt(q_max * cov2d[:, 2])
    mx, my = means2d[:, 0], means2d[:, 1]
    # Clamping each end only on its own side keeps a box that lies wholly outside the image empty.
    x0 = torch.ceil(mx - rx - 0.5).clamp_min(0)
    x1 = torch.floor(mx + rx - 0.5).clamp_max(width - 1)
    y0 = torch.ceil(my - ry - 0.5).clamp_min(0)
    y1 = torch.floor(my + ry - 0.5).clamp_max(height - 1)
    return x0, x1, y0, y1


def band_x_span(a, b, c, q_max, syy, sxy, sxx, v0, v1):
    """x offsets (lo, hi) from the mean covered by the ellipse within the band dy in [v0, v1].

    The ellipse's left boundary is convex in dy and lowest at its leftmost point, at
    dy = -sqrt(q_max) sxy / sqrt(sxx) (sxx, sxy, syy the covariance): clamping that into
    the band gives the band's leftmost covered x, likewise on the right. Rows outside
    the ellipse's dy extent come back with lo > hi.
    """
    vmax = torch.sqrt(q_max * syy)
    empty = (v0 > vmax) | (v1 < -vmax)
    lo_v = torch.maximum(v0, -vmax)
    hi_v = torch.minimum(v1, vmax)
    v_star = torch.sqrt(q_max / sxx) * sxy  # dy of the rightmost point; the leftmost is at -v_star
    v_left = torch.minimum(torch.maximum(-v_star, lo_v), hi_v)
    v_right = torch.minimum(torch.maximum(v_star, lo_v), hi_v)
    det = (a * c - b * b).clamp_min(0.0)
    d_left = (a * q_max - det * v_left * v_left).clamp_min(0.0)
    d_right = (a * q_max - det * v_right * v_right).clamp_min(0.0)
    lo = (-b * v_left - torch.sqrt(d_left)) / a - SPAN_SLACK
    hi = (-b * v_right + torch.sqrt(d_right)) / a + SPAN_SLACK
    return torch.where(empty, torch.ones_like(lo), lo), torch.where(empty, -torch.ones_like(hi), hi)

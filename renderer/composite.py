"""Front-to-back alpha compositing over depth-sorted tile lists.

Work proceeds in rounds: each round takes the next K entries of every
still-active tile's list (K grows from round to round), in groups of tiles
sized to stay cache-friendly. Inside a chunk, log-alpha for every
(Gaussian, pixel) pair is ONE matrix product: the exponent of a 2D Gaussian
is a quadratic polynomial in the pixel's tile-local coordinates, so
``coef (G,K,6) @ feats (6,256)`` with feats = [u^2, uv, v^2, u, v, 1].
Transmittance is a cumulative product along the chunk; a pixel stops (and the
Gaussian that would take it below 1e-4 is not added, as in Inria's kernel)
and a tile leaves the active set once all its pixels are done or its list is
exhausted.

``PVFX_RENDER_COMPILE=1`` (or render(..., compile=True)) runs the chunk kernel
through torch.compile with fixed, padded shapes; eager is the default and the
fallback when compilation fails.
"""

from __future__ import annotations

import math
import os
import warnings

import torch
import torch.nn.functional as F

from .binning import TILE, Bins

T_EPS = 1e-4
MIN_ALPHA = 1.0 / 255.0
LOG_MAX_ALPHA = math.log(0.99)
PIX = TILE * TILE
# Target number of (Gaussian, pixel) evaluations per kernel call.
_GROUP_EVALS = 1 << 19
# Chunk length per round: short first (most tiles stop early), longer later.
_K_SCHEDULE = (16, 32, 64, 128)


def _pixel_features(device) -> torch.Tensor:
    i = torch.arange(PIX, device=device)
    u = (i % TILE).float() + 0.5 - TILE / 2
    v = (i // TILE).float() + 0.5 - TILE / 2
    return torch.stack([u * u, u * v, v * v, u, v, torch.ones_like(u)])  # (6, PIX)


def composite_chunk(coef, col5, t_in, feats):
    """One chunk: coef (G,K,6), col5 (G,K,5) = rgb, depth, 1; t_in (G,P) (0 = pixel done).

    Returns (sums (G,P,5) of weight * col5, stopped (G,P), wmax (G,P), warg (G,P)).
    The weight sum (last column) gives the new transmittance t_in - sum.
    """
    alpha = torch.matmul(coef, feats)  # (G, K, P) log alpha
    alpha = F.threshold_(alpha.clamp_(max=LOG_MAX_ALPHA).exp_(), MIN_ALPHA, 0.0)
    one_m = 1.0 - alpha
    odds = alpha.div_(one_m)  # alpha / (1 - alpha): w = T_after * odds = alpha * T_before
    t_after = torch.cumprod(one_m, dim=1).mul_(t_in[:, None, :])
    stopped = t_after[:, -1, :] < T_EPS
    # T is non-increasing along the list, so "T_after >= 1e-4" keeps exactly the prefix Inria adds.
    w = F.threshold_(t_after, T_EPS, 0.0).mul_(odds)
    sums = torch.bmm(w.transpose(1, 2), col5)
    wmax, warg = w.max(dim=1)
    return sums, stopped, wmax, warg


_compiled = None
_compile_failed = False


def _kernel(use_compile: bool):
    global _compiled, _compile_failed
    if not use_compile or _compile_failed:
        return composite_chunk
    if _compiled is None:
        try:
            _compiled = torch.compile(composite_chunk, dynamic=False)
        except Exception as exc:  # no compiler / unsupported platform
            warnings.warn(f"torch.compile unavailable, using eager compositing: {exc}")
            _compile_failed = True
            return composite_chunk
    return _compiled


def compile_enabled(flag: bool | None) -> bool:
    if flag is not None:
        return bool(flag)
    return os.environ.get("PVFX_RENDER_COMPILE", "0") == "1"


def composite(bins: Bins, means2d, conic, opacity, colors, depth, width: int, height: int,
              use_compile: bool = False):
    """-> rgb (H,W,3) unblended with background, T_final (H,W), depth_sum (H,W), top (H,W) row or -1."""
    device = means2d.device
    n_tiles = bins.tiles_x * bins.tiles_y
    feats = _pixel_features(device)
    trans = torch.ones(n_tiles, PIX, device=device)
    done = torch.zeros(n_tiles, PIX, dtype=torch.bool, device=device)
    acc = torch.zeros(n_tiles, PIX, 4, device=device)
    best_w = torch.zeros(n_tiles, PIX, device=device)
    best_id = torch.full((n_tiles, PIX), -1, dtype=torch.long, device=device)

    # Pixels beyond the image edge count as done so edge tiles can finish.
    tile_ids = torch.arange(n_tiles, device=device)
    tx_all, ty_all = tile_ids % bins.tiles_x, tile_ids // bins.tiles_x
    pu = torch.arange(PIX, device=device) % TILE
    pv = torch.arange(PIX, device=device) // TILE
    done |= (tx_all[:, None] * TILE + pu[None] >= width) | (ty_all[:, None] * TILE + pv[None] >= height)

    # Per-Gaussian data gathered per chunk: colour + depth, and the conic/mean/log-opacity.
    col5 = torch.cat([colors, depth[:, None], torch.ones_like(depth)[:, None]], 1)
    log_op = torch.log(opacity)
    conic64 = conic.double()
    m = bins.pair_gauss.numel()
    cursor = bins.tile_start.clone()
    active = ((bins.tile_end > bins.tile_start)).nonzero().squeeze(1)
    kernel = _kernel(use_compile)
    rnd = 0
    while active.numel():
        k = _K_SCHEDULE[min(rnd, len(_K_SCHEDULE) - 1)]
        group = max(1, _GROUP_EVALS // (k * PIX))
        for g0 in range(0, active.numel(), group):
            tiles = active[g0:g0 + group]
            n_g = tiles.numel()
            if use_compile and n_g < group:  # fixed shapes: pad with a repeated tile, results dropped
                tiles_k = torch.cat([tiles, tiles[:1].expand(group - n_g)])
            else:
                tiles_k = tiles
            idx = cursor[tiles_k, None] + torch.arange(k, device=device)
            valid = idx < bins.tile_end[tiles_k, None]
            gi = bins.pair_gauss[idx.clamp_(max=m - 1)]  # (G, K) rows
            # Gaussian offsets from the tile centre; the constant term in float64 (it cancels).
            cx = (tiles_k % bins.tiles_x) * TILE + TILE / 2
            cy = (tiles_k // bins.tiles_x) * TILE + TILE / 2
            mu = means2d[gi]
            dx = mu[..., 0] - cx[:, None]
            dy = mu[..., 1] - cy[:, None]
            a, b, c = conic[gi].unbind(-1)
            c64 = conic64[gi]
            dx64, dy64 = dx.double(), dy.double()
            q0 = (c64[..., 0] * dx64 * dx64 + 2 * c64[..., 1] * dx64 * dy64 + c64[..., 2] * dy64 * dy64)
            const = (log_op[gi].double() - 0.5 * q0).float()
            const = torch.where(valid, const, -1e4)  # padding never contributes
            coef = torch.stack([-0.5 * a, -b, -0.5 * c, a * dx + b * dy, b * dx + c * dy, const], -1)
            t_in = torch.where(done[tiles_k], 0.0, trans[tiles_k])
            sums, stopped, wmax, warg = kernel(coef, col5[gi], t_in, feats)
            if n_g < tiles_k.numel():
                sums, stopped, wmax, warg = (x[:n_g] for x in (sums, stopped, wmax, warg))
                gi = gi[:n_g]
            d_old = done[tiles]
            acc[tiles] += sums[..., :4]
            trans[tiles] = torch.where(d_old, trans[tiles], (t_in[:n_g] - sums[..., 4]).clamp_min(0.0))
            done[tiles] = d_old | stopped
            better = wmax > best_w[tiles]
            best_w[tiles] = torch.where(better, wmax, best_w[tiles])
            best_id[tiles] = torch.where(better, torch.gather(gi, 1, warg), best_id[tiles])
        cursor[active] += k
        still = (cursor[active] < bins.tile_end[active]) & ~done[active].all(1)
        active = active[still]
        rnd += 1

    def to_image(x):
        shape = x.shape[2:]
        x = x.reshape(bins.tiles_y, bins.tiles_x, TILE, TILE, *shape).transpose(1, 2)
        return x.reshape(bins.tiles_y * TILE, bins.tiles_x * TILE, *shape)[:height, :width]

    acc_img = to_image(acc)
    return acc_img[..., :3], to_image(trans), acc_img[..., 3], to_image(best_id)

"""Front-to-back alpha compositing over depth-sorted tile lists.

Work proceeds in rounds: each round takes the next K entries of every
still-active tile's list (K grows from round to round), in groups of tiles
sized to stay cache-friendly. Inside a chunk, log-alpha for every
(pixel, Gaussian) pair is ONE matrix product: the exponent of a 2D Gaussian
is a quadratic polynomial in the pixel's tile-local coordinates, so
``feats (P,6) @ coef (G,6,K)`` with feats = [u^2, uv, v^2, u, v, 1]. The
coefficients are in base 2 (conic and log-opacity times log2 e, once per
splat): torch's exp2 is ~3x faster than its exp on the CPU.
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

from .binning import Bins

T_EPS = 1e-4
MIN_ALPHA = 1.0 / 255.0
LOG_MAX_ALPHA = math.log(0.99)
LOG2_E = 1.0 / math.log(2.0)
# Target number of (Gaussian, pixel) evaluations per kernel call.
_GROUP_EVALS = 1 << 20
# Chunk length per round: short first (most tiles stop early), longer later.
_K_SCHEDULE = (16, 32, 64, 128)


def _pixel_features(device, tile: int) -> torch.Tensor:
    i = torch.arange(tile * tile, device=device)
    u = (i % tile).float() + 0.5 - tile / 2
    v = (i // tile).float() + 0.5 - tile / 2
    return torch.stack([u * u, u * v, v * v, u, v, torch.ones_like(u)])  # (6, PIX)


_ID_BITS = 7  # low mantissa bits of a weight that carry its chunk position (K <= 128) for the argmax
_ID_MASK = (1 << _ID_BITS) - 1
# exp() of very negative numbers hits a slow subnormal path (~20x); every power below this gives alpha < 1/255.
_LOG_ALPHA_FLOOR = -8.0
_LOG2_ALPHA_FLOOR, _LOG2_MAX_ALPHA = _LOG_ALPHA_FLOOR * LOG2_E, LOG_MAX_ALPHA * LOG2_E


def composite_chunk(coef, col5, t_in, feats, need_top: bool = True, wsum: list | None = None):
    """One chunk: coef (G,6,K), col5 (G,K,5) = rgb, depth, 1; t_in (G,P) (0 = pixel done); feats (P,6).

    Returns (sums (G,5,P) of weight * col5, stopped (G,P), wmax (G,P), warg (G,P) position in the chunk).
    The weight sum (last row) gives the new transmittance t_in - sum. Layout (G,P,K): the scan and
    reductions run along the contiguous last axis, which is ~2x faster than along a middle one.
    """
    # (G, P, K) log2 alpha. bmm over a stride-0 batch of feats: matmul's broadcast was 1.2-2.5x slower.
    alpha = torch.bmm(feats.expand(coef.shape[0], -1, -1), coef)
    # exp2, not exp: 2.2 against 0.75 ms per 1M values (torch 2.13, AVX512), alpha within 5e-7 relative.
    alpha = F.threshold_(alpha.clamp_(_LOG2_ALPHA_FLOOR, _LOG2_MAX_ALPHA).exp2_(), MIN_ALPHA, 0.0)
    one_m = torch.rsub(alpha, 1.0)
    odds = alpha.div_(one_m)  # alpha / (1 - alpha): w = T_after * odds = alpha * T_before
    one_m[:, :, 0].mul_(t_in)  # the incoming T folded into the first factor: one (G,P) pass, not (G,P,K)
    t_after = one_m.cumprod_(dim=2)
    stopped = t_after[:, :, -1] < T_EPS
    # T is non-increasing along the list, so "T_after >= 1e-4" keeps exactly the prefix Inria adds.
    w = F.threshold_(t_after, T_EPS, 0.0).mul_(odds)
    # (G,5,K) @ (G,K,P): the product's long axis is the pixels; (G,P,K) @ (G,K,5) was 3-5x slower (MKL,
    # 5 columns), a third of the compositing time at 1M Gaussians.
    sums = torch.bmm(col5.transpose(1, 2), w.transpose(1, 2))
    if wsum is not None:
        # (G, K) each entry's weight over the tile's pixels (torch 2.13: sum(1) is 2-8x faster than a product
        # with ones)
        wsum.append(w.sum(1))
    if not need_top:
        return sums, stopped, None, None
    # Argmax without max(dim) (10x slower than amax): non-negative floats order like their int32 bits,
    # so put the position in the low bits and take one amax.
    k = w.shape[2]
    bits = w.view(torch.int32).bitwise_and_(~_ID_MASK).bitwise_or_(torch.arange(k, dtype=torch.int32,
                                                                                    device=w.device))
    best = bits.amax(dim=2)
    warg = (best & _ID_MASK).long()
    wmax = (best & ~_ID_MASK).view(torch.float32)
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
              use_compile: bool = False, need_top: bool = True, contribution: torch.Tensor | None = None):
    """-> rgb (H,W,3) unblended with background, T_final (H,W), depth_sum (H,W), top (H,W) row or -1.

    ``need_top=False`` skips the dominant-splat bookkeeping (top is then all -1). ``contribution``
    (V,) float: each splat's weight summed over the pixels is added to it.
    """
    device = means2d.device
    n_tiles = bins.tiles_x * bins.tiles_y
    tile = bins.tile
    pix = tile * tile
    feats = _pixel_features(device, tile).T.contiguous()  # (pix, 6)
    trans = torch.ones(n_tiles, pix, device=device)
    done = torch.zeros(n_tiles, pix, dtype=torch.bool, device=device)
    acc = torch.zeros(n_tiles, 5, pix, device=device)  # rgb, depth, and an unused weight sum (contiguous adds)
    best_w = torch.zeros(n_tiles, pix, device=device)
    best_id = torch.full((n_tiles, pix), -1, dtype=torch.long, device=device)

    # Pixels beyond the image edge count as done so edge tiles can finish.
    tile_ids = torch.arange(n_tiles, device=device)
    tx_all, ty_all = tile_ids % bins.tiles_x, tile_ids // bins.tiles_x
    pu = torch.arange(pix, device=device) % tile
    pv = torch.arange(pix, device=device) // tile
    done |= (tx_all[:, None] * tile + pu[None] >= width) | (ty_all[:, None] * tile + pv[None] >= height)

    # Per-Gaussian rows, gathered per chunk through pair_gauss: colour + depth + 1 (col5) and
    # mean / conic / log-opacity (geo). Gathering per chunk touches only the pairs composited before
    # the tiles saturate (about half of them at 1M Gaussians), not every pair.
    pg = bins.pair_gauss
    m = pg.numel()
    col5_g = torch.cat([colors, depth[:, None], torch.ones_like(depth)[:, None]], 1)
    # (V, 6): mx, my, then the conic a, b, c and log o in base 2 (the chunk's exponent is log2 alpha)
    geo_g = torch.cat([means2d, conic * LOG2_E, torch.log2(opacity)[:, None]], 1)
    cursor = bins.tile_start.clone()
    active = ((bins.tile_end > bins.tile_start)).nonzero().squeeze(1)
    kernel = _kernel(use_compile)
    rnd = 0
    while active.numel():
        k = _K_SCHEDULE[min(rnd, len(_K_SCHEDULE) - 1)]
        group = max(1, _GROUP_EVALS // (k * pix))
        ar = torch.arange(k, device=device)
        for g0 in range(0, active.numel(), group):
            tiles = active[g0:g0 + group]
            n_g = tiles.numel()
            if use_compile and n_g < group:  # fixed shapes: pad with a repeated tile, results dropped
                tiles_k = torch.cat([tiles, tiles[:1].expand(group - n_g)])
            else:
                tiles_k = tiles
            idx = cursor.index_select(0, tiles_k)[:, None] + ar
            valid = idx < bins.tile_end.index_select(0, tiles_k)[:, None]
            idx.clamp_(max=m - 1)
            rows = pg.index_select(0, idx.reshape(-1))
            gg = geo_g.index_select(0, rows).view(*idx.shape, 6)  # (G, K, 6); index_select: ~5x faster than [idx]
            # Gaussian offsets from the tile centre; the constant term in float64 (it cancels).
            cx = ((tiles_k % bins.tiles_x) * tile + tile / 2).to(gg.dtype)
            cy = ((tiles_k // bins.tiles_x) * tile + tile / 2).to(gg.dtype)
            dx = gg[..., 0] - cx[:, None]
            dy = gg[..., 1] - cy[:, None]
            a, b, c = gg[..., 2], gg[..., 3], gg[..., 4]
            dx64, dy64 = dx.double(), dy.double()
            q0 = a.double() * dx64 * dx64 + 2 * b.double() * dx64 * dy64 + c.double() * dy64 * dy64
            const = (gg[..., 5].double() - 0.5 * q0).float()
            const = torch.where(valid, const, -1e4)  # padding never contributes
            coef = torch.stack([-0.5 * a, -b, -0.5 * c, a * dx + b * dy, b * dx + c * dy, const], 1)  # (G,6,K)
            d_old = done.index_select(0, tiles_k)
            tr_old = trans.index_select(0, tiles_k)
            t_in = torch.where(d_old, 0.0, tr_old)
            col = col5_g.index_select(0, rows).view(*idx.shape, 5)
            if contribution is not None:
                got: list = []
                sums, stopped, wmax, warg = composite_chunk(coef, col, t_in, feats, need_top, got)
                contribution.index_add_(0, rows[:n_g * k], got[0][:n_g].reshape(-1))
            elif need_top:
                sums, stopped, wmax, warg = kernel(coef, col, t_in, feats)
            else:
                sums, stopped, wmax, warg = composite_chunk(coef, col, t_in, feats, need_top=False)
            if n_g < tiles_k.numel():
                sums, stopped, t_in, d_old, tr_old = (x[:n_g] for x in (sums, stopped, t_in, d_old, tr_old))
                if need_top:
                    wmax, warg = wmax[:n_g], warg[:n_g]
                idx = idx[:n_g]
            # Tiles of a group are distinct: index_add_/index_copy_ (advanced-index writes are ~5x slower);
            # on 2-D views, where index_add_ takes a fast path (3-D ones fall back to a scatter).
            acc.view(n_tiles, pix * 5).index_add_(0, tiles, sums.reshape(n_g, pix * 5))
            # Done pixels had t_in = 0 and get no weight: their stored T is kept.
            trans.index_copy_(0, tiles, torch.where(d_old, tr_old, (t_in - sums[:, 4]).clamp_min(0.0)))
            done.index_copy_(0, tiles, d_old | stopped)
            if not need_top:
                continue
            bw = best_w.index_select(0, tiles)
            better = wmax > bw
            best_w.index_copy_(0, tiles, torch.where(better, wmax, bw))
            best_id.index_copy_(0, tiles, torch.where(better, pg.index_select(0, torch.gather(idx, 1, warg).reshape(-1))
                                                      .view(warg.shape), best_id.index_select(0, tiles)))
        cursor[active] += k
        still = (cursor[active] < bins.tile_end[active]) & ~done[active].all(1)
        active = active[still]
        rnd += 1

    def to_image(x):
        shape = x.shape[2:]
        x = x.reshape(bins.tiles_y, bins.tiles_x, tile, tile, *shape).transpose(1, 2)
        return x.reshape(bins.tiles_y * tile, bins.tiles_x * tile, *shape)[:height, :width]

    acc_img = to_image(acc.transpose(1, 2))
    return acc_img[..., :3], to_image(trans), acc_img[..., 3], to_image(best_id)

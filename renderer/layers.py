"""Static + moving layers: one cached pass per camera for what does not move, the moving splats merged in.

In an animation only the selection moves: the rest of the scene has the same
projection, colours, pair lists and composited pixels in every frame of a
view. ``static_pass`` keeps all of that for one camera; ``render_over`` then
prepares only the moving splats, finds the tiles they touch, merges their pairs
into those tiles' static lists by depth (both lists are front to back: one
``searchsorted``), recomposites just those tiles and takes every other pixel
from the cached image. The result is the full render of
static + moving, up to float rounding (tests compare them on real captures).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from .binning import Bins, bin_splats, tile_grid
from .camera import Camera
from .composite import composite
from .render import RenderOutput, composite_splats, finish
from .splats import GaussianInputs, Splats, prepare
from .timing import stage


@dataclass
class StaticPass:
    """The static layer for one camera: splats, sorted pair lists and the composited image."""

    camera: Camera
    splats: Splats
    ids: torch.Tensor  # (V,) int64 caller's id of every static splat
    bucket: torch.Tensor  # (M,) int32 tile of every pair, sorted
    pair_splat: torch.Tensor  # (M,) int64
    bucket_start: torch.Tensor  # (T,) int64
    bucket_end: torch.Tensor  # (T,) int64
    rgb: torch.Tensor  # (H, W, 3) premultiplied, no background
    t_final: torch.Tensor  # (H, W)
    depth_sum: torch.Tensor  # (H, W)
    top_ids: torch.Tensor  # (H, W) caller ids, -1 where none
    has_top: bool
    tile: int  # tile edge of the pair lists (a moving set is binned on the same grid)

    @property
    def width(self) -> int:
        return self.camera.width

    @property
    def height(self) -> int:
        return self.camera.height

    def nbytes(self) -> int:
        tensors = [self.ids, self.bucket, self.pair_splat, self.bucket_start, self.bucket_end, self.rgb,
                   self.t_final, self.depth_sum, self.top_ids, *(getattr(self.splats, f) for f in
                                                                  ("index", "means2d", "cov2d", "conic", "q_max",
                                                                   "depth", "opacity", "colors"))]
        return sum(t.numel() * t.element_size() for t in tensors)


def _n_tiles(width: int, height: int, tile: int) -> int:
    tx, ty = tile_grid(width, height, tile)
    return tx * ty


def _lists(splats: Splats, width: int, height: int, tile: int | None = None):
    """(tile (M,) int32, splat (M,) int64) sorted by tile, front to back within, and the tile edge
    (``tile`` None: chosen for these splats)."""
    with stage("binning"):
        bins = bin_splats(splats, width, height, tile)
        return bins.pair_tiles().int(), bins.pair_gauss, bins.tile


def _ranges(bucket: torch.Tensor, n_buckets: int):
    counts = torch.bincount(bucket.long(), minlength=n_buckets)[:n_buckets]
    end = torch.cumsum(counts, 0)
    return end - counts, end


def _composite(splats: Splats, bucket, splat, width, height, need_top, tile: int, contribution=None):
    """``contribution`` (splats.n,): each splat's weight summed over the pixels is added to it."""
    tiles_x, tiles_y = tile_grid(width, height, tile)
    start, end = _ranges(bucket, tiles_x * tiles_y)
    bins = Bins(tiles_x, tiles_y, splat.long(), start, end, tile)
    with stage("compositing"):
        return composite(bins, splats.means2d, splats.conic, splats.opacity, splats.colors, splats.depth, width,
                         height, need_top=need_top, contribution=contribution)


def static_pass(g: GaussianInputs, camera: Camera, sh_dir_transform=None, ids: torch.Tensor | None = None,
                need_top: bool = True, contribution: torch.Tensor | None = None) -> StaticPass:
    """Prepare, bin and composite the static Gaussians ``g`` once for ``camera``. ``contribution`` (g.n,):
    each input row's weight summed over the pixels is added to it."""
    device = g.means.device
    W, H = camera.width, camera.height
    with torch.no_grad():
        splats = prepare(g, camera, sh_dir_transform)
        ids_all = ids.to(device) if ids is not None else torch.arange(g.n, device=device)
        splat_ids = ids_all.index_select(0, splats.index)
        bucket, splat, tile = _lists(splats, W, H)
        start, end = _ranges(bucket, _n_tiles(W, H, tile))
        per_splat = None if contribution is None else torch.zeros(splats.n, device=device)
        rgb, t_final, depth_sum, top = _composite(splats, bucket, splat, W, H, need_top, tile, per_splat)
        if contribution is not None:
            contribution.index_add_(0, splats.index, per_splat)
        top_ids = torch.where(top >= 0, splat_ids[top.clamp_min(0)], -1) if splat_ids.numel() else top
    return StaticPass(camera, splats, splat_ids, bucket, splat, start, end, rgb, t_final, depth_sum, top_ids, need_top,
                      tile)


def _expand_ranges(start: torch.Tensor, count: torch.Tensor) -> torch.Tensor:
    """Concatenated aranges [start_i, start_i + count_i)."""
    total = int(count.sum())
    if total == 0:
        return torch.zeros(0, dtype=torch.long, device=start.device)
    first = torch.cumsum(count, 0) - count
    owner = torch.repeat_interleave(torch.arange(count.numel(), device=start.device), count)
    return start.index_select(0, owner) + torch.arange(total, device=start.device) - first.index_select(0, owner)


def _keys(bucket: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
    """int64 (bucket, depth) keys that sort like the pair lists (depth > 0: its float bits order it)."""
    return (bucket.long() << 31) | depth.view(torch.int32).long()


@dataclass
class MovingSet:
    """Gaussians drawn over a static pass: ``inputs`` in their own coordinates, placed in the world by
    ``pose`` (4x4 rigid: rotation + translation; None = identity). A rigidly moved set is its rest
    pose seen through a moved camera: projected from rest quats and scales, no covariance per frame."""

    inputs: GaussianInputs
    ids: torch.Tensor | None = None  # (N,) names in top_id (default rows 0..N-1)
    pose: np.ndarray | None = None


def posed_camera(camera: Camera, pose: np.ndarray | None) -> Camera:
    """The camera that sees a set's own coordinates as ``camera`` sees the set placed by ``pose``."""
    if pose is None:
        return camera
    pose = np.asarray(pose, np.float64).reshape(4, 4)
    rot = pose[:3, :3]
    if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-5) or np.linalg.det(rot) <= 0:
        raise ValueError("a moving set's pose must be rigid (a rotation and a translation)")
    return replace(camera, viewmat=camera.viewmat @ pose)  # (a band keeps its clamps)


def set_view(m: MovingSet, camera: Camera, sh_dir_transform=None) -> tuple[Camera, object]:
    """The camera and the SH direction transform a moving set is projected with (a posed set: its own
    coordinates through a moved camera)."""
    sh = sh_dir_transform
    if m.pose is not None:  # view directions come out in the set's frame: turn them into the world's
        rot = np.asarray(m.pose, np.float64)[:3, :3]
        sh = rot if sh_dir_transform is None else np.asarray(sh_dir_transform, np.float64) @ rot
    return posed_camera(camera, m.pose), sh


def prepare_moving(sets, camera: Camera, sh_dir_transform=None) -> tuple[Splats, torch.Tensor]:
    """The sets' splats for ``camera``, merged front to back, and their ids."""
    parts, ids = [], []
    for m in sets:
        sp = prepare(m.inputs, *set_view(m, camera, sh_dir_transform))
        parts.append(sp)
        own = m.ids if m.ids is not None else torch.arange(m.inputs.n)
        ids.append(own.to(sp.index.device).index_select(0, sp.index))
    if len(parts) == 1:
        return parts[0], ids[0]
    merged = _cat(*parts)
    order = torch.sort(merged.depth.view(torch.int32), stable=True).indices
    return merged.take(order), torch.cat(ids).index_select(0, order)


def render_over(static: StaticPass, moving, background=(0.0, 0.0, 0.0), sh_dir_transform=None,
                need_top: bool = True, added: list | None = None) -> RenderOutput:
    """The static pass with the ``moving`` sets (``MovingSet``s) merged in: the same image as rendering
    everything together. Ids in ``top_id`` come from the sets (give ids that do not clash with the
    static pass's). ``need_top`` needs a static pass made with ``need_top=True``.

    ``added``: when given, ``(ids, weight, depth)`` of the moving splats drawn is appended: their ids,
    each one's weight summed over the image's pixels (what it added to the picture) and its camera depth.
    """
    cam = static.camera
    W, H = cam.width, cam.height
    device = static.rgb.device
    if need_top and not static.has_top:
        raise ValueError("need_top=True needs a static pass built with need_top=True")
    with torch.no_grad():
        ms, m_ids = prepare_moving(moving, cam, sh_dir_transform)
        if ms.n == 0:
            return _finish_static(static, background)
        if static.splats.n == 0:  # everything moves: a plain render of the moving splats
            per = None if added is None else torch.zeros(ms.n, device=device)
            rgb, t_final, depth_sum, top = composite_splats(ms, W, H, need_top=need_top, per_splat=per)
            if added is not None:
                added.append((m_ids, per, ms.depth))
            return finish(rgb, t_final, depth_sum, top, m_ids, background, device)
        m_bucket, m_splat, _ = _lists(ms, W, H, static.tile)
        if m_bucket.numel() == 0:
            return _finish_static(static, background)
        with stage("binning"):
            dirty, table, table_ids, bucket, splat = _merge(static, ms, m_ids, m_bucket, m_splat)
        per = None if added is None else torch.zeros(table.n, device=device)
        rgb, t_final, depth_sum, top = _composite(table, bucket, splat, W, H, need_top, static.tile, per)
        if added is not None:  # every moving splat is in a recomposited tile: its whole figure (the table's tail)
            added.append((m_ids, per[table.n - ms.n:], ms.depth))
        mask = _dirty_pixels(dirty, W, H, static.tile)
        rgb = torch.where(mask[..., None], rgb, static.rgb)
        t_final = torch.where(mask, t_final, static.t_final)
        depth_sum = torch.where(mask, depth_sum, static.depth_sum)
        if need_top:
            new_top = torch.where(top >= 0, table_ids[top.clamp_min(0)], -1)
            top_ids = torch.where(mask, new_top, static.top_ids)
        else:
            top_ids = torch.full((H, W), -1, dtype=torch.long, device=device)
        return finish(rgb, t_final, depth_sum, top_ids, torch.zeros(0, dtype=torch.long, device=device), background,
                      device, top_is_id=True)


def _merge(static: StaticPass, ms: Splats, m_ids, m_bucket, m_splat):
    """The static pairs of the buckets the moving pairs touch, merged with them front to back, over one
    splat table (the static splats those buckets use, renumbered, then the moving ones)."""
    device = ms.means2d.device
    dirty = torch.unique_consecutive(m_bucket.long())
    s_idx = _expand_ranges(static.bucket_start.index_select(0, dirty),
                           (static.bucket_end - static.bucket_start).index_select(0, dirty))
    s_bucket = static.bucket.index_select(0, s_idx)
    s_splat = static.pair_splat.index_select(0, s_idx)
    used = torch.zeros(static.splats.n, dtype=torch.bool, device=device)
    used[s_splat] = True
    rows = used.nonzero().squeeze(1)
    s_local = (torch.cumsum(used, 0) - 1).index_select(0, s_splat)
    table = _cat(static.splats.take(rows), ms)
    table_ids = torch.cat([static.ids.index_select(0, rows), m_ids])
    # Both lists are sorted by (bucket, depth); ties go static first, as if drawn in one call after it.
    ks = _keys(s_bucket, static.splats.depth.index_select(0, s_splat))
    km = _keys(m_bucket, ms.depth.index_select(0, m_splat))
    pos_m = torch.searchsorted(ks, km, right=True) + torch.arange(km.numel(), device=device)
    total = ks.numel() + km.numel()
    is_m = torch.zeros(total, dtype=torch.bool, device=device)
    is_m[pos_m] = True
    pos_s = (~is_m).nonzero().squeeze(1)
    bucket = torch.empty(total, dtype=torch.int32, device=device)
    splat = torch.empty(total, dtype=torch.long, device=device)
    bucket[pos_s], bucket[pos_m] = s_bucket, m_bucket.int()
    splat[pos_s], splat[pos_m] = s_local, m_splat + rows.numel()
    return dirty, table, table_ids, bucket, splat


def _finish_static(static: StaticPass, background) -> RenderOutput:
    return finish(static.rgb, static.t_final, static.depth_sum, static.top_ids, torch.zeros(0, dtype=torch.long),
                  background, static.rgb.device, top_is_id=True)


def _cat(*parts: Splats) -> Splats:
    fields = ("index", "means2d", "cov2d", "conic", "q_max", "depth", "opacity", "colors")
    return Splats(*(torch.cat([getattr(p, f) for p in parts]) for f in fields))


def _dirty_pixels(dirty: torch.Tensor, width: int, height: int, tile: int) -> torch.Tensor:
    """(H, W) bool: the pixels of the recomposited tiles."""
    tiles_x, tiles_y = tile_grid(width, height, tile)
    t = torch.zeros(tiles_x * tiles_y, dtype=torch.bool, device=dirty.device)
    t[dirty] = True
    full = t.reshape(tiles_y, 1, tiles_x, 1).expand(tiles_y, tile, tiles_x, tile)
    full = full.reshape(tiles_y * tile, tiles_x * tile)
    return full[:height, :width]

"""One large render, projected once in slices of Gaussians, composited in bands of rows.

A band of rows drawn as a camera of its own (``Camera.band``) projects every
Gaussian only to cull those outside the band: at 3M each band's cull and the
gathers after it cost about as much as projecting the whole frame once. Here
the frame is projected and coloured once, through the whole camera, in slices
of the inputs (row ranges: views, no gathers) side by side; each slice's
splats go into one packed table. Each band then takes the splats whose pixel
box reaches its rows, sorts them front to back, moves them into its own rows
and bins and composites them as a render of that band would. The pixels are
the whole render's, up to float rounding in the shift.

The caller runs the tasks side by side: ``each(fn, items)`` is a parallel map
(the view layer's render threads); the renderer itself starts no thread.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from .camera import Camera
from .footprint import pixel_box
from .render import RenderOutput, composite_splats, finish, nothing_drawn
from .splats import PACKED_DEPTH, PACKED_WIDTHS, GaussianInputs, Splats, pack, project_and_colour, unpack
from .timing import stage

MIN_SLICE = 100_000  # a source smaller than this is one slice


@dataclass
class Source:
    """Gaussians drawn in one split render: ``inputs`` seen through ``camera`` (a moving set's posed
    camera: same intrinsics and size as the frame's), named ``ids`` in ``top_id`` and in what is recorded
    (None: their rows)."""

    inputs: GaussianInputs
    camera: Camera
    sh_dir_transform: object = None
    ids: torch.Tensor | None = None


@dataclass
class Drawn:
    """What one band drew: the splats' ids, each one's weight summed over the band's pixels and its depth."""

    ids: torch.Tensor
    weight: torch.Tensor
    depth: torch.Tensor


Each = Callable[[Callable, Sequence], list]


def render_split(sources: Sequence[Source], camera: Camera, rows: Sequence[tuple[int, int]], each: Each,
                 background=(0.0, 0.0, 0.0), need_top: bool = False,
                 weights: bool = False) -> tuple[RenderOutput, list[Drawn]]:
    """The sources drawn together through ``camera`` (a depth-sorted union, as one render), projected in
    slices and composited in the bands ``rows`` (row ranges covering the image, top to bottom).
    ``weights``: also return what each band drew (``Drawn``; else an empty list)."""
    device = next((s.inputs.means.device for s in sources), torch.device("cpu"))
    slices = [(k, a, b) for k, s in enumerate(sources) for a, b in _cuts(s.inputs.n, len(rows))]
    starts, total = [], 0
    for _, a, b in slices:
        starts.append(total)
        total += b - a
    table = torch.empty(total, sum(PACKED_WIDTHS), device=device)
    W, H = camera.width, camera.height

    def project_slice(i: int):
        k, a, b = slices[i]
        src = sources[k]
        p, colors = project_and_colour(src.inputs.rows(a, b), src.camera, src.sh_dir_transform)
        with stage("projection"):
            v = p.index.numel()
            pack(p, colors, out=table[starts[i]:starts[i] + v])
            x0, x1, y0, y1 = pixel_box(p.means2d, p.cov2d, p.q_max, W, H)
            # (an empty box reaches no band)
            y0 = torch.where((x1 >= x0) & (y1 >= y0), y0, float(H + 2))
            rows_in = p.index + a
            ids = rows_in if src.ids is None else src.ids.to(device).index_select(0, rows_in)
            return ids, y0, y1

    parts = each(project_slice, range(len(slices)))

    def band_splats(j: int) -> Splats:
        r0, r1 = rows[j]
        with stage("projection"):
            picked, ids = [], []
            for i, (part_ids, y0, y1) in enumerate(parts):
                # one row of slack each side: the shift into the band's rows may round a box's edge over
                r = ((y1 >= r0 - 1) & (y0 <= r1)).nonzero().squeeze(1)
                picked.append(r + starts[i])
                ids.append(part_ids.index_select(0, r))
            picked, ids = torch.cat(picked), torch.cat(ids)
            depth = table[:, PACKED_DEPTH].index_select(0, picked)
            order = torch.sort(depth.view(torch.int32)).indices
            packed = table.index_select(0, picked.index_select(0, order))
            packed[:, 1] -= r0  # into the band's own rows
            return unpack(ids.index_select(0, order), packed)

    banded = each(band_splats, range(len(rows)))
    del table, parts  # the bands hold their own rows: the whole frame's go before compositing

    def draw(j: int):
        sp = banded[j]
        r0, r1 = rows[j]
        per = torch.zeros(sp.n, device=device) if weights else None
        drawn = composite_splats(sp, W, r1 - r0, need_top=need_top, per_splat=per) if sp.n else \
            nothing_drawn(W, r1 - r0, device)  # nothing reaches this band
        out = finish(*drawn, sp.index, background, device)
        return out, (Drawn(sp.index, per, sp.depth) if weights else None)

    done = each(draw, range(len(rows)))
    return stitch([o for o, _ in done]), [d for _, d in done if d is not None]


def stitch(outs: Sequence[RenderOutput]) -> RenderOutput:
    """Renders of bands of rows, top to bottom, as one."""
    return RenderOutput(*(torch.cat([getattr(o, f) for o in outs], 0).contiguous()
                          for f in ("rgb", "alpha", "depth", "top_id")))


def _cuts(n: int, pieces: int) -> list[tuple[int, int]]:
    """Row ranges of a source of ``n`` Gaussians: ``pieces`` about equal ones, one below ``MIN_SLICE``."""
    k = max(1, min(pieces, n // MIN_SLICE))
    edges = [n * i // k for i in range(k + 1)]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]

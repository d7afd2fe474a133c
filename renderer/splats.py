"""Screen-space splats: Gaussians projected, coloured and depth-sorted for one camera.

This is what both compositors consume and what the static-layer cache keeps per
camera. ``prepare`` runs projection (culling included), sorts the survivors
front to back once, and evaluates their colour (SH at the view direction, or a
recoloured base plus damped view-dependent bands).
"""

from __future__ import annotations

import contextlib
import contextvars
from dataclasses import dataclass, fields

import numpy as np
import torch

from .camera import Camera
from .projection import project
from .sh import sh_degree, sh_to_rgb
from .timing import stage


@dataclass
class Splats:
    """One row per visible Gaussian, front to back."""

    index: torch.Tensor  # (V,) int64 row in the input arrays
    means2d: torch.Tensor  # (V, 2) pixels
    cov2d: torch.Tensor  # (V, 3) dilated covariance xx, xy, yy
    conic: torch.Tensor  # (V, 3) inverse of cov2d: a, b, c
    q_max: torch.Tensor  # (V,) visible where q <= q_max
    depth: torch.Tensor  # (V,) camera z, non-decreasing
    opacity: torch.Tensor  # (V,)
    colors: torch.Tensor  # (V, 3) >= 0

    @property
    def n(self) -> int:
        return int(self.index.numel())

    def take(self, rows: torch.Tensor) -> "Splats":
        """A subset of rows (keep them in increasing order to stay depth-sorted)."""
        return Splats(*(getattr(self, f).index_select(0, rows) for f in _FIELDS))

    @staticmethod
    def empty(device) -> "Splats":
        z = torch.zeros(0, device=device)
        return Splats(torch.zeros(0, dtype=torch.long, device=device), z.reshape(0, 2), z.reshape(0, 3),
                      z.reshape(0, 3), z, z.clone(), z.clone(), z.reshape(0, 3))


_FIELDS = ("index", "means2d", "cov2d", "conic", "q_max", "depth", "opacity", "colors")


_DEVICE: contextvars.ContextVar[torch.device | None] = contextvars.ContextVar("pvfx_render_device", default=None)


@contextlib.contextmanager
def use_device(device):
    """Render on ``device`` ("cpu", "cuda") within the block (default: the inputs' device, else CUDA where
    present): what a Ray task uses to pick its GPU or to stay on the CPU."""
    token = _DEVICE.set(torch.device(device))
    try:
        yield
    finally:
        _DEVICE.reset(token)


def default_device(*arrays) -> torch.device:
    chosen = _DEVICE.get()
    if chosen is not None:  # asked for explicitly: tensors elsewhere are moved there
        return chosen
    for a in arrays:
        if isinstance(a, torch.Tensor):
            return a.device
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def float_tensor(x, device) -> torch.Tensor:
    """float32 tensor on ``device``; numpy input is shared when possible.

    torch.from_numpy warns on read-only arrays (frames share read-only views of the
    scene on purpose): those are copied once, which is cheap next to a render.
    """
    if not isinstance(x, torch.Tensor):
        a = np.asarray(x, dtype=np.float32)
        if not a.flags.writeable:
            a = a.copy()
        x = torch.from_numpy(a)
    return x.to(device=device, dtype=torch.float32)


def _as_tensor(x, device, name: str, shape_tail: tuple, n: int | None) -> torch.Tensor:
    t = float_tensor(x, device)
    if t.dim() != 1 + len(shape_tail) or tuple(t.shape[1:]) != shape_tail:
        raise ValueError(f"{name} must have shape (N, {', '.join(map(str, shape_tail))}), got {tuple(t.shape)}")
    if n is not None and t.shape[0] != n:
        raise ValueError(f"{name} has {t.shape[0]} rows but means has {n}")
    return t


@dataclass
class GaussianInputs:
    """Validated render inputs as float32 tensors on one device."""

    means: torch.Tensor
    opacities: torch.Tensor
    sh: torch.Tensor
    quats: torch.Tensor | None
    scales: torch.Tensor | None
    covars: torch.Tensor | None
    base_rgb: torch.Tensor | None = None  # (N, 3) replaces the DC colour (recoloured splats)
    band_gain: torch.Tensor | None = None  # (N,) scales the view-dependent bands
    include: torch.Tensor | None = None  # (N,) bool: only these are drawn (None: all)
    cov6: torch.Tensor | None = None  # (N, 6) ``projection.covariance6(quats, scales)``, kept by the caller

    @property
    def n(self) -> int:
        return int(self.means.shape[0])

    def rows(self, a: int, b: int) -> "GaussianInputs":
        """Rows ``a`` to ``b`` (exclusive): views, no copies."""
        return GaussianInputs(*(None if t is None else t[a:b] for t in
                                (getattr(self, f.name) for f in fields(self))))


def gaussian_inputs(means, quats, scales, opacities, sh, covars=None, device=None, base_rgb=None,
                    band_gain=None, include=None, cov6=None) -> GaussianInputs:
    """Check shapes and move everything to one device (see ``render`` for the meaning of each)."""
    device = torch.device(device) if device is not None else default_device(means, sh, covars)
    means_t = _as_tensor(means, device, "means", (3,), None)
    n = means_t.shape[0]
    opac = float_tensor(opacities, device).reshape(-1)
    if opac.shape[0] != n:
        raise ValueError(f"opacities has {opac.shape[0]} values but means has {n} rows")
    sh_t = float_tensor(sh, device)
    if sh_t.dim() == 2 and sh_t.shape[1] == 3:
        sh_t = sh_t[:, None, :]
    if sh_t.dim() != 3 or sh_t.shape[0] != n or sh_t.shape[2] != 3:
        raise ValueError(f"sh must have shape (N, K, 3) with N={n}, got {tuple(sh_t.shape)}")
    sh_degree(sh_t.shape[1])
    if covars is not None:
        cov_t, quats_t, scales_t = _as_tensor(covars, device, "covars", (3, 3), n), None, None
    else:
        quats_t = _as_tensor(quats, device, "quats", (4,), n)
        scales_t = _as_tensor(scales, device, "scales", (3,), n)
        cov_t = None
    rgb_t = _as_tensor(base_rgb, device, "base_rgb", (3,), n) if base_rgb is not None else None
    gain_t = float_tensor(band_gain, device).reshape(-1) if band_gain is not None else None
    if gain_t is not None and gain_t.shape[0] != n:
        raise ValueError(f"band_gain has {gain_t.shape[0]} values but means has {n} rows")
    inc_t = None
    if include is not None:
        inc_t = torch.as_tensor(include, device=device).reshape(-1).bool()
        if inc_t.shape[0] != n:
            raise ValueError(f"include has {inc_t.shape[0]} values but means has {n} rows")
    cov6_t = None
    if cov6 is not None and cov_t is None:
        cov6_t = _as_tensor(cov6, device, "cov6", (6,), n)
    return GaussianInputs(means_t, opac, sh_t, quats_t, scales_t, cov_t, rgb_t, gain_t, inc_t, cov6_t)


def camera_tensors(camera: Camera, device):
    viewmat = torch.as_tensor(camera.viewmat, dtype=torch.float32, device=device)
    K = torch.as_tensor(camera.K, dtype=torch.float32, device=device)
    return viewmat, K


def prepare(g: GaussianInputs, camera: Camera, sh_dir_transform=None) -> Splats:
    """Project, colour and depth-sort ``g`` for ``camera``."""
    if g.n == 0:
        return Splats.empty(g.means.device)
    p, colors = project_and_colour(g, camera, sh_dir_transform)
    with stage("projection"):
        # Positive float32 depths order like their int32 bits: an integer sort (radix), ~10x a float sort.
        order = torch.sort(p.depth.view(torch.int32)).indices
        # One gather of packed rows instead of one per field.
        return unpack(p.index.index_select(0, order), pack(p, colors).index_select(0, order))


def project_and_colour(g: GaussianInputs, camera: Camera, sh_dir_transform=None):
    """-> (``projection.Projected``, (V, 3) colours) of ``g`` for ``camera``, in input order (not sorted)."""
    viewmat, K = camera_tensors(camera, g.means.device)
    with stage("projection"):
        p = project(g.means, g.opacities, viewmat, K, camera.width, camera.height, quats=g.quats, scales=g.scales,
                    covars=g.covars, include=g.include, cov6=g.cov6, limits=camera.jacobian_limits)
    with stage("sh colour"):
        # In input order (p.index increases): the SH rows are read front to back, not at random.
        colors = _colours(g, camera, p.index, sh_dir_transform)
    return p, colors


PACKED_WIDTHS = (2, 3, 3, 1, 1, 1, 3)  # a packed splat row: means2d, cov2d, conic, q_max, depth, opacity, colors
PACKED_DEPTH = 9  # the depth's column in a packed row


def pack(p, colors: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
    """(V, 14) packed rows of a projection and its colours (``PACKED_WIDTHS``), into ``out`` when given."""
    parts = [p.means2d, p.cov2d, p.conic, p.q_max[:, None], p.depth[:, None], p.opacity[:, None], colors]
    return torch.cat(parts, 1) if out is None else torch.cat(parts, 1, out=out)


def unpack(index: torch.Tensor, packed: torch.Tensor) -> Splats:
    """``Splats`` over packed rows (views into ``packed``) and their input rows ``index``."""
    m2, cov, con, qm, dep, op, col = packed.split(PACKED_WIDTHS, 1)
    return Splats(index, m2, cov, con, qm.squeeze(1), dep.squeeze(1), op.squeeze(1), col)


_COLOUR_ROWS = 1 << 18  # rows coloured at a time: their SH rows and basis stay small (28 MB at SH 2)


def _colours(g: GaussianInputs, camera: Camera, rows: torch.Tensor, sh_dir_transform) -> torch.Tensor:
    """(len(rows), 3) colours of the input rows ``rows`` (increasing) seen from ``camera``, in slices of
    ``_COLOUR_ROWS``: a band of a 3M scene gathered 108 bytes of SH per Gaussian at once otherwise."""
    device = g.means.device
    everything = rows.numel() == g.n  # a whole scene in view: slices of the inputs, no copies
    cam_pos = torch.as_tensor(camera.position, dtype=torch.float32, device=device)
    m = float_tensor(sh_dir_transform, device).reshape(3, 3) if sh_dir_transform is not None else None
    n = rows.numel()
    if n <= _COLOUR_ROWS:
        return _colour_rows(g, cam_pos, m, slice(None) if everything else rows)
    out = torch.empty(n, 3, device=device)
    for a in range(0, n, _COLOUR_ROWS):
        b = min(n, a + _COLOUR_ROWS)
        out[a:b] = _colour_rows(g, cam_pos, m, slice(a, b) if everything else rows[a:b])
    return out


def _colour_rows(g: GaussianInputs, cam_pos, m, rows) -> torch.Tensor:
    """Colours of ``rows`` (a slice or an index tensor into the inputs)."""
    pick = (lambda t: t[rows]) if isinstance(rows, slice) else (lambda t: t.index_select(0, rows))  # noqa: E731
    sh = pick(g.sh)
    dirs = None
    if sh.shape[1] > 1:
        dirs = torch.nn.functional.normalize(pick(g.means) - cam_pos, dim=-1)
        if m is not None:
            dirs = dirs @ m.T
    base = pick(g.base_rgb) if g.base_rgb is not None else None
    gain = pick(g.band_gain) if g.band_gain is not None else None
    return sh_to_rgb(sh, dirs, base_rgb=base, band_gain=gain)

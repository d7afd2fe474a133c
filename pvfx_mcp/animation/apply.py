"""Turn field results into per-frame Gaussian clouds the renderer can draw.

The fields always see the selection's *rest pose* (never the previous frame)
in the canonical frame. Each frame is written into a copy of the whole scene;
unselected Gaussians are untouched.

Faithful motion: a Gaussian's covariance follows the local deformation of the
centres field, Sigma' = J Sigma J^T, with J the field's Jacobian at the
Gaussian's rest centre, measured by forward finite differences along an
orthonormal basis (up to 3 extra ``centers`` evaluations per batch of times,
step h = 1e-3 x the selection's largest extent or its distance from the origin,
whichever is larger; ``ctx_xyz`` = the rest pose so ``ctx`` is unchanged).
``pvfx_mcp.animation.motion`` evaluates them and skips the per-Gaussian
Jacobian where one affine map moves the whole selection. For exports the new
covariance is turned back into quats + linear scales (eigen-decomposition of
J R S S R^T J^T), so frames stay plain ``GaussianCloud``s that also export as
PLY; previews hand the covariance to the renderer directly (``pvfx_mcp.view``).

Guards (documented behaviour, see ``stabilise_jacobians``):
- non-finite J -> identity;
- J ~ 0 (the field ignores ``xyz``, e.g. it moves ``ctx.xyz``) -> identity:
  the splats keep their rest shape, as with ``faithful=False``;
- otherwise J's singular values are clamped to [1/20, 20], the nearest
  well-conditioned map: a squash to a plane (det 0) becomes a 20x flattening,
  a discontinuity in the field cannot blow a splat up by more than 20x.
Tearing: J describes the motion of an infinitesimal neighbourhood. Where the
field tears the object apart (an explosion with per-Gaussian random speeds,
scattering), J of one Gaussian does not predict where its neighbours went,
and applying it would inflate each splat into a balloon. So each Gaussian's
J is checked against its k nearest rest neighbours: the median mismatch
between their actual and J-predicted offsets, relative to the offsets, gives
a coherence weight in [0, 1] (1 below TEAR_RATIO_LOW, 0 above
TEAR_RATIO_HIGH) and J is blended toward identity by it: a torn-off piece
keeps its rest shape, a spinning or breathing object stays solid.
Known limit: a field that uses population statistics of ``xyz`` (e.g.
``xyz.mean(axis=0)``) sees the whole selection shifted by h and yields the
Jacobian of a translation (identity) there.

Colours on scenes with SH degree > 0: the field's colour c' replaces the
view-independent colour (f_dc' = (c' - 0.5) / SH_C0, only where the colour
changed, so untouched splats keep their exact DC even when it saturates), and
the view-dependent bands are damped by k = clip(1 - mean_rgb|c' - c| / 0.25, 0, 1)
so a recoloured object loses its old highlights in proportion to the change
(a change of 0.25 or more in mean channel value removes them).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from pvfx_mcp.scene.model import SH_C0, GaussianCloud, column_bounds

FD_STEP_REL = 1e-3  # finite-difference step, relative to the selection's largest extent
J_SINGULAR_MIN = 1.0 / 20.0
J_SINGULAR_MAX = 20.0
J_ZERO_NORM = 1e-4
J_IDENTITY_TOL = 2e-3  # |J - I| below this is finite-difference noise: keep the rest covariance
SH_DAMP_FULL_CHANGE = 0.25  # mean channel change that removes the view-dependent bands
COLOR_CHANGED_EPS = 1e-6
DEFAULT_BATCH = 8  # times per executor call
TEAR_NEIGHBOURS = 8
TEAR_RATIO_LOW = 0.25  # median neighbour mismatch (relative) below this: J is trusted fully
TEAR_RATIO_HIGH = 0.6  # ... above this: the motion tears the object here, keep the rest shape


def selection_index(mask: np.ndarray, n: int) -> np.ndarray:
    """Integer indices for a boolean mask (length n) or an index array."""
    mask = np.asarray(mask)
    if mask.dtype == bool:
        if mask.shape != (n,):
            raise ValueError(f"mask has shape {mask.shape}, expected ({n},)")
        return np.flatnonzero(mask)
    return mask.astype(np.int64, copy=False)


def frozen_inputs(rest: GaussianCloud) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The fields' inputs (xyz, rgb, alpha) as fresh read-only float32 arrays.

    Read-only all the way down lets the executor reuse its input segments
    between calls instead of copying the arrays in every time.
    """
    out = (np.array(rest.means, dtype=np.float32), rest.base_rgb().copy(),
           np.array(rest.opacities, dtype=np.float32))
    for a in out:
        a.setflags(write=False)
    return out


def fd_step(rest_xyz: np.ndarray) -> float:
    """1e-3 x the larger of the selection's extent and its distance from the origin.

    The field's output is float32: a step relative to the coordinates' magnitude
    keeps the rounding error of J near 1e-4 even for a small object far from the origin.
    """
    if not len(rest_xyz):
        return FD_STEP_REL
    lo, hi = column_bounds(rest_xyz)
    extent = float(np.max(hi - lo))
    size = max(extent, float(np.abs(hi).max()), float(np.abs(lo).max()))  # max |x| without an (N,3) temporary
    return FD_STEP_REL * (size if size > 0 else 1.0)


def jacobians_from_differences(base: np.ndarray, displaced: Sequence[np.ndarray], h: float,
                               basis: np.ndarray | None = None) -> np.ndarray:
    """(N,3,3) float64 J[:, :, k] = (f(x + h b_k) - f(x)) / h, with b_k the columns of ``basis`` (default:
    the axes), turned back to the axes (J @ basis^T for an orthonormal basis)."""
    # torch: the basis change is one (3N x 3) @ (3 x 3) product, where numpy loops over stacked (3x3) products
    # (a 500k bend frame: 0.10 -> 0.03 s)
    b = torch.from_numpy(np.asarray(base, np.float64))
    J = torch.stack([torch.from_numpy(np.asarray(d, np.float64)).sub(b) for d in displaced], 2).div_(h)
    if basis is not None:
        J = J @ torch.from_numpy(np.ascontiguousarray(np.asarray(basis, np.float64).T))
    return J.numpy()


def rest_neighbours(rest_xyz: np.ndarray, k: int = TEAR_NEIGHBOURS) -> np.ndarray | None:
    """(M, k) int32 indices of each rest centre's nearest neighbours (None when too few points)."""
    if len(rest_xyz) <= k:
        return None
    from scipy.spatial import cKDTree

    _, idx = cKDTree(rest_xyz).query(rest_xyz, k=k + 1, workers=-1)
    return idx[:, 1:].astype(np.int32)


def _offsets(xyz: np.ndarray, nbr: np.ndarray) -> list[np.ndarray]:
    """Neighbour offsets per axis: three (M, k) float32 arrays."""
    x = torch.from_numpy(np.ascontiguousarray(np.asarray(xyz, np.float32).T))
    nb = torch.from_numpy(np.asarray(nbr))
    flat = nb.reshape(-1).long()  # index_select on int64: 30% faster than indexing with the (M, k) int32
    return [(x[a].index_select(0, flat).view(nb.shape) - x[a][:, None]).numpy() for a in range(3)]


# Batcher's odd-even merge network for 8 values: the middle two of each row in 19 elementwise min/max
# steps, 4x faster than sorting the rows (TEAR_NEIGHBOURS = 8)
_SORT8 = ((0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (1, 2), (5, 6), (0, 4), (1, 5), (2, 6),
          (3, 7), (2, 4), (3, 5), (1, 2), (3, 4), (5, 6))


def _row_medians(a: torch.Tensor) -> torch.Tensor:
    """(M,) the median of each row of (M, k) (the mean of the middle two where k is even)."""
    k = a.shape[1]
    if k == 8:
        c = list(a.unbind(1))
        for i, j in _SORT8:
            c[i], c[j] = torch.minimum(c[i], c[j]), torch.maximum(c[i], c[j])
        return 0.5 * (c[3] + c[4])
    srt = a.sort(dim=1).values
    return srt[:, k // 2] if k % 2 else 0.5 * (srt[:, k // 2 - 1] + srt[:, k // 2])


def coherence_weights(J: np.ndarray, rest_xyz: np.ndarray, moved_xyz: np.ndarray, nbr: np.ndarray,
                      rest_offsets: list[np.ndarray] | None = None) -> np.ndarray:
    """(M,) 1 where J predicts where the neighbours went (solid motion), 0 where the field tears.

    Per axis on (M, k) float32 arrays, in torch (a weight needs no float64; einsum and norms over small
    trailing axes are several times slower; torch's fused in-place ops took a 500k frame from 0.23 to 0.12 s).
    ``rest_offsets``: ``_offsets(rest, nbr)``, shared by every frame.
    """
    d_rest = [torch.from_numpy(d) for d in (rest_offsets or _offsets(rest_xyz, nbr))]
    d_new = [torch.from_numpy(d) for d in _offsets(moved_xyz, nbr)]
    Jt = torch.from_numpy(np.asarray(J, np.float32))
    err2 = torch.zeros_like(d_rest[0])
    pred2 = torch.zeros_like(d_rest[0])
    for i in range(3):
        pred = (Jt[:, i, 0, None] * d_rest[0]).addcmul_(Jt[:, i, 1, None], d_rest[1]).addcmul_(Jt[:, i, 2, None],
                                                                                            d_rest[2])
        err2 += (d_new[i] - pred).square_()
        pred2.addcmul_(pred, pred)
    rest_len = (d_rest[0].square() + d_rest[1].square() + d_rest[2].square()).sqrt_()
    ratio = err2.sqrt_().div_(pred2.sqrt_().add_(rest_len).add_(1e-12))
    med = _row_medians(ratio)
    return ((TEAR_RATIO_HIGH - med) / (TEAR_RATIO_HIGH - TEAR_RATIO_LOW)).clamp_(0.0, 1.0).numpy()


def blend_to_identity(J: np.ndarray, w: np.ndarray) -> np.ndarray:
    out = J * w[:, None, None]
    for i in range(3):
        out[:, i, i] += 1.0 - w
    return out


def _det3(J: np.ndarray) -> np.ndarray:
    a, b, c = J[:, 0, 0], J[:, 0, 1], J[:, 0, 2]
    d, e, f = J[:, 1, 0], J[:, 1, 1], J[:, 1, 2]
    g, h, i = J[:, 2, 0], J[:, 2, 1], J[:, 2, 2]
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def stabilise_jacobians(J: np.ndarray) -> np.ndarray:
    """Replace wild or degenerate Jacobians (see module doc); returns float64 (N,3,3)."""
    J = np.array(J, dtype=np.float64)
    eye = np.eye(3)
    flat = J.reshape(len(J), 9)
    bad = ~np.isfinite(flat).all(axis=1)
    fro2 = np.einsum("ni,ni->n", flat, flat) if not bad.any() else None
    if bad.any():
        J[bad] = eye
        fro2 = np.einsum("ni,ni->n", flat, flat)
    zero = fro2 < J_ZERO_NORM ** 2
    if zero.any():
        J[zero] = eye
        fro2[zero] = 3.0
    # sigma_max <= ||J||_F and sigma_min >= |det J| / ||J||_F^2: where these bounds already sit inside
    # [J_SINGULAR_MIN, J_SINGULAR_MAX] the clamp is a no-op, so only the others pay for an SVD.
    safe = (fro2 <= J_SINGULAR_MAX ** 2) & (np.abs(_det3(J)) >= J_SINGULAR_MIN * fro2)
    if not safe.all():
        U, sv, Vt = np.linalg.svd(J[~safe])
        sv = np.clip(sv, J_SINGULAR_MIN, J_SINGULAR_MAX)
        J[~safe] = np.einsum("nij,nj,njk->nik", U, sv, Vt)
    return J


def transform_covariances(quats: np.ndarray, scales: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """New (quats wxyz, linear scales) with covariance J R S^2 R^T J^T.

    The eigen-decomposition of the symmetric covariance gives the same
    ellipsoid as an SVD of J R S at half the cost.
    """
    R = Rotation.from_quat(np.asarray(quats, np.float64), scalar_first=True).as_matrix()
    M = J @ (R * np.asarray(scales, np.float64)[:, None, :])  # J R S
    return quats_scales_of(M @ np.swapaxes(M, 1, 2))


def quats_scales_of(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(quats wxyz, linear scales) float32 of symmetric covariances (N,3,3)."""
    lam, U = np.linalg.eigh(np.asarray(cov, np.float64))  # covariance = U diag(lam) U^T
    flip = np.linalg.det(U) < 0
    U[flip, :, 2] *= -1.0  # a proper rotation spans the same ellipsoid
    q = Rotation.from_matrix(U).as_quat(scalar_first=True)
    return q.astype(np.float32), np.sqrt(np.maximum(lam, 0.0)).astype(np.float32)


def recolour_sh(sh: np.ndarray, rest_rgb: np.ndarray, new_rgb: np.ndarray) -> np.ndarray:
    """SH block (M,K,3) with base colour new_rgb and damped view-dependent bands."""
    out = np.array(sh, dtype=np.float32, copy=True)
    new_rgb = np.asarray(new_rgb, np.float32)
    delta = np.abs(new_rgb - rest_rgb)
    changed = delta > COLOR_CHANGED_EPS
    out[:, 0, :] = np.where(changed, (new_rgb - 0.5) / SH_C0, out[:, 0, :])
    if out.shape[1] > 1:
        out[:, 1:, :] *= band_gain(delta)[:, None, None]
    return out


def band_gain(delta: np.ndarray) -> np.ndarray:
    """(M,) float32: how much of the view-dependent SH bands a recoloured Gaussian keeps, from its per-channel
    colour change ``delta`` (M,3): 1 unchanged, 0 at a mean change of ``SH_DAMP_FULL_CHANGE`` or more."""
    gain = np.add(delta[:, 0], delta[:, 1], dtype=np.float32)  # the channel mean, without a 3-wide reduction
    gain += delta[:, 2]
    gain *= np.float32(-1.0 / (3.0 * SH_DAMP_FULL_CHANGE))
    gain += np.float32(1.0)
    return np.clip(gain, 0.0, 1.0, out=gain)


def _shared(a: np.ndarray) -> np.ndarray:
    """A read-only view: frames share unchanged arrays with the rest cloud without copying."""
    v = a.view()
    v.flags.writeable = False
    return v


def apply_frame(
    rest_cloud: GaussianCloud,
    mask: np.ndarray,
    frame_fields: dict,
    jacobians: np.ndarray | None = None,
    rest_rgb: np.ndarray | None = None,
) -> GaussianCloud:
    """One frame: ``rest_cloud`` with the selection's fields replaced.

    ``frame_fields`` holds any of "centers" (M,3), "colors" (M,3), "opacities" (M,)
    for the M selected Gaussians (missing = unchanged). ``jacobians`` (M,3,3),
    when given, transforms the selected covariances (after ``stabilise_jacobians``).
    Arrays the frame does not change are shared read-only with ``rest_cloud``.
    """
    idx = selection_index(mask, rest_cloud.n)
    J = stabilise_jacobians(jacobians) if jacobians is not None else None
    return frame_cloud(rest_cloud, idx, frame_fields, J, rest_rgb)


def changed_shapes(J: np.ndarray) -> np.ndarray | bool:
    """Which Gaussians a finished covariance map reshapes: near-identity maps (translations, up to
    finite-difference noise) keep the rest shape bit for bit. (M,) for per-Gaussian maps, a bool for one map."""
    if J.ndim == 2:
        return bool(np.abs(J - np.eye(3)).max() > J_IDENTITY_TOL)
    Jt = torch.from_numpy(np.asarray(J))  # torch: 0.05 -> 0.01 s at 500k
    return (Jt - torch.eye(3, dtype=Jt.dtype)).abs_().amax(dim=(1, 2)).gt(J_IDENTITY_TOL).numpy()


def dc_colours(sh: np.ndarray) -> np.ndarray:
    """(M,3) float32 C0 * dc + 0.5 of SH blocks (M,K,3): the view-independent colour, unclipped."""
    return np.multiply(sh[:, 0, :], np.float32(SH_C0), dtype=np.float32) + np.float32(0.5)


def render_colours(rest_dc: np.ndarray, rest_rgb: np.ndarray, new_rgb: np.ndarray):
    """The recolouring of ``recolour_sh`` as render inputs, without building SH blocks: (base colour (M,3),
    ``rest_dc`` (``dc_colours`` of the rest SH) where no channel changed, else the new colour; band gain (M,))."""
    # In place, float32 throughout: a frame of a 3M selection recoloured in 0.08 s, not 0.19.
    new_rgb = np.clip(np.asarray(new_rgb, np.float32), 0.0, 1.0)
    delta = np.subtract(new_rgb, rest_rgb, dtype=np.float32)
    np.abs(delta, out=delta)
    base = np.array(rest_dc, np.float32)
    np.copyto(base, new_rgb, where=delta > COLOR_CHANGED_EPS)
    return base, band_gain(delta)


def frame_cloud(rest_cloud: GaussianCloud, idx: np.ndarray, frame_fields: dict, J: np.ndarray | None,
                rest_rgb: np.ndarray | None = None) -> GaussianCloud:
    """``apply_frame`` with a finished covariance map: None, one (3,3) map, or (M,3,3) per Gaussian."""
    means, quats, scales = rest_cloud.means, rest_cloud.quats, rest_cloud.scales
    opac, sh = rest_cloud.opacities, rest_cloud.sh
    if "centers" in frame_fields:
        means = means.copy()
        means[idx] = frame_fields["centers"]
    if J is not None:
        moved = changed_shapes(J)
        if np.any(moved):
            sub = idx if J.ndim == 2 else idx[moved]
            q, s = transform_covariances(quats[sub], scales[sub], J if J.ndim == 2 else J[moved])
            quats, scales = quats.copy(), scales.copy()
            quats[sub], scales[sub] = q, s
    if "opacities" in frame_fields:
        opac = opac.copy()
        opac[idx] = np.clip(frame_fields["opacities"], 0.0, 1.0)
    if "colors" in frame_fields:
        if rest_rgb is None:
            rest_rgb = np.clip(SH_C0 * sh[idx, 0, :] + 0.5, 0.0, 1.0)
        sh = sh.copy()
        sh[idx] = recolour_sh(sh[idx], rest_rgb, np.clip(frame_fields["colors"], 0.0, 1.0))
    return GaussianCloud(
        means=means if means is not rest_cloud.means else _shared(means),
        quats=quats if quats is not rest_cloud.quats else _shared(quats),
        scales=scales if scales is not rest_cloud.scales else _shared(scales),
        opacities=opac if opac is not rest_cloud.opacities else _shared(opac),
        sh=sh if sh is not rest_cloud.sh else _shared(sh),
        extra={k: _shared(v) for k, v in rest_cloud.extra.items()},
    )


def _batches(times: Sequence[float], size: int) -> Iterable[list[float]]:
    times = [float(t) for t in times]
    for i in range(0, len(times), size):
        yield times[i : i + size]


def iter_frames(
    cloud: GaussianCloud,
    mask: np.ndarray,
    program,
    executor,
    times: Sequence[float],
    duration: float,
    seed: int,
    faithful: bool = True,
    batch: int = DEFAULT_BATCH,
) -> Iterator[GaussianCloud]:
    """Per-frame clouds for ``times`` (a generator: one batch of field results in memory at a time).

    ``cloud`` is the whole scene in the canonical frame, ``mask`` the selection.
    Raises whatever the executor raises (FieldFailure / FieldRefused).
    """
    from pvfx_mcp.animation.motion import Motion, RestPose

    rest = RestPose(cloud, mask)
    for ts in _batches(times, batch):
        motion = Motion(rest, program, executor, ts, duration, seed, faithful=faithful)
        for fields, J in zip(motion.frames, motion.covariance_maps()):
            yield frame_cloud(cloud, rest.idx, fields, J, rest_rgb=rest.rgb)
def animate_frames(
    cloud: GaussianCloud,
    mask: np.ndarray,
    program,
    executor,
    times: Sequence[float],
    duration: float,
    seed: int,
    faithful: bool = True,
) -> list[GaussianCloud]:
    """All frames as a list (see ``iter_frames`` for the streaming form)."""
    return list(iter_frames(cloud, mask, program, executor, times, duration, seed, faithful=faithful))

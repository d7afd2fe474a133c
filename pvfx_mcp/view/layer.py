"""Layers: sets of Gaussians drawn over the static scene in one frame.

A frame is the static scene (less the Gaussians some layer replaces) plus any
number of layers: the moved selection of an animation, later several tracks,
particles or generated Gaussians (ids beyond the scene's). A layer carries
render-ready values in the canonical frame: centres, either quats + scales or
full covariances, opacities, raw SH and optionally a recoloured base colour with
a gain on the view-dependent bands (the colour rule of
``pvfx_mcp.animation.apply``).
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass

import numpy as np
import torch

from pvfx_mcp.animation.apply import changed_shapes, render_colours
from pvfx_mcp.scene.model import GaussianCloud


@dataclass
class Layer:
    """M Gaussians of one frame. ``ids``: scene ids of the Gaussians they stand for (>= scene size: added)."""

    ids: np.ndarray  # (M,) int64
    means: np.ndarray  # (M, 3)
    opacities: np.ndarray  # (M,)
    sh: np.ndarray  # (M, K, 3) raw SH (same K as the scene)
    quats: np.ndarray | None = None  # (M, 4) w x y z, with scales
    scales: np.ndarray | None = None  # (M, 3) linear
    covars: np.ndarray | torch.Tensor | None = None  # (M, 3, 3) instead of quats + scales
    base_rgb: np.ndarray | None = None  # (M, 3) replaces C0 * dc + 0.5
    band_gain: np.ndarray | None = None  # (M,) scales the view-dependent SH bands
    replaces: bool = True  # the scene Gaussians ``ids`` are not drawn from the static scene
    pose: np.ndarray | None = None  # (4, 4) rigid: draw these (rest) Gaussians at R x + t

    @property
    def n(self) -> int:
        return int(len(self.ids))


def cloud_layer(cloud: GaussianCloud, ids: np.ndarray | None = None, replaces: bool = False) -> Layer:
    """A whole cloud as a layer (e.g. generated Gaussians added to a scene)."""
    ids = np.arange(cloud.n, dtype=np.int64) if ids is None else np.asarray(ids, np.int64)
    return Layer(ids, cloud.means, cloud.opacities, cloud.sh, cloud.quats, cloud.scales, replaces=replaces)


def _rest_factors(quats: np.ndarray, scales: np.ndarray) -> torch.Tensor:
    """(M,3,3) L = R(q) S, so that the rest covariance is L L^T."""
    q = torch.from_numpy(np.ascontiguousarray(quats, np.float32))
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    rot = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                       2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                       2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1).reshape(-1, 3, 3)
    return rot * torch.from_numpy(np.ascontiguousarray(scales, np.float32))[:, None, :]


# A rest pose's factors, shared by every frame of its motions (a RestPose lives for one sheet or export)
_FACTORS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_FACTORS_LOCK = threading.Lock()


def _factors_of(rest) -> torch.Tensor:
    """``_rest_factors`` of a ``motion.RestPose``'s Gaussians, made once per rest pose."""
    with _FACTORS_LOCK:
        L = _FACTORS.get(rest)
    if L is None:
        L = _rest_factors(rest.rest.quats, rest.rest.scales)
        with _FACTORS_LOCK:
            L = _FACTORS.setdefault(rest, L)
    return L


def mapped_covariances(quats: np.ndarray, scales: np.ndarray, J: np.ndarray | torch.Tensor,
                       factors: torch.Tensor | None = None) -> torch.Tensor:
    """(M,3,3) J R S S R^T J^T for one (3,3) map or per-Gaussian (M,3,3) maps, float32; ``factors``: the
    Gaussians' ``_rest_factors`` where the caller has them."""
    L = _rest_factors(quats, scales) if factors is None else factors
    Jt = J.to(torch.float32) if isinstance(J, torch.Tensor) else torch.from_numpy(np.asarray(J, np.float32))
    if Jt.dim() == 2:
        # One map: (J L) for every Gaussian is one (3 x 3) @ (3 x 3M) product.
        JL = (Jt @ L.permute(1, 0, 2).reshape(3, -1)).reshape(3, -1, 3).permute(1, 0, 2)
    else:
        JL = torch.einsum("nik,nkj->nij", Jt, L)
    return JL @ JL.transpose(1, 2)


def rigid_pose(fit) -> np.ndarray | None:
    """A 4x4 pose for an affine fit that is a rotation + translation (to float32 rounding), else None."""
    if fit is None or not fit.fits:
        return None
    A = fit.A
    if not np.allclose(A @ A.T, np.eye(3), atol=1e-5) or np.linalg.det(A) <= 0:
        return None
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = A, fit.b
    return pose


def moved_layer(rest, fields: dict, J: np.ndarray | None, fit=None) -> Layer:
    """The selection of ``rest`` (an ``animation.motion.RestPose``) in one frame of its motion.

    ``fit``: the frame's ``motion.AffineFit`` when one affine map moves the whole selection; a rigid one
    is drawn as the rest pose placed by a pose (exact, and no covariance to build).
    """
    r = rest.rest
    opac = np.clip(fields["opacities"], 0.0, 1.0).astype(np.float32) if "opacities" in fields else r.opacities
    base = gain = None
    if "colors" in fields:
        base, gain = render_colours(rest.dc_rgb, rest.rgb, fields["colors"])
    pose = rigid_pose(fit) if J is not None and J.ndim == 2 else None
    if pose is not None:
        return Layer(rest.idx.astype(np.int64, copy=False), r.means, opac, r.sh, r.quats, r.scales, base_rgb=base,
                     band_gain=gain, pose=pose)
    means = np.asarray(fields["centers"], np.float32) if "centers" in fields else r.means
    layer = Layer(rest.idx.astype(np.int64, copy=False), means, opac, r.sh, base_rgb=base, band_gain=gain)
    changed = changed_shapes(J) if J is not None else False
    if np.any(changed):
        if J.ndim == 3:  # near-identity maps keep the rest shape exactly, as in apply.frame_cloud
            J = torch.from_numpy(np.array(J, np.float32))  # a copy: J is the motion's cached map
            kept = torch.from_numpy(~changed)
            if bool(kept.any()):
                J[kept] = torch.eye(3)
        layer.covars = mapped_covariances(r.quats, r.scales, J, factors=_factors_of(rest))
    else:
        layer.quats, layer.scales = r.quats, r.scales
    return layer

"""A hypothesis's motion at several times: the field results and each frame's covariance map.

Work shared by every view and frame of a render:

- ``RestPose``: the selection's field inputs (read-only, so the executor reuses
  its input segment), the finite-difference step and, when needed, the rest
  neighbours of the tear test; one per selection, for all hypotheses.
- ``Motion``: one executor round trip evaluates every field at every time.
  The covariance map (see ``pvfx_mcp.animation.apply``) then costs as little
  as the motion allows:
  * no ``centers`` field, or a translation: no map (rest shapes);
  * one affine map x -> A x + b for the whole selection (a spin, a sway about a
    pivot, a squash, a shear): the centres fit it to float32 rounding and one
    more round trip, the derivative along a generic direction u, agrees with A u
    at every Gaussian (a field that reads ``ctx.xyz`` instead of ``xyz`` has a
    derivative of 0 and fails this, as it should). Then J = A for everyone: no
    per-Gaussian Jacobian, no tear test (an affine motion tears nothing);
  * otherwise the full Jacobian from two more directional derivatives (all
    three in one round trip each, for all times), the guards and the tear
    blend (``apply.stabilise_jacobians``, ``apply.coherence_weights``).
The per-Gaussian maps equal those of the axis-aligned forward differences
``apply`` documents, with the same step, along a rotated basis.
"""

from __future__ import annotations

import hashlib
import threading
import weakref
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch

from pvfx_mcp.scene.model import GaussianCloud

from .apply import (
    J_IDENTITY_TOL as IDENTITY_TOL,
    _offsets,
    blend_to_identity,
    coherence_weights,
    fd_step,
    frozen_inputs,
    rest_neighbours,
    selection_index,
    stabilise_jacobians,
)

# A generic unit direction (no axis, no diagonal) and two more completing an orthonormal basis.
_U = np.array([0.6, -0.48, 0.64])
_BASIS = np.linalg.qr(np.stack([_U, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]], axis=1))[0]
_BASIS[:, 0] *= np.sign(_BASIS[:, 0] @ _U)
# Centres within this many float32 ulps of the fitted affine map count as following it.
AFFINE_ULPS = 64
# Directional derivatives within this of A u count as agreeing (finite-difference noise is ~1e-4).
AFFINE_DERIVATIVE_TOL = 2e-3
# Rest neighbours of the last few selections (a k-d tree over 3M centres takes seconds).
_NEIGHBOURS: OrderedDict = OrderedDict()
_NEIGHBOURS_LOCK = threading.Lock()
_NEIGHBOURS_KEPT = 4


class RestPose:
    """The selection at rest: the fields' inputs and what every hypothesis shares."""

    def __init__(self, cloud: GaussianCloud, mask):
        self.idx = selection_index(mask, cloud.n)
        self.cloud = cloud
        # Everything selected: the scene's own arrays (never changed in place), not a copy (3M: 0.45 GB),
        # so the scene's kept covariances serve the rigidly moved selection too.
        every = self.idx.size == cloud.n and np.array_equal(self.idx, np.arange(cloud.n))
        self.rest = cloud if every else cloud.subset(self.idx)
        self.xyz, self.rgb, self.alpha = frozen_inputs(self.rest)
        self.h = fd_step(self.xyz)

    @property
    def n(self) -> int:
        return int(self.idx.size)

    @cached_property
    def neighbours(self) -> np.ndarray | None:
        """Each rest centre's nearest neighbours (the tear test), kept across calls for the same selection."""
        key = (id(self.cloud), self.cloud.n, hashlib.blake2b(self.idx.tobytes(), digest_size=16).hexdigest())
        with _NEIGHBOURS_LOCK:
            hit = _NEIGHBOURS.get(key)
            if hit is not None and hit[0]() is self.cloud:
                _NEIGHBOURS.move_to_end(key)
                return hit[1]
        nbr = rest_neighbours(self.xyz.astype(np.float64))
        with _NEIGHBOURS_LOCK:
            _NEIGHBOURS[key] = (weakref.ref(self.cloud), nbr)
            while len(_NEIGHBOURS) > _NEIGHBOURS_KEPT:
                _NEIGHBOURS.popitem(last=False)
        return nbr

    @cached_property
    def centred(self) -> "CentredRest":
        return CentredRest.of(self.xyz)

    @cached_property
    def neighbour_offsets(self) -> list[np.ndarray] | None:
        nbr = self.neighbours
        return None if nbr is None else _offsets(self.xyz, nbr)

    def displaced(self, direction: np.ndarray) -> np.ndarray:
        """The rest centres moved by h along ``direction`` (read-only: the executor may reuse it)."""
        out = (self.xyz.astype(np.float64) + self.h * direction).astype(np.float32)
        out.setflags(write=False)
        return out


@dataclass
class AffineFit:
    A: np.ndarray  # (3, 3)
    b: np.ndarray  # (3,)
    fits: bool  # every centre within AFFINE_ULPS of A x + b


@dataclass
class CentredRest:
    """What every affine fit from one rest pose shares (computed once, not once per frame)."""

    cx: np.ndarray  # (3,) mean
    xc: np.ndarray  # (M, 3) float64 centred
    cov: np.ndarray  # (3, 3)
    xmax: float
    usable: bool  # enough points, not flat

    @staticmethod
    def of(rest_xyz: np.ndarray) -> "CentredRest":
        x = rest_xyz.astype(np.float64)
        cx = x.mean(axis=0) if len(x) else np.zeros(3)
        xc = x - cx
        cov = xc.T @ xc
        usable = len(x) >= 4 and np.linalg.cond(cov) <= 1e10
        return CentredRest(cx, xc, cov, float(np.abs(x).max()) if len(x) else 0.0, bool(usable))


def fit_affine(rest_xyz: np.ndarray, moved: np.ndarray, centred: CentredRest | None = None) -> AffineFit:
    """Least-squares x -> A x + b from the rest centres to ``moved``, and whether it is exact (to rounding).
    ``centred``: ``CentredRest.of(rest_xyz)``, shared by every frame of a motion."""
    c = centred or CentredRest.of(rest_xyz)
    if not c.usable:  # flat or tiny selection: no reliable fit
        return AffineFit(np.eye(3), np.zeros(3), False)
    # torch: one pass per step over millions of centres, where numpy's axis reductions make several
    y = torch.from_numpy(np.ascontiguousarray(moved, np.float64))
    cy = y.mean(dim=0).numpy()
    # xc is centred, so xc^T (y - cy) = xc^T y: the fit needs no centred copy of y
    A = np.linalg.solve(c.cov, c.xc.T @ y.numpy()).T
    b = cy - A @ c.cx
    tol = AFFINE_ULPS * np.finfo(np.float32).eps * max(float(y.abs().max()), c.xmax, 1e-30)
    # (y - cy) - xc A^T, in one fused product
    residual = torch.addmm(y - torch.from_numpy(cy), torch.from_numpy(c.xc), torch.from_numpy(A.T.copy()), alpha=-1.0)
    err = float(residual.abs_().max())
    return AffineFit(A, b, bool(err <= tol))


class Motion:
    """The fields of one program at ``times`` on a ``RestPose``; covariance maps on demand."""

    def __init__(self, rest: RestPose, program, executor, times: Sequence[float], duration: float, seed: int,
                 faithful: bool = True, ctx_extra: dict | None = None):
        self.rest = rest
        self.program = program
        self.executor = executor
        self.times = [float(t) for t in times]
        self.duration = float(duration)
        self.seed = int(seed)
        self.faithful = faithful
        self.ctx_extra = ctx_extra or None  # the track's own ctx fields (other tracks' paths), on top of the scope's
        self.frames: list[dict] = executor.evaluate(program, rest.xyz, rest.rgb, rest.alpha, self.times,
                                                    self.duration, self.seed,
                                                    functions=program.functions,
                                                    ctx_extra=self.ctx_extra) if self.times else []
        self._maps: list | None = None
        self.kinds: list[str] = []  # per frame: "rest", "affine" or "per-gaussian"
        self.fits: list[AffineFit | None] = [None] * len(self.frames)  # per frame, where "affine"

    def _derivatives(self, direction: np.ndarray, frames: list[int]) -> list[np.ndarray]:
        """(f(x + h d) - f(x)) / h at the rest centres for the given frames, ctx at rest (one round trip)."""
        ts = [self.times[i] for i in frames]
        shifted = self.rest.displaced(direction)
        out = self.executor.evaluate(self.program, shifted, self.rest.rgb, self.rest.alpha, ts, self.duration,
                                     self.seed, functions=["centers"], ctx_xyz=self.rest.xyz,
                                     ctx_extra=self.ctx_extra)
        res = []
        for i, f in zip(frames, out):
            base = np.asarray(self.frames[i]["centers"], np.float64)
            res.append((np.asarray(f.get("centers", base), np.float64) - base) / self.rest.h)
        return res

    def covariance_maps(self) -> list[np.ndarray | None]:
        """Per frame: None (rest shapes), a (3,3) map for every Gaussian, or (M,3,3) per Gaussian,
        stabilised and blended to identity where the motion tears."""
        if self._maps is not None:
            return self._maps
        n = len(self.frames)
        maps: list = [None] * n
        kinds = ["rest"] * n
        moving = [i for i, f in enumerate(self.frames) if "centers" in f]
        if not self.faithful or self.rest.n == 0 or not moving:
            self._maps, self.kinds = maps, kinds
            return maps
        centred = self.rest.centred
        fits = {i: fit_affine(self.rest.xyz, self.frames[i]["centers"], centred) for i in moving}
        du = dict(zip(moving, self._derivatives(_BASIS[:, 0], moving)))
        general = []
        for i in moving:
            fit = fits[i]
            if fit.fits and np.abs(du[i] - fit.A @ _BASIS[:, 0]).max() <= AFFINE_DERIVATIVE_TOL:
                A = stabilise_jacobians(fit.A[None])[0]
                if np.abs(A - np.eye(3)).max() > IDENTITY_TOL:
                    maps[i], kinds[i] = A, "affine"
                    self.fits[i] = fit
            else:
                general.append(i)
        if general:
            dv = self._derivatives(_BASIS[:, 1], general)
            dw = self._derivatives(_BASIS[:, 2], general)
            nbr = self.rest.neighbours
            for k, i in enumerate(general):
                J = np.stack([du[i], dv[k], dw[k]], axis=2) @ _BASIS.T  # J @ basis = the derivatives
                if nbr is not None:
                    base = np.asarray(self.frames[i]["centers"], np.float64)
                    J = blend_to_identity(J, coherence_weights(J, self.rest.xyz, base, nbr,
                                                               self.rest.neighbour_offsets))
                maps[i], kinds[i] = stabilise_jacobians(J), "per-gaussian"
        self._maps, self.kinds = maps, kinds
        return maps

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
    pivot, a squash, a shear): solved on a spread sample of the centres, every
    centre follows it to float32 rounding and the derivative along a generic
    direction u agrees with A u (a field that reads ``ctx.xyz`` instead of
    ``xyz`` has a derivative of 0 and fails this, as it should). The derivative
    is checked on the fit's sample alone, ctx reporting the whole selection's
    bounds: a 65k-point round trip instead of a second whole one (3M: 0.5 s).
    Then J = A for everyone: no per-Gaussian Jacobian, no tear test (an affine
    motion tears nothing);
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
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import torch

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.executor.budget import FieldBudgetExceeded
from pvfx_mcp.executor.namespace import context_bounds
from pvfx_mcp.executor.outcomes import FieldFailure
from pvfx_mcp.scene.model import GaussianCloud

from .apply import (
    J_IDENTITY_TOL as IDENTITY_TOL,
    _offsets,
    blend_to_identity,
    coherence_weights,
    dc_colours,
    fd_step,
    frozen_inputs,
    jacobians_from_differences,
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
# Centres the affine map is solved on (spread over the selection); every centre is checked against it.
FIT_SAMPLE = 65_536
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
        self._displaced: dict[tuple, np.ndarray] = {}
        self._displaced_lock = threading.Lock()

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
    def dc_rgb(self) -> np.ndarray:
        """The rest colour before clipping (``apply.dc_colours``): what a recoloured frame keeps unchanged."""
        return dc_colours(self.rest.sh)

    @cached_property
    def centred(self) -> "CentredRest":
        return CentredRest.of(self.xyz)

    @cached_property
    def neighbour_offsets(self) -> list[np.ndarray] | None:
        nbr = self.neighbours
        return None if nbr is None else _offsets(self.xyz, nbr)

    @cached_property
    def sample(self) -> "RestSample | None":
        """The fit's spread sample of the selection as field inputs (None: the fit uses every centre)."""
        pick = self.centred.pick
        return None if pick is None else RestSample.of(self, pick)

    def displaced(self, direction: np.ndarray) -> np.ndarray:
        """The rest centres moved by h along ``direction`` (read-only: the executor may reuse it), made once
        per direction for every hypothesis of the pose."""
        key = tuple(float(v) for v in direction)
        with self._displaced_lock:
            out = self._displaced.get(key)
            if out is None:
                out = self._displaced[key] = _displace(self.xyz, self.h, direction)
            return out


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _displace(xyz: np.ndarray, h: float, direction: np.ndarray) -> np.ndarray:
    """``xyz`` moved by h along ``direction`` (summed in float64), read-only float32."""
    return _read_only((xyz.astype(np.float64) + h * direction).astype(np.float32))


@dataclass
class RestSample:
    """Some of a selection's rest centres as the fields' inputs, ctx reporting the whole selection's bounds:
    a field that reads only its own point's values gives there what it gives on the whole selection."""

    pick: np.ndarray
    xyz: np.ndarray  # read-only float32, like the rest pose's (the executor reuses its input segment)
    rgb: np.ndarray
    alpha: np.ndarray
    bounds: dict  # the whole selection's ctx bounds
    h: float  # the whole selection's step
    _displaced: dict = field(default_factory=dict)

    @staticmethod
    def of(rest: "RestPose", pick: np.ndarray) -> "RestSample":
        return RestSample(pick, _read_only(rest.xyz[pick]), _read_only(rest.rgb[pick]),
                          _read_only(rest.alpha[pick]), context_bounds(rest.xyz), rest.h)

    def displaced(self, direction: np.ndarray) -> np.ndarray:
        key = tuple(float(v) for v in direction)
        out = self._displaced.get(key)  # a race makes it twice, the same
        if out is None:
            out = self._displaced[key] = _displace(self.xyz, self.h, direction)
        return out


@dataclass
class AffineFit:
    A: np.ndarray  # (3, 3)
    b: np.ndarray  # (3,)
    fits: bool  # every centre within AFFINE_ULPS of A x + b


@dataclass
class CentredRest:
    """What every affine fit from one rest pose shares (computed once, not once per frame): the fitting
    sample of the rest centres, centred, and its scatter."""

    pick: np.ndarray | None  # the rest centres the fit is solved on (None: all of them)
    cx: np.ndarray  # (3,) their mean
    xc: np.ndarray  # (S, 3) float64, centred
    cov: np.ndarray  # (3, 3)
    xmax: float  # the largest coordinate of any rest centre
    usable: bool  # enough points, not flat

    @staticmethod
    def of(rest_xyz: np.ndarray) -> "CentredRest":
        n = len(rest_xyz)
        pick = None if n <= FIT_SAMPLE else np.linspace(0, n - 1, FIT_SAMPLE).round().astype(np.int64)
        x = np.asarray(rest_xyz if pick is None else rest_xyz[pick], np.float64)
        cx = x.mean(axis=0) if len(x) else np.zeros(3)
        xc = x - cx
        cov = xc.T @ xc
        usable = len(x) >= 4 and np.linalg.cond(cov) <= 1e10
        xmax = float(max(rest_xyz.max(), -rest_xyz.min())) if n else 0.0  # no |x| copy of millions of centres
        return CentredRest(pick, cx, xc, cov, xmax, bool(usable))


def fit_affine(rest_xyz: np.ndarray, moved: np.ndarray, centred: CentredRest | None = None,
               scratch: np.ndarray | None = None) -> AffineFit:
    """Least-squares x -> A x + b from the rest centres to ``moved``, and whether it is exact (to rounding).
    ``centred``: ``CentredRest.of(rest_xyz)``, shared by every frame of a motion; ``scratch``: a float32
    array shaped like ``rest_xyz`` the check may overwrite (one for all frames: a fresh 36 MB array per
    frame at 3M costs more in page faults than the sums).

    The map is solved on a spread sample of the centres (all of them up to ``FIT_SAMPLE``) and then checked
    at every centre: an affine motion is fixed by any four points off a plane, and one that is not affine
    fails the check wherever it departs, sampled or not."""
    c = centred or CentredRest.of(rest_xyz)
    if not c.usable:  # flat or tiny selection: no reliable fit
        return AffineFit(np.eye(3), np.zeros(3), False)
    ys = np.asarray(moved if c.pick is None else moved[c.pick], np.float64)
    cy = ys.mean(axis=0)
    # xc is centred, so xc^T (y - cy) = xc^T y: the fit needs no centred copy of y
    A = np.linalg.solve(c.cov, c.xc.T @ ys).T
    b = cy - A @ c.cx
    # the check, in float32 over every centre: float32 rounding of x A^T + b is a few ulps of the
    # coordinates, far inside the tolerance (the product in numpy: the rest centres are read-only)
    y = torch.from_numpy(np.ascontiguousarray(moved, np.float32))
    y_lo, y_hi = torch.aminmax(y)
    tol = AFFINE_ULPS * np.finfo(np.float32).eps * max(float(y_hi), -float(y_lo), c.xmax, 1e-30)
    residual = torch.from_numpy(np.matmul(np.asarray(rest_xyz, np.float32), A.T.astype(np.float32), out=scratch))
    residual.add_(torch.from_numpy(b.astype(np.float32))).sub_(y)
    r_lo, r_hi = torch.aminmax(residual)  # max |r| in one pass, no |r| written
    return AffineFit(A, b, bool(max(float(r_hi), -float(r_lo)) <= tol))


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

    def _shifted(self, direction: np.ndarray, frames: list[int]) -> list[np.ndarray]:
        """f(x + h d) at the rest centres for the given frames, ctx at rest (one round trip)."""
        ts = [self.times[i] for i in frames]
        shifted = self.rest.displaced(direction)
        out = self.executor.evaluate(self.program, shifted, self.rest.rgb, self.rest.alpha, ts, self.duration,
                                     self.seed, functions=["centers"], ctx_xyz=self.rest.xyz,
                                     ctx_extra=self.ctx_extra)
        return [f.get("centers", self.frames[i]["centers"]) for i, f in zip(frames, out)]

    def _shifted_sample(self, direction: np.ndarray, frames: list[int]) -> list[np.ndarray] | None:
        """f(x + h d) on the rest sample for the given frames (one small round trip); None where the field
        does not run on a sample (it makes arrays of the selection's size, say): the caller checks every centre."""
        sample = self.rest.sample
        try:
            out = self.executor.evaluate(self.program, sample.displaced(direction), sample.rgb, sample.alpha,
                                         [self.times[i] for i in frames], self.duration, self.seed,
                                         functions=["centers"], ctx_xyz=sample.xyz, ctx_extra=self.ctx_extra,
                                         ctx_bounds=sample.bounds)
        except FieldBudgetExceeded:
            raise
        except (FieldFailure, InvalidArgument):
            return None
        return [f["centers"] for f in out]

    def _follows(self, shifted: np.ndarray, i: int, expected: np.ndarray, pick: np.ndarray | None = None) -> bool:
        """Whether frame i's derivative along the shifted direction is ``expected`` (A d) at every Gaussian
        (at ``pick``'s, for a shifted sample). In float32 torch: both centres are float32, so their difference
        is exact where they are close (as they are, h apart) and the one rounding of the division is far
        below the tolerance; no float64 copies of millions of centres."""
        base = np.asarray(self.frames[i]["centers"])
        d = torch.from_numpy(np.asarray(shifted)).sub(torch.from_numpy(base if pick is None else base[pick]))
        d = d.div_(self.rest.h).sub_(torch.from_numpy(np.asarray(expected, np.float32)))
        return bool(d.abs_().max() <= AFFINE_DERIVATIVE_TOL)

    def _affine_frames(self, candidates: list[int], fits: dict) -> tuple[set[int], dict]:
        """Which candidate frames (their centres fit an affine map) have the map's derivative along u, and
        f(x + h u) at every centre for the frames where it was computed on the way (no sample)."""
        u = _BASIS[:, 0]
        sample = self.rest.sample
        if candidates and sample is not None:
            shifted = self._shifted_sample(u, candidates)
            if shifted is not None:
                return {i for i, s in zip(candidates, shifted)
                        if self._follows(s, i, fits[i].A @ u, sample.pick)}, {}
        full = dict(zip(candidates, self._shifted(u, candidates))) if candidates else {}
        return {i for i in candidates if self._follows(full[i], i, fits[i].A @ u)}, full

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
        scratch = np.empty((self.rest.n, 3), np.float32)
        fits = {i: fit_affine(self.rest.xyz, self.frames[i]["centers"], centred, scratch) for i in moving}
        del scratch
        affine, shifted_u = self._affine_frames([i for i in moving if fits[i].fits], fits)
        for i in sorted(affine):
            A = stabilise_jacobians(fits[i].A[None])[0]
            if np.abs(A - np.eye(3)).max() > IDENTITY_TOL:
                maps[i], kinds[i] = A, "affine"
                self.fits[i] = fits[i]
        general = [i for i in moving if i not in affine]
        if general:
            missing = [i for i in general if i not in shifted_u]
            if missing:
                shifted_u.update(zip(missing, self._shifted(_BASIS[:, 0], missing)))
            shifted_v = self._shifted(_BASIS[:, 1], general)
            shifted_w = self._shifted(_BASIS[:, 2], general)
            nbr = self.rest.neighbours
            for k, i in enumerate(general):
                base = np.asarray(self.frames[i]["centers"], np.float64)
                # the derivatives along the basis, in float64, turned back to the axes
                J = jacobians_from_differences(base, (shifted_u[i], shifted_v[k], shifted_w[k]), self.rest.h,
                                               basis=_BASIS)
                if nbr is not None:
                    J = blend_to_identity(J, coherence_weights(J, self.rest.xyz, base, nbr,
                                                               self.rest.neighbour_offsets))
                maps[i], kinds[i] = stabilise_jacobians(J), "per-gaussian"
        self._maps, self.kinds = maps, kinds
        return maps

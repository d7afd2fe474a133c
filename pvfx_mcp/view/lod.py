"""Level of detail for previews: unseen Gaussians left out, or small ones merged, error measured.

At preview sizes a large scene has many Gaussians per pixel, and most add
nothing one can see. Two simplifications, tried in this order:

Leaving out (``PrunePlan``): every full render of the scene records what each
Gaussian added to it (``view.visibility``); a Gaussian that added under
``tau`` pixels to every image so far (hidden inside or behind the surface, or
faint), in this sheet's pixels, is left out, static or moving. Nothing moves
or changes shape, so what is drawn is drawn exactly.

Merging (``LodPlan``): for a sheet, the
cell is a cube of ``level`` pixels at the nearest depth any of its views sees
(so it is at most that on screen); Gaussians no larger than a cell that share one
are merged by moment matching, weighted by opacity: the mean, the covariance
(members' own plus their spread), SH (and a recoloured base colour), and the
union opacity 1 - prod(1 - o). Larger Gaussians and lone ones are kept as they
are. The moving selection is grouped at rest and merged again every frame from
its moved values (a rigidly moved one: merged once, then placed by its pose,
which commutes with moment matching).

Every plan is checked before use: the first and the last time of the first
hypothesis are rendered in full and simplified through every view of the sheet
(the full renders are those cells of the sheet; the last one shows what the
motion has uncovered), the coarsest plan whose worst PSNR is at least
``MIN_PSNR_DB`` is kept, and the result says what was simplified and the error
measured. No plan passes: no simplification. Exports and final renders never
come here.
"""

from __future__ import annotations

import hashlib
import threading
import weakref
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from pvfx_mcp.animation.apply import quats_scales_of
from pvfx_mcp.animation.sampling import subsample_index
from pvfx_mcp.renderer.timing import stage
from pvfx_mcp.scene.model import GaussianCloud

from . import visibility
from .canvas import SceneView
from .layer import Layer, _rest_factors
from .merging import concat, group, kept_of, merge, merge_appearance
from .parallel import render_each

MIN_PSNR_DB = 35.0
LEVELS = (1.0, 0.7, 0.5)  # cell sizes in pixels, coarsest first
# Left out below this many pixels in every image so far, coarsest first. On a 3M capture at 256 px, what
# three overview views saw: 0.003 px leaves out 60% at >= 35.6 dB over a 20-degree sway; 0.01 px 79% at 32 dB.
PRUNE_PX = (0.01, 0.003)
MIN_GAIN = 0.8  # a level that keeps more than this fraction of the Gaussians is not worth it
_PLANS: OrderedDict = OrderedDict()
_PLANS_LOCK = threading.Lock()
_PLANS_KEPT = 2
_MEMO_KEPT = 12  # a posed frame's five rest arrays, and the per-frame ones passing through


class LodPlan:
    """One sheet's simplification: the static scene merged once, the moving selection per frame."""

    def __init__(self, sv: SceneView, rest, cell: float, level: float):
        # Holds no rest pose, as ``PrunePlan``: only the rest opacities a posed selection is merged with.
        self.sv, self.cell, self.level = sv, cell, level
        self.idx, self._rest_opacities = rest.idx, rest.rest.opacities
        cloud = sv.cloud
        hidden = np.zeros(cloud.n, bool)
        hidden[rest.idx] = True
        static_rows = np.flatnonzero(~hidden)
        with stage("lod"):
            st = cloud.subset(static_rows)
            gs = group(st.means, st.scales, cell)
            merged = merge(gs, st.means, st.opacities, st.sh, st.quats, st.scales)
            quats, scales = quats_scales_of(merged["covars"].double().numpy())
            keep = gs.keep.numpy()
            # The simplified static scene is a scene of its own: its passes are cached per camera.
            simple = GaussianCloud(np.concatenate([st.means[keep], merged["means"].numpy()]),
                                   np.concatenate([st.quats[keep], quats]), np.concatenate([st.scales[keep], scales]),
                                   np.concatenate([st.opacities[keep], merged["opacities"].numpy()]).astype(np.float32),
                                   np.concatenate([st.sh[keep], merged["sh"].numpy()]).astype(np.float32))
            self.static_view = SceneView(simple, sv.sh_dir_transform)
            self.static_cloud_n, self.static_drawn = st.n, gs.drawn
            r = rest.rest
            self.moving_groups = group(r.means, r.scales, cell)
            self._rest_merge = None
        self.moving_n = rest.n
        self.psnr_db: float | None = None
        self.measured_on = ""
        self.tried: list = []  # every candidate checked, this one last

    def layer(self, layer: Layer) -> Layer:
        """The simplified moving layer of one frame (``layer``: ``view.moved_layer`` of the full selection)."""
        g = self.moving_groups
        with stage("lod"):
            if layer.pose is not None:
                return self._posed(layer)
            m = merge(g, layer.means, layer.opacities, layer.sh, layer.quats, layer.scales, layer.covars,
                      layer.base_rgb, layer.band_gain)
            if layer.covars is not None:
                kept_cov = kept_of(g, layer.covars).float()
            else:
                L = _rest_factors(np.asarray(layer.quats)[g.keep.numpy()], np.asarray(layer.scales)[g.keep.numpy()])
                kept_cov = L @ L.transpose(1, 2)
            return Layer(self._ids(layer), concat(kept_of(g, layer.means), m["means"]).numpy(),
                         concat(kept_of(g, layer.opacities), m["opacities"]).numpy(),
                         concat(kept_of(g, layer.sh), m["sh"]).numpy(), covars=torch.cat([kept_cov, m["covars"]]),
                         base_rgb=self._appearance(layer.base_rgb, m.get("base_rgb")),
                         band_gain=self._appearance(layer.band_gain, m.get("band_gain")), replaces=False)

    def _ids(self, layer: Layer) -> np.ndarray:
        g = self.moving_groups
        return np.concatenate([np.asarray(layer.ids)[g.keep.numpy()],
                               np.full(g.n_groups, -1, np.int64)])  # merged groups name no scene Gaussian

    def _appearance(self, full, merged):
        if full is None:
            return None
        return concat(kept_of(self.moving_groups, full), merged).numpy()

    def _posed(self, layer: Layer) -> Layer:
        """A rigidly moved selection: its geometry merged once at rest, the pose places it; only what the
        fields change per frame (opacity, colour) is merged again."""
        g = self.moving_groups
        if self._rest_merge is None:
            m = merge(g, layer.means, self._rest_opacities, layer.sh, layer.quats, layer.scales)
            L = _rest_factors(np.asarray(layer.quats)[g.keep.numpy()], np.asarray(layer.scales)[g.keep.numpy()])
            self._rest_merge = Layer(self._ids(layer), concat(kept_of(g, layer.means), m["means"]).numpy(),
                                     concat(kept_of(g, self._rest_opacities), m["opacities"]).numpy(),
                                     concat(kept_of(g, layer.sh), m["sh"]).numpy(),
                                     covars=torch.cat([L @ L.transpose(1, 2), m["covars"]]), replaces=False)
        rest = self._rest_merge
        out = Layer(rest.ids, rest.means, rest.opacities, rest.sh, covars=rest.covars, replaces=False, pose=layer.pose)
        if layer.base_rgb is not None or layer.band_gain is not None or layer.opacities is not self._rest_opacities:
            per = merge_appearance(g, layer.opacities, layer.base_rgb, layer.band_gain)
            out.opacities = concat(kept_of(g, layer.opacities), per["opacities"]).numpy()
            out.base_rgb = self._appearance(layer.base_rgb, per.get("base_rgb"))
            out.band_gain = self._appearance(layer.band_gain, per.get("band_gain"))
        return out

    def image(self, camera, layer: Layer, extra: Sequence[Layer] = ()) -> np.ndarray:
        """``layer`` simplified over the simplified static scene; ``extra`` (added Gaussians: particles)
        drawn in full with them."""
        return self.static_view.image(camera, [self.layer(layer), *extra])

    def drawn(self) -> int:
        return self.static_drawn + self.moving_groups.drawn

    def report(self) -> dict:
        n = self.static_cloud_n + self.moving_n
        return {"gaussians": int(n), "drawn": int(self.drawn()), "cell_px": self.level,
                "what": f"Gaussians at most {self.level:g} px across merged per {self.level:g}-px cell "
                        "(moment matched: mean, covariance, SH, union opacity)",
                "psnr_db": None if self.psnr_db is None else round(self.psnr_db, 1),
                "measured_on": self.measured_on, "tried": self.tried, "threshold_db": MIN_PSNR_DB}


class PrunePlan:
    """One sheet's leaving out: the Gaussians ``keep`` (scene ids, bool) are drawn, static or moving, as
    they are; the rest are not."""

    def __init__(self, sv: SceneView, rest, keep: np.ndarray, tau_px: float, seen_renders: int):
        # Holds no rest pose: a cached plan outlives the sheet that made it (3M: the pose is 0.7 GB).
        self.sv, self.idx, self.tau_px, self.seen_renders = sv, rest.idx, tau_px, seen_renders
        cloud = sv.cloud
        static = keep.copy()
        static[rest.idx] = False
        with stage("lod"):
            self.static_view = SceneView(cloud.subset(np.flatnonzero(static)), sv.sh_dir_transform,
                                         record_seen=False)
        self.rows = np.flatnonzero(keep[rest.idx])  # the moving selection's rows that are drawn
        self._rows_t = torch.from_numpy(self.rows)
        self.static_drawn = int(static.sum())
        # Arrays cut lately, by identity: a posed selection draws the same rest arrays every frame, and the
        # cut ones keep their world covariances cached (``canvas.cov6_of``) while they live.
        self._memo: OrderedDict = OrderedDict()
        self._last: dict = {}  # the last few frames' layers, cut
        self._lock = threading.Lock()
        self.psnr_db: float | None = None
        self.measured_on = ""
        self.tried: list = []  # every candidate checked, this one last

    def _take(self, arr):
        if arr is None:
            return None
        with self._lock:
            hit = self._memo.get(id(arr))
            if hit is not None and hit[0]() is arr:
                self._memo.move_to_end(id(arr))
                return hit[1]
        out = arr.index_select(0, self._rows_t) if isinstance(arr, torch.Tensor) else np.asarray(arr)[self.rows]
        with self._lock:
            self._memo[id(arr)] = (weakref.ref(arr), out)
            while len(self._memo) > _MEMO_KEPT:
                self._memo.popitem(last=False)
        return out

    def layer(self, layer: Layer) -> Layer:
        """The moving layer of one frame less what is left out (``layer``: ``view.moved_layer``)."""
        with self._lock:  # a frame's views share its layer: cut it once
            hit = self._last.get(id(layer))
            if hit is not None and hit[0]() is layer:
                return hit[1]
        with stage("lod"):
            t = self._take
            out = Layer(np.asarray(layer.ids)[self.rows], t(layer.means), t(layer.opacities), t(layer.sh),
                        t(layer.quats), t(layer.scales), t(layer.covars), t(layer.base_rgb), t(layer.band_gain),
                        replaces=False, pose=layer.pose)
        with self._lock:
            self._last[id(layer)] = (weakref.ref(layer), out)
            while len(self._last) > 4:
                self._last.pop(next(iter(self._last)))
        return out

    def image(self, camera, layer: Layer, extra: Sequence[Layer] = ()) -> np.ndarray:
        return self.static_view.image(camera, [self.layer(layer), *extra])

    def drawn(self) -> int:
        return self.static_drawn + int(self.rows.size)

    def report(self) -> dict:
        total = int(self.sv.cloud.n)
        return {"gaussians": total, "drawn": int(self.drawn()), "left_out_px": self.tau_px,
                "what": f"{total - self.drawn()} Gaussians left out: each added under {self.tau_px:g} px to every "
                        f"image of this scene drawn so far ({self.seen_renders} full renders), so hidden or faint; "
                        "the rest drawn exactly",
                "psnr_db": None if self.psnr_db is None else round(self.psnr_db, 1),
                "measured_on": self.measured_on, "tried": self.tried, "threshold_db": MIN_PSNR_DB}


def _footprint(cloud: GaussianCloud, cameras) -> float:
    """World size of a pixel at the nearest depth the views see (a sample of the centres)."""
    pts = cloud.means[:: max(1, cloud.n // 100_000)].astype(np.float64)
    best = np.inf
    for cam in cameras:
        z = pts @ cam.viewmat[2, :3] + cam.viewmat[2, 3]
        z = z[z > 1e-6]
        if len(z):
            best = min(best, float(np.percentile(z, 1)) / cam.fx)
    return best


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(((a.astype(np.float64) - b.astype(np.float64)) ** 2).mean()) / 255.0 ** 2
    return float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)


def _directions(cameras) -> tuple:
    """The views' directions (rounded): a plan checked on front + left is not reused for top."""
    return tuple(float(v) for c in cameras for v in np.round(np.asarray(c.viewmat)[:3, :3], 2).ravel())


PROBE_SAMPLE = 4096  # centres of the selection that pick the frames a plan is checked on


def probe_frames(evs: Sequence, n_times: int) -> list[tuple[int, int]]:
    """(hypothesis, frame) pairs a plan is checked on (``evs``: the hypotheses' ``TimelineLayers``, one moving
    selection): one frame per hypothesis, two for one alone, each the frame farthest from rest and from every
    frame picked before it (farthest-point sampling). So the checks spread over a sway's two sides however
    the hypotheses share them: two sways about one base, checked each where it is farthest from rest, both
    showed the same side, and the other side's floor edge came to 34.3 dB unchecked. Far: the sampled
    centres' mean distance, plus the mean opacity change times the selection's size (a fade uncovers what was
    behind as a move does)."""
    rest = evs[0].single_rest if evs else None
    if rest is None or n_times < 1:
        return []
    if n_times == 1 or rest.n == 0:
        return [(h, 0) for h in range(len(evs))]
    rows = subsample_index(rest.n, PROBE_SAMPLE)
    samples = [ev.selection_samples(rows) for ev in evs]
    at_rest = (rest.rest.means[rows].astype(np.float64), rest.rest.opacities[rows].astype(np.float64))
    size = float(np.ptp(at_rest[0], axis=0).max())
    size = size if size > 0 else 1.0

    def far(a, b) -> float:
        return float(np.linalg.norm(a[0] - b[0], axis=1).mean() + size * np.abs(a[1] - b[1]).mean())

    picked: list[tuple[int, int]] = []
    seen = [at_rest]
    for h in range(len(evs)) if len(evs) > 1 else (0, 0):  # one alone: two frames
        gaps = [min(far(samples[h][j], o) for o in seen) for j in range(n_times)]
        j = int(np.argmax(gaps))
        if picked and len(evs) == 1 and gaps[j] == 0.0:  # one alone that never moves: one frame says it all
            break
        picked.append((h, j))
        seen.append(samples[h][j])
    return picked


def _cached(key, motions: frozenset):
    """A cached plan for ``key`` checked on at least ``motions`` (under ``_PLANS_LOCK``)."""
    found = next((entry for entry in reversed(_PLANS) if entry[0] == key and motions <= entry[1]), None)
    if found is None:
        return None
    _PLANS.move_to_end(found)
    return _PLANS[found]


def plan_for(sv: SceneView, rest, cameras, size: int, probes=None, motions: frozenset = frozenset(),
             probe_names: Sequence[str] | None = None):
    """-> (plan, fulls). ``plan``: a checked ``PrunePlan`` or ``LodPlan`` for this sheet; ``Unsimplified``
    (with what was tried) when none keeps ``MIN_PSNR_DB`` in every view or simplifies enough; None for a
    small scene.

    ``probes``: a callable giving moved layers (``probe_frames`` of every hypothesis; called only when a
    check runs), drawn in full and simplified through every camera (the error is the worst);
    ``probe_names`` says which they are in the report. The full renders record what the moved Gaussians
    added (``seen``), so a plan keeps what these motions uncover. ``motions``: the hypotheses' motion keys; a
    cached plan serves only motions it was checked on. ``fulls``: those full renders, per probe and camera,
    when the check ran (None on a reused plan): they are cells of the sheet, so the check costs only the
    simplified renders.
    """
    cloud = sv.cloud
    if cloud.n < visibility.MIN_GAUSSIANS or not cameras:
        return None, None
    fp = _footprint(cloud, cameras)
    if not np.isfinite(fp):
        return None, None
    seen = sv.seen
    generation = seen.renders if seen is not None else 0
    q = float(2.0 ** (np.round(np.log2(fp) * 4) / 4))  # quantised to 2^(1/4): nearby framings share a plan
    key = (id(cloud), cloud.n, hashlib.blake2b(rest.idx.tobytes(), digest_size=16).hexdigest(), q,
           _directions(cameras))
    with _PLANS_LOCK:
        hit = _cached(key, motions)
        # a refusal stands until more of the scene has been seen
        if hit is not None and not (isinstance(hit, Unsimplified) and hit.generation != generation):
            return hit, None
    from pvfx_mcp.renderer import to_uint8

    from .layer import moved_layer

    probes = (list(probes()) if probes is not None else []) or [moved_layer(rest, {}, None)]
    names = list(probe_names) if probe_names is not None and len(probe_names) == len(probes) else \
        [f"frame {k + 1}" for k in range(len(probes))]
    jobs = [(cam, p) for p in probes for cam in cameras]
    full = render_each(lambda job: to_uint8(sv.render(job[0], [job[1]], record_moved=True).rgb), jobs,
                       gaussians=cloud.n)
    fulls = [full[i * len(cameras):(i + 1) * len(cameras)] for i in range(len(probes))]
    chosen, tried = None, []

    def check(plan) -> float:
        with stage("lod"):
            simple = render_each(lambda job: plan.image(job[0], job[1]), jobs, gaussians=plan.drawn())
            return min(_psnr(img, f) for img, f in zip(simple, full))

    candidates = []  # (kind, make), coarsest first within a kind
    # Leaving out needs renders from before this check (the overview at load, scene sheets): the check's own
    # full renders add what the motions uncover, but a plan built from them alone would only be checked
    # on the frames it was made from.
    if seen is not None and generation:
        px = seen.pixels(cloud.means, cameras)
        candidates += [("prune", lambda tau=tau: PrunePlan(sv, rest, px >= tau, tau, seen.renders))
                       for tau in PRUNE_PX]
    candidates += [("merge", lambda level=level: LodPlan(sv, rest, level * q, level)) for level in LEVELS]
    too_little = set()
    for kind, make in candidates:
        if kind in too_little:
            continue
        plan = make()
        entry = {"left_out_px": plan.tau_px} if kind == "prune" else {"cell_px": plan.level}
        entry["drawn"] = plan.drawn()
        if plan.drawn() > MIN_GAIN * cloud.n:
            tried.append({**entry, "psnr_db": None,
                          "not_checked": f"would draw over {MIN_GAIN:.0%} of the Gaussians: not worth it"})
            too_little.add(kind)  # finer candidates of this kind keep even more; the other kind may not
            continue
        db = check(plan)
        tried.append({**entry, "psnr_db": round(db, 1)})
        if db >= MIN_PSNR_DB:
            plan.psnr_db, plan.tried = db, tried
            cam = cameras[0]
            plan.measured_on = (f"{cam.width}x{cam.height} px, {', '.join(names)} in each of its "
                                f"{len(cameras)} views (the worst)")
            chosen = plan
            break
    # (a refusal is retried once more has been seen than now, its own full renders included)
    result = chosen or Unsimplified(int(cloud.n), tried, seen.renders if seen is not None else 0)
    with _PLANS_LOCK:
        _PLANS[(key, frozenset(motions))] = result
        while len(_PLANS) > _PLANS_KEPT:
            _PLANS.popitem(last=False)
    return result, fulls


def is_simplified(plan) -> bool:
    return isinstance(plan, (PrunePlan, LodPlan))


@dataclass
class Unsimplified:
    """No level kept the error bound (or would have dropped enough): every Gaussian is drawn."""

    gaussians: int
    tried: list
    generation: int = 0  # of the scene's seen figures when refused

    def report(self) -> dict:
        return {"gaussians": self.gaussians, "drawn": self.gaussians,
                "what": "nothing simplified: every Gaussian drawn. Each try (leaving out those that added under "
                        "left_out_px pixels to every image so far, or merging those under cell_px pixels per "
                        f"cell) came under {MIN_PSNR_DB:g} dB against the full render, or would have left out "
                        "too little", "tried": self.tried, "threshold_db": MIN_PSNR_DB}

"""Drawing a scene's frames: the only module that calls the renderer.

``SceneView`` holds one scene (canonical frame) as torch views of its arrays
and draws frames = the static scene + layers (``view.layer``). With layers, the
static part is prepared once per (camera, hidden set) and kept in a small
byte-bounded cache (``renderer.layers``): every time and hypothesis of a view
then costs only its moving Gaussians plus the tiles or pixels they touch.
``view_for(scene)`` gives each loaded scene one ``SceneView``.
"""

from __future__ import annotations

import hashlib
import threading
import weakref
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np
import torch

from pvfx_mcp.renderer import Camera, RenderOutput, render, to_uint8
from pvfx_mcp.renderer.layers import MovingSet, StaticPass, render_over, set_view, static_pass
from pvfx_mcp.renderer.split import Source
from pvfx_mcp.renderer.projection import covariance6
from pvfx_mcp.renderer.splats import GaussianInputs, gaussian_inputs
from pvfx_mcp.scene import GaussianCloud, Scene
from pvfx_mcp.scene.model import SH_C0

from . import bands, visibility
from .layer import Layer, mapped_covariances
from .visibility import Seen

BACKGROUND = (1.0, 1.0, 1.0)
# Static passes kept per scene (pair lists + images; plant at 256 px: ~40 MB a view).
STATIC_CACHE_BYTES = 768 << 20


def sh_transform(scene: Scene) -> np.ndarray | None:
    """Canonical -> file rotation for SH view directions (None when SH is degree 0)."""
    if scene.cloud.sh_degree == 0:
        return None
    return np.asarray(scene.frame.rotation, dtype=np.float32).T


def render_gaussians(means, quats, scales, opacities, sh, camera: Camera, background=BACKGROUND,
                     sh_dir_transform=None, need_top: bool = False) -> RenderOutput:
    """One plain render of arrays (tinted or faded copies of a scene, file-frame clouds); a large one
    projected once and composited in bands of rows side by side (``bands``)."""
    rows = bands.rows_for(camera, means, len(means))
    if rows is None:
        return render(means, quats, scales, opacities, sh, camera, background=background,
                      sh_dir_transform=sh_dir_transform, need_top=need_top)
    g = gaussian_inputs(means, quats, scales, opacities, sh)
    return bands.render_split_bands([Source(g, camera, sh_dir_transform)], camera, rows, background, need_top)[0]


def cloud_image(cloud: GaussianCloud, camera: Camera, sh=None, sh_dir_transform=None,
                background=BACKGROUND) -> np.ndarray:
    """(H, W, 3) uint8 of a whole cloud (a copy moved, tinted or stood on another axis); ``sh`` replaces its SH."""
    out = render_gaussians(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh if sh is None else sh,
                           camera, background, sh_dir_transform)
    return to_uint8(out.rgb)


_COV6: OrderedDict = OrderedDict()  # (id(quats), id(scales)) -> (weakref quats, weakref scales, (N,6) tensor)
_COV6_LOCK = threading.Lock()
_COV6_KEPT = 4  # scenes and rigidly posed rest poses (3M: 72 MB each); arrays are never changed in place


def cov6_of(quats: np.ndarray, scales: np.ndarray) -> torch.Tensor:
    """The world covariances of these arrays (``projection.covariance6``), computed once while they live:
    every camera and frame drawing a scene or a rigidly moved rest pose projects from them."""
    key = (id(quats), id(scales))
    with _COV6_LOCK:
        hit = _COV6.get(key)
        if hit is not None and hit[0]() is quats and hit[1]() is scales:
            _COV6.move_to_end(key)
            return hit[2]
    q = torch.from_numpy(np.array(quats, dtype=np.float32))
    sc = torch.from_numpy(np.array(scales, dtype=np.float32))
    with torch.no_grad():
        cov = covariance6(q, sc)
    with _COV6_LOCK:
        _COV6[key] = (weakref.ref(quats), weakref.ref(scales), cov)
        while len(_COV6) > _COV6_KEPT:
            _COV6.popitem(last=False)
    return cov


def _camera_key(camera: Camera) -> tuple:
    return (camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height, camera.viewmat.tobytes(),
            camera.fov_limits)


def _ids_key(ids: np.ndarray) -> tuple:
    return (len(ids), hashlib.blake2b(np.ascontiguousarray(ids).tobytes(), digest_size=16).hexdigest())


class SceneView:
    """Renders frames of one cloud; thread-safe (the cache is locked, renders run in parallel)."""

    def __init__(self, cloud: GaussianCloud, sh_dir_transform=None, cache_bytes: int = STATIC_CACHE_BYTES,
                 record_seen: bool = True):
        self.cloud = cloud
        self.sh_dir_transform = sh_dir_transform
        self.cache_bytes = cache_bytes
        self.record_seen = record_seen  # a scene's own view; not the simplified copies level of detail draws
        self._seen: Seen | None = None
        self._cache: OrderedDict[tuple, StaticPass] = OrderedDict()
        self._cached_bytes = 0
        self._building: dict[tuple, threading.Event] = {}  # passes being made, for threads that need one
        self._lock = threading.Lock()

    # ---- plain renders -------------------------------------------------------------------------------------
    def render(self, camera: Camera, layers: Sequence[Layer] = (), background=BACKGROUND,
               need_top: bool = False, static: StaticPass | None = None, cache: bool = True,
               record_moved: bool = False) -> RenderOutput:
        """The scene (less what the layers replace) with the layers drawn in.

        ``static``: a pass from ``static_pass`` for this camera and these layers' hidden set (a caller
        drawing many frames through one camera may hold it); ``cache=False`` keeps a one-off camera's
        pass out of the shared cache. A large render drawn alone is split into bands of rows drawn side
        by side (``bands.rows_for``). ``record_moved``: what the layers' scene Gaussians added to this
        picture, where they were drawn, is recorded too (``seen``: level of detail's full renders of
        moved frames, so a plan keeps what a motion uncovers).
        """
        hidden = self.hidden(layers) if layers and static is None else None  # (a held pass knows its own)
        drawn = 0 if static is not None else \
            self.cloud.n - (0 if hidden is None else len(hidden)) + sum(int(l.n) for l in layers)
        added: list[torch.Tensor] = []  # what each Gaussian added, from each band drawn here
        moved: list | None = [] if record_moved and layers and self.seen is not None else None

        def draw(cam: Camera) -> RenderOutput:
            return self._render_one(cam, layers, hidden, background, need_top, static, cache, added, moved)

        rows = bands.rows_for(camera, self.cloud.means, drawn)
        # No static part (a plain render, or every Gaussian moving): projected once, composited in bands
        if rows is not None and static is None and (not layers or len(hidden) == self.cloud.n):
            return self._render_split(camera, layers, rows, background, need_top, moved is not None)
        out = bands.draw_in_bands(draw, camera, rows)
        if added:  # a Gaussian across two bands added to both: its figure for the image is the sum
            self._record(added[0] if len(added) == 1 else torch.stack(added).sum(0), camera)
        if moved:  # (summed over the bands the same way)
            self.seen.record_drawn(moved, camera)
        return out

    def _render_split(self, camera: Camera, layers: Sequence[Layer], rows, background, need_top: bool,
                      record_moved: bool) -> RenderOutput:
        """A frame with nothing static (``bands.render_split_bands``), what it drew recorded as a banded
        render records it."""
        if layers:
            sources = [Source(m.inputs, *set_view(m, camera, self.sh_dir_transform), ids=m.ids)
                       for m in self._moving_sets(layers)]
            weights = record_moved
        else:
            c = self.cloud
            g = gaussian_inputs(c.means, c.quats, c.scales, c.opacities, c.sh, cov6=cov6_of(c.quats, c.scales))
            sources = [Source(g, camera, self.sh_dir_transform)]
            weights = self.seen is not None
        out, drawn = bands.render_split_bands(sources, camera, rows, background, need_top, weights)
        if layers and record_moved:
            self.seen.record_drawn([(d.ids, d.weight, d.depth) for d in drawn], camera)
        elif drawn:
            px = torch.zeros(self.cloud.n)
            for d in drawn:  # a Gaussian across two bands added to both: its figure is the sum
                px.index_add_(0, d.ids, d.weight)
            self._record(px, camera)
        return out

    def _render_one(self, camera: Camera, layers: Sequence[Layer], hidden: np.ndarray | None, background,
                    need_top: bool, static: StaticPass | None, cache: bool, added: list,
                    moved: list | None = None) -> RenderOutput:
        """One render; what each Gaussian added (where this render measures it) goes into ``added``, and
        what the layers' Gaussians added into ``moved`` (``render_over``'s ``added``) when given."""
        if not layers:
            c = self.cloud
            px = self._contribution()
            out = render(c.means, c.quats, c.scales, c.opacities, c.sh, camera, background=background,
                         sh_dir_transform=self.sh_dir_transform, need_top=need_top,
                         cov6=cov6_of(c.quats, c.scales), contribution=px)
            if px is not None:
                added.append(px)
            return out
        if static is None:
            static = self.static_pass(camera, hidden, need_top, cache=cache, added=added)
        return render_over(static, self._moving_sets(layers), background=background,
                           sh_dir_transform=self.sh_dir_transform, need_top=need_top, added=moved)

    def image(self, camera: Camera, layers: Sequence[Layer] = (), background=BACKGROUND,
              static: StaticPass | None = None, cache: bool = True) -> np.ndarray:
        """(H, W, 3) uint8."""
        return to_uint8(self.render(camera, layers, background, static=static, cache=cache).rgb)

    # ---- the static part -----------------------------------------------------------------------------------
    def hidden(self, layers: Sequence[Layer]) -> np.ndarray:
        """The scene ids the layers replace (not drawn from the static scene)."""
        parts = [l.ids[l.ids < self.cloud.n] for l in layers if l.replaces]
        if not parts:
            return np.zeros(0, np.int64)
        ids = parts[0] if len(parts) == 1 else np.unique(np.concatenate(parts))
        return np.asarray(ids, np.int64)

    def static_pass(self, camera: Camera, hidden: np.ndarray, need_top: bool = False,
                    cache: bool = True, added: list | None = None) -> StaticPass:
        """The scene less ``hidden`` (scene ids), prepared for ``camera`` (cached unless ``cache=False``).
        ``added``: where what each Gaussian added goes when the pass is made here (the caller records
        it); None: recorded for ``camera``."""
        key = (_camera_key(camera), _ids_key(hidden), need_top)
        with self._lock:
            hit = self._cache.get(key)
            if hit is None and not need_top:
                hit = self._cache.get(key[:2] + (True,))  # a pass with the top map serves one without
            if hit is not None:
                self._cache.move_to_end(key if key in self._cache else key[:2] + (True,))
                return hit
            building = self._building.get(key) if cache else None
            if building is None and cache:
                self._building[key] = threading.Event()
        if building is not None:  # another thread is making this very pass (two hypotheses, one view)
            building.wait()
            return self.static_pass(camera, hidden, need_top, cache, added)
        try:
            return self._make_static_pass(camera, hidden, need_top, cache, key, added)
        finally:
            if cache:
                with self._lock:
                    self._building.pop(key).set()

    def _make_static_pass(self, camera: Camera, hidden: np.ndarray, need_top: bool, cache: bool,
                          key: tuple, added: list | None = None) -> StaticPass:
        c = self.cloud
        include = None
        if len(hidden):
            include = np.ones(c.n, dtype=bool)
            include[hidden] = False
        if include is not None and not include.any():  # everything moves: no static Gaussian to project
            # (each band of a 3M full render projected all 3M only to cull them: 1 s of a first sheet)
            g = gaussian_inputs(c.means[:0], c.quats[:0], c.scales[:0], c.opacities[:0], c.sh[:0])
        else:
            g = gaussian_inputs(c.means, c.quats, c.scales, c.opacities, c.sh, include=include,
                                cov6=cov6_of(c.quats, c.scales))
        px = self._contribution()
        sp = static_pass(g, camera, self.sh_dir_transform, need_top=need_top, contribution=px)
        if added is None:
            self._record(px, camera)
        elif px is not None:
            added.append(px)
        size = sp.nbytes()
        with self._lock:
            if cache and size <= self.cache_bytes and key not in self._cache:
                self._cache[key] = sp
                self._cached_bytes += size
                while self._cached_bytes > self.cache_bytes and self._cache:
                    _, old = self._cache.popitem(last=False)
                    self._cached_bytes -= old.nbytes()
        return sp

    # ---- what each Gaussian was seen to add (``view.visibility``) ----------------------------------------------
    @property
    def seen(self) -> Seen | None:
        """The scene's recorded contributions; None for a scene too small for level of detail."""
        if not self.record_seen or self.cloud.n < visibility.MIN_GAUSSIANS:
            return None
        with self._lock:
            if self._seen is None:
                self._seen = Seen(self.cloud.n)
            return self._seen

    def _contribution(self) -> torch.Tensor | None:
        return torch.zeros(self.cloud.n) if self.seen is not None else None

    def _record(self, px: torch.Tensor | None, camera: Camera) -> None:
        if px is not None and bool((px > 0).any()):  # (a static pass of nothing sees nothing)
            self.seen.record(torch.from_numpy(np.ascontiguousarray(self.cloud.means, np.float32)), px, camera)

    def clear(self) -> None:
        with self._lock:
            self._cache.clear()
            self._cached_bytes = 0

    # ---- the moving part -----------------------------------------------------------------------------------
    @staticmethod
    def _moving_sets(layers: Sequence[Layer]) -> list[MovingSet]:
        """Layers placed by a pose stay their own sets (their rest pose through a moved camera); the others
        are drawn as one set."""
        sets = [MovingSet(_inputs([l]), torch.from_numpy(np.asarray(l.ids, np.int64)), l.pose)
                for l in layers if l.pose is not None]
        plain = [l for l in layers if l.pose is None]
        if plain:
            ids = np.concatenate([np.asarray(l.ids, np.int64) for l in plain])
            sets.append(MovingSet(_inputs(plain), torch.from_numpy(ids)))
        return sets


def _inputs(layers: Sequence[Layer]) -> GaussianInputs:
    cat = lambda xs: np.concatenate(xs) if len(xs) > 1 else xs[0]  # noqa: E731
    means = cat([np.asarray(l.means, np.float32) for l in layers])
    opac = cat([np.asarray(l.opacities, np.float32) for l in layers])
    sh = cat([np.asarray(l.sh, np.float32) for l in layers])
    base = gain = None
    if any(l.base_rgb is not None for l in layers):
        # a layer that is not recoloured keeps exactly C0 * dc + 0.5 (the renderer clamps the sum)
        base = cat([l.base_rgb if l.base_rgb is not None else SH_C0 * np.asarray(l.sh[:, 0, :]) + 0.5
                    for l in layers]).astype(np.float32)
    if any(l.band_gain is not None for l in layers):
        gain = cat([l.band_gain if l.band_gain is not None else np.ones(l.n, np.float32) for l in layers])
    if all(l.covars is None for l in layers):
        quats = cat([np.asarray(l.quats, np.float32) for l in layers])
        scales = cat([np.asarray(l.scales, np.float32) for l in layers])
        # a rigidly posed layer draws its rest shapes, the same arrays every frame
        cov6 = cov6_of(layers[0].quats, layers[0].scales) if len(layers) == 1 and layers[0].pose is not None \
            else None
        return gaussian_inputs(means, quats, scales, opac, sh, base_rgb=base, band_gain=gain, cov6=cov6)
    covs = [l.covars if l.covars is not None else mapped_covariances(l.quats, l.scales, np.eye(3)) for l in layers]
    covs = [torch.as_tensor(c, dtype=torch.float32) for c in covs]
    covars = torch.cat(covs) if len(covs) > 1 else covs[0]
    return gaussian_inputs(means, None, None, opac, sh, covars=covars, base_rgb=base, band_gain=gain)


_VIEWS_LOCK = threading.Lock()


def view_for(scene: Scene) -> SceneView:
    """The scene's ``SceneView``: one per loaded scene, held on the Scene object so it goes with it."""
    with _VIEWS_LOCK:
        sv = scene.__dict__.get("_pvfx_view")
        if sv is None or sv.cloud is not scene.cloud:
            sv = SceneView(scene.cloud, sh_transform(scene))
            scene.__dict__["_pvfx_view"] = sv
        return sv

"""Frames of a timeline of tracks: the one place that turns an animation's tracks into scene frames.

Every consumer (contact sheets, PLY/.spz/.splat frames, MP4, bundles, the player's stream, export jobs)
asks a ``Timeline`` for frames instead of applying one program to one mask. A frame is the whole scene:
the static Gaussians, each selection track's driven Gaussians replaced by their moved state, then the
Gaussians every emitter/generated track adds at that time appended in track order (so a frame's count
may vary with t; the first ``scene.n`` Gaussians keep the scene's order).

A track is a ``TrackSource`` (see the protocol): ``frames(times)`` on the shared clock returns one
``TrackFrame`` per time. Kinds other than ``selection`` are built by a module of their own,
``pvfx_mcp.animation.track_kinds.<kind>``, whose ``build(env: TrackEnv) -> TrackSource`` this module
imports on first use (or by ``register_track_kind``), so a new kind needs no change here.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene.model import GaussianCloud

from .apply import DEFAULT_BATCH, frame_cloud
from .model import Track

ATTRIBUTES = ("means", "quats", "scales", "opacities", "sh")
PATH_POINTS = 20_000  # Gaussians of a read track evaluated for its centroid path
PATH_SAMPLES = 65  # samples of a read track's centroid path over the clip


@dataclass
class TrackFrame:
    """One track at one time.

    ``moved``: the track's driven Gaussians (scene indices ``TrackSource.driven``, in that order) in this
    frame, or None when they are at rest; ``changed`` names the attributes ``moved`` changes (the others
    are the rest values, so composition shares them). ``added``: new Gaussians (any count, 0 allowed)."""

    moved: GaussianCloud | None = None
    changed: frozenset[str] = frozenset(ATTRIBUTES)
    added: GaussianCloud | None = None


@runtime_checkable
class TrackSource(Protocol):
    """What a track kind implements. ``driven``: int64 scene indices this track replaces (empty for tracks
    that only add Gaussians); ``frames(times)``: one ``TrackFrame`` per time on the shared clock (the
    source maps them into its own window). Raise ``PvfxError`` subclasses for anything a user can fix."""

    track_id: str
    kind: str
    driven: np.ndarray

    def frames(self, times: Sequence[float]) -> list[TrackFrame]: ...


@dataclass
class TrackEnv:
    """Everything a track kind's ``build`` gets. ``code``: the version's field code for this track ('' =
    none); ``source``: int64 indices of the track's selection (None without one); ``window``: (start, end)
    seconds on the shared clock; ``ctx_extra``: the extra ctx fields its field code may read; ``extras``:
    what the caller adds (the Studio passes ``studio``, ``owner``, ``scene_id``)."""

    track: Track
    code: str
    cloud: GaussianCloud
    source: np.ndarray | None
    executor: Any
    window: tuple[float, float]
    seed: int
    faithful: bool = True
    ctx_extra: dict = field(default_factory=dict)
    extras: dict = field(default_factory=dict)


TrackBuilder = Callable[[TrackEnv], TrackSource]
_BUILDERS: dict[str, TrackBuilder] = {}


def register_track_kind(kind: str, build: TrackBuilder) -> None:
    """Make ``kind`` buildable (kinds also load themselves from ``track_kinds.<kind>``)."""
    _BUILDERS[kind] = build


def kind_available(kind: str) -> bool:
    """Whether tracks of ``kind`` can be played here (built in, registered, or a module in track_kinds)."""
    if kind == "selection" or kind in _BUILDERS:
        return True
    return importlib.util.find_spec(f"pvfx_mcp.animation.track_kinds.{kind}") is not None


def build_source(env: TrackEnv) -> TrackSource:
    kind = env.track.kind
    if kind not in _BUILDERS:
        if kind == "selection":
            register_track_kind("selection", SelectionTrack.build)
        else:
            try:
                module = importlib.import_module(f"pvfx_mcp.animation.track_kinds.{kind}")
            except ModuleNotFoundError:
                raise InvalidArgument(f"track {env.track.id!r} is an {kind} track, which this pvfx cannot play "
                                      "yet (no such track kind installed)") from None
            register_track_kind(kind, module.build)
    return _BUILDERS[kind](env)


def local_times(times: Sequence[float], window: tuple[float, float]) -> np.ndarray:
    """Shared-clock times as a track's own: 0 until it starts, its length once it has ended."""
    start, end = window
    return np.clip(np.asarray(times, np.float64) - start, 0.0, max(end - start, 0.0))


# ------------------------------------------------------------------ selection tracks


class SelectionTrack:
    """Existing Gaussians moved by a field program (the single-object animation of before tracks)."""

    kind = "selection"

    def __init__(self, track_id: str, cloud: GaussianCloud, index: np.ndarray, program, executor,
                 window: tuple[float, float], seed: int, faithful: bool = True, ctx_extra: dict | None = None,
                 rest=None):
        from pvfx_mcp.animation.motion import RestPose

        self.track_id = track_id
        self.rest = rest if rest is not None else RestPose(cloud, index)  # shared by hypotheses when given
        self.driven = self.rest.idx
        self.program = program  # None: at rest throughout
        self.executor = executor
        self.window = (float(window[0]), float(window[1]))
        self.seed = int(seed)
        self.faithful = faithful
        self.ctx_extra = dict(ctx_extra or {})

    @classmethod
    def build(cls, env: TrackEnv) -> "SelectionTrack":
        from pvfx_mcp.executor import compile_field

        if env.source is None:
            raise InvalidArgument(f"selection track {env.track.id!r} has no selection")
        from pvfx_mcp.animation.motion import RestPose

        program = compile_field(env.code) if env.code.strip() else None
        rests = env.extras.get("rests")  # shared between the versions one call draws
        key = (env.track.id, env.source.size)
        rest = rests.get(key) if rests is not None else None
        if rest is None or not np.array_equal(rest.idx, env.source):
            rest = RestPose(env.cloud, env.source)
            if rests is not None:
                rests[key] = rest
        return cls(env.track.id, env.cloud, env.source, program, env.executor, env.window, env.seed,
                   faithful=env.faithful, ctx_extra=env.ctx_extra, rest=rest)

    @property
    def duration(self) -> float:
        return max(self.window[1] - self.window[0], 1e-6)

    def motions(self, times: Sequence[float]):
        """``(Motion, frame index per time)`` over the track's own distinct times (None without code)."""
        from pvfx_mcp.animation.motion import Motion

        local = np.round(local_times(times, self.window), 6)
        distinct = sorted(set(local.tolist()))
        if self.program is None:
            return None, [0] * len(local)
        motion = Motion(self.rest, self.program, self.executor, distinct, self.duration, self.seed,
                        faithful=self.faithful, ctx_extra=self.ctx_extra)
        where = {t: i for i, t in enumerate(distinct)}
        return motion, [where[t] for t in local.tolist()]

    def centroid_path(self, times: Sequence[float]) -> np.ndarray:
        """(S, 3) float64: the centroid of the moved selection at shared-clock ``times`` (at most
        ``PATH_POINTS`` Gaussians, a fixed subsample, are evaluated: the path other tracks read)."""
        from pvfx_mcp.animation.sampling import subsample_index

        xyz = self.rest.xyz
        if self.program is None or "centers" not in self.program.functions:
            return np.tile(xyz.astype(np.float64).mean(axis=0), (len(times), 1))
        local = np.round(local_times(times, self.window), 6)
        distinct = sorted(set(local.tolist()))
        sub = subsample_index(len(xyz), PATH_POINTS)
        part = self.rest.rest.subset(sub) if len(sub) < len(xyz) else self.rest.rest
        from .apply import frozen_inputs

        pxyz, prgb, palpha = frozen_inputs(part) if part is not self.rest.rest else \
            (self.rest.xyz, self.rest.rgb, self.rest.alpha)
        frames = self.executor.evaluate(self.program, pxyz, prgb, palpha, distinct, self.duration, self.seed,
                                        functions=["centers"], ctx_xyz=None, ctx_extra=self.ctx_extra or None)
        at = {t: np.asarray(f["centers"], np.float64).mean(axis=0) for t, f in zip(distinct, frames)}
        return np.stack([at[t] for t in local.tolist()])

    def frames(self, times: Sequence[float]) -> list[TrackFrame]:
        motion, which = self.motions(times)
        if motion is None:
            return [TrackFrame() for _ in which]
        maps = motion.covariance_maps()
        m = self.rest.n
        own = np.arange(m)
        done: dict[int, TrackFrame] = {}
        for i in set(which):
            fields, J = motion.frames[i], maps[i]
            changed = {"means"} if "centers" in fields else set()
            if J is not None:
                changed |= {"quats", "scales"}
            if "opacities" in fields:
                changed.add("opacities")
            if "colors" in fields:
                changed.add("sh")
            moved = frame_cloud(self.rest.rest, own, fields, J, rest_rgb=self.rest.rgb) if changed else None
            done[i] = TrackFrame(moved=moved, changed=frozenset(changed))
        return [done[i] for i in which]


def cross_track_ctx(read: Sequence[TrackSource], duration: float, start: float) -> dict:
    """The ``ctx.track_*`` fields for a track starting at ``start`` that reads ``read`` (in order): rest
    centroids and sizes, and each one's centroid path at ``PATH_SAMPLES`` times over the clip, on the
    reading track's clock."""
    times = np.linspace(0.0, duration, PATH_SAMPLES)
    rest, size, path = [], [], []
    for src in read:
        if not hasattr(src, "centroid_path"):
            raise InvalidArgument(f"track {src.track_id!r} is an {src.kind} track: field code can read "
                                  "selection tracks only")
        xyz = src.rest.xyz.astype(np.float64)
        rest.append(xyz.mean(axis=0))
        size.append(xyz.max(axis=0) - xyz.min(axis=0) if len(xyz) else np.zeros(3))
        path.append(src.centroid_path(times))
    return {"track_rest": np.asarray(rest, np.float32), "track_size": np.asarray(size, np.float32),
            "track_times": (times - start).astype(np.float32),
            "track_path": np.concatenate(path).astype(np.float32)}


# ------------------------------------------------------------------ composition


def _increasing(a: np.ndarray) -> bool:
    return bool(len(a) < 2 or (a[1:] > a[:-1]).all())


def _sorted_union(parts: list[np.ndarray]) -> np.ndarray:
    """The driven ids of disjoint tracks, increasing. One selection (the common case) is usually already in
    order: a check instead of a sort (3M Gaussians: 5 ms against 0.2 s)."""
    if not parts:
        return np.zeros(0, np.int64)
    ids = parts[0] if len(parts) == 1 else np.concatenate(parts)
    return ids if _increasing(ids) else np.sort(ids)


def _slots_in(driven: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Where ``ids`` sit in ``driven`` (increasing): 0..n-1 when they are all of it, in order."""
    if ids is driven or (len(ids) == len(driven) and np.array_equal(ids, driven)):
        return np.arange(len(ids))
    return np.searchsorted(driven, ids)


def driven_overlaps(driven: dict[str, np.ndarray]) -> list[tuple[str, str, int]]:
    """(track a, track b, shared Gaussians) for every pair of tracks that drive the same Gaussians."""
    ids = list(driven)
    out = []
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            n = int(np.intersect1d(driven[a], driven[b], assume_unique=True).size)
            if n:
                out.append((a, b, n))
    return out


def _fit_sh(sh: np.ndarray, k: int) -> np.ndarray:
    """SH blocks with ``k`` coefficients per channel: higher bands dropped or zero-padded."""
    if sh.shape[1] == k:
        return sh
    if sh.shape[1] > k:
        return sh[:, :k]
    pad = np.zeros((sh.shape[0], k - sh.shape[1], 3), np.float32)
    return np.concatenate([sh, pad], axis=1)


def concat_clouds(parts: Sequence[GaussianCloud], like: GaussianCloud) -> GaussianCloud:
    """``parts`` end to end with ``like``'s SH layout and extra properties (zeros where a part lacks one)."""
    k = like.sh.shape[1]
    parts = [p for p in parts if p is not None]
    if not parts:
        return like.subset(np.zeros(0, np.int64))

    def extra(key: str, p: GaussianCloud) -> np.ndarray:
        ref = like.extra[key]
        v = p.extra.get(key)
        if v is not None and v.shape[1:] == ref.shape[1:]:
            return v.astype(ref.dtype, copy=False)
        return np.zeros((p.n, *ref.shape[1:]), ref.dtype)

    return GaussianCloud(
        means=np.concatenate([p.means for p in parts]).astype(np.float32, copy=False),
        quats=np.concatenate([p.quats for p in parts]).astype(np.float32, copy=False),
        scales=np.concatenate([p.scales for p in parts]).astype(np.float32, copy=False),
        opacities=np.concatenate([p.opacities for p in parts]).astype(np.float32, copy=False),
        sh=np.concatenate([_fit_sh(p.sh, k) for p in parts]).astype(np.float32, copy=False),
        extra={key: np.concatenate([extra(key, p) for p in parts]) for key in like.extra},
    )


def _shared(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


class Timeline:
    """The tracks of one animation (one version of one hypothesis) over a scene."""

    def __init__(self, cloud: GaussianCloud, sources: Sequence[TrackSource]):
        self.cloud = cloud
        self.sources = list(sources)
        ids = [s.track_id for s in self.sources]
        if len(set(ids)) != len(ids):
            raise InvalidArgument(f"track ids repeat: {ids}")
        drivers = {s.track_id: np.asarray(s.driven, np.int64) for s in self.sources if len(s.driven)}
        clash = driven_overlaps(drivers)
        if clash:
            a, b, n = clash[0]
            raise InvalidArgument(f"tracks {a!r} and {b!r} both drive {n} Gaussians; no Gaussian may be "
                                  f"driven twice: subtract one selection from the other")
        self.driven = _sorted_union(list(drivers.values()))
        # Where each source's driven Gaussians sit in ``driven`` (the dynamic part's order).
        self._slots = {s.track_id: _slots_in(self.driven, np.asarray(s.driven, np.int64)) for s in self.sources}

    @property
    def static_mask(self) -> np.ndarray:
        """Scene Gaussians no track drives (the part every frame shares)."""
        m = np.ones(self.cloud.n, bool)
        m[self.driven] = False
        return m

    def track_frames(self, times: Sequence[float]) -> list[list[TrackFrame]]:
        """Per source (in track order), one TrackFrame per time."""
        out = []
        for s in self.sources:
            frames = s.frames(times)
            if len(frames) != len(times):
                raise RuntimeError(f"track {s.track_id!r} returned {len(frames)} frames for {len(times)} times")
            out.append(frames)
        return out

    def compose(self, frames: Sequence[TrackFrame]) -> GaussianCloud:
        """One whole-scene frame from one TrackFrame per source."""
        rest = self.cloud
        arrays = {a: getattr(rest, a) for a in ATTRIBUTES}
        copied: set[str] = set()
        for s, f in zip(self.sources, frames):
            if f.moved is None:
                continue
            for a in f.changed:
                if a not in copied:
                    arrays[a] = arrays[a].copy()
                    copied.add(a)
                arrays[a][s.driven] = getattr(f.moved, a)
        whole = GaussianCloud(**{a: v if a in copied else _shared(v) for a, v in arrays.items()},
                              extra={k: _shared(v) for k, v in rest.extra.items()})
        added = [f.added for f in frames if f.added is not None and f.added.n]
        return concat_clouds([whole, *added], rest) if added else whole

    def dynamic(self, frames: Sequence[TrackFrame]) -> GaussianCloud:
        """The part of a frame that moves: the driven Gaussians (``self.driven`` order), then the added."""
        part = self.cloud.subset(self.driven)
        for s, f in zip(self.sources, frames):
            if f.moved is not None:
                for a in f.changed:
                    getattr(part, a)[self._slots[s.track_id]] = getattr(f.moved, a)
        added = [f.added for f in frames if f.added is not None and f.added.n]
        return concat_clouds([part, *added], self.cloud) if added else part

    def frames(self, times: Sequence[float]) -> list[GaussianCloud]:
        return list(self.iter_frames(times))

    def iter_frames(self, times: Sequence[float], batch: int = DEFAULT_BATCH,
                    dynamic_only: bool = False) -> Iterator[GaussianCloud]:
        """Whole-scene frames (or only their dynamic part) for ``times``, one batch in memory at a time."""
        times = [float(t) for t in times]
        for b in range(0, len(times), batch):
            per_source = self.track_frames(times[b:b + batch])
            for i in range(len(times[b:b + batch])):
                frames = [fs[i] for fs in per_source]
                yield self.dynamic(frames) if dynamic_only else self.compose(frames)

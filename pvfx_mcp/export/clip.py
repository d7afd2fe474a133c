"""A video clip as plain data, and the one function that draws its frames.

``Clip`` says everything a frame needs besides the scene: each track of the
animation's timeline (its model, the version's code for it, its selection's
indices, its window), the frame times, duration, seed and one camera per frame.
It is small and picklable, so the same description drives the in-process export
and the frames rendered as Ray tasks (``export.ray_frames``): both rebuild the
``animation.timeline.Timeline`` from it (field code compiled, so validated, and
run in the executor they are given) and call ``render_frames``, with the same
renderer, so their RGB arrays are the same bits. A field's result depends only
on (source, t, seed, inputs) (``executor.runtime``), so how the frames are split
into batches or tasks does not change them.

A frame is the timeline's composition as render layers (``view.track_layers``):
the static scene (what no track drives, prepared once for a fixed camera) with
each track's moved and added Gaussians over it (the count may vary from frame
to frame).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from pvfx_mcp.renderer import Camera


@dataclass(frozen=True)
class TrackPart:
    """One track of a clip: what ``animation.timeline.TrackEnv`` needs, as plain data."""
    track: object  # animation.model.Track (pydantic: pickles)
    code: str  # the version's code for it ('' = at rest)
    source: np.ndarray | None  # int64 scene indices of its selection
    window: tuple[float, float]
    ctx_extra: dict | None = None  # the extra ctx fields its code reads (scale; the paths of tracks it reads)


@dataclass(frozen=True)
class Clip:
    tracks: tuple[TrackPart, ...]
    times: tuple[float, ...]
    duration: float
    seed: int
    cameras: tuple[Camera, ...]  # one per frame

    def __post_init__(self) -> None:
        if len(self.cameras) != len(self.times):
            raise ValueError(f"{len(self.cameras)} cameras for {len(self.times)} frames")

    @property
    def n_frames(self) -> int:
        return len(self.times)

    @property
    def fixed_camera(self) -> bool:
        from pvfx_mcp.view.canvas import _camera_key

        k0 = _camera_key(self.cameras[0])
        return all(_camera_key(c) == k0 for c in self.cameras)


def one_track(code: str, mask, duration: float, track_id: str = "main") -> TrackPart:
    """A single selection track over the whole clip (tests, benchmarks, callers without an Animation)."""
    from pvfx_mcp.animation.model import Track

    m = np.asarray(mask)
    idx = np.flatnonzero(m) if m.dtype == bool else m
    return TrackPart(Track(id=track_id, kind="selection", selection_id="clip", selection_count=int(idx.size)), code,
                     np.asarray(idx, np.int64), (0.0, float(duration)))


def parts_of(envs) -> tuple[TrackPart, ...]:
    """TrackParts from the ``TrackEnv``s a Studio built a timeline with (``studio.timeline(..., envs=)``): the
    cross-track ctx the server evaluated travels as data, so a worker rebuilds the same tracks."""
    return tuple(TrackPart(e.track, e.code, e.source, tuple(e.window), dict(e.ctx_extra or {})) for e in envs)


def make_clip(tracks: Sequence[TrackPart], times: Sequence[float], duration: float, seed: int,
              cameras: Sequence[Camera]) -> Clip:
    return Clip(tuple(tracks), tuple(float(t) for t in times), float(duration), int(seed), tuple(cameras))


def timeline_of(scene, tracks: Sequence[TrackPart], seed: int, executor, faithful: bool = True,
                extras: dict | None = None):
    """The ``Timeline`` of these tracks over ``scene``, its field code run in ``executor``."""
    from pvfx_mcp.animation.model import evaluation_order
    from pvfx_mcp.animation.timeline import Timeline, TrackEnv, build_source

    parts = {p.track.id: p for p in tracks}
    built: dict = {}
    for t in evaluation_order([p.track for p in tracks]):  # a track after those it reads (the background
        p = parts[t.id]                                      # track is built from the object's source)
        more = {**(extras or {"rests": {}}), "read_sources": {r: built[r] for r in t.reads if r in built}}
        built[t.id] = build_source(TrackEnv(track=p.track, code=p.code, cloud=scene.cloud, source=p.source,
                                            executor=executor, window=p.window, seed=seed, faithful=faithful,
                                            ctx_extra=dict(p.ctx_extra or {}), extras=more))
    return Timeline(scene.cloud, [built[p.track.id] for p in tracks])


def render_frames(scene, clip: Clip, indices: Iterable[int], executor, batch: int | None = None,
                  static_cache: bool = False, timeline=None) -> Iterator[np.ndarray]:
    """(H, W, 3) uint8 for the clip's frames ``indices`` (in that order), at full quality (no level of
    detail): every track's layers (``view.track_layers``) over the scene. With a fixed camera the static
    scene (less every driven Gaussian) is prepared once.

    ``timeline``: one already built from these tracks (the server's); else it is rebuilt from the clip
    (a Ray worker). ``static_cache``: keep the static pass in the scene view's cache (a worker drawing
    many chunks of one clip); the in-process export draws it once per job and keeps it out of the cache."""
    from pvfx_mcp.animation.apply import DEFAULT_BATCH
    from pvfx_mcp.view import view_for
    from pvfx_mcp.view.parallel import render_each
    from pvfx_mcp.view.track_layers import timeline_layers

    tl = timeline if timeline is not None else timeline_of(scene, clip.tracks, clip.seed, executor)
    sv = view_for(scene)
    idx = [int(i) for i in indices]
    fixed = clip.fixed_camera
    static = None
    step = batch or DEFAULT_BATCH
    for b in range(0, len(idx), step):
        chunk = idx[b:b + step]
        layers_at = timeline_layers(tl, [clip.times[i] for i in chunk])
        frames = [(i, layers_at.layers(j)) for j, i in enumerate(chunk)]
        if fixed and static is None:  # every frame hides the same Gaussians (each track's, always)
            static = sv.static_pass(clip.cameras[0], sv.hidden(frames[0][1]), cache=static_cache)
        # the chunk's frames side by side (one render thread per core), yielded in order
        yield from render_each(lambda f: sv.image(clip.cameras[f[0]], f[1], static=static if fixed else None,
                                                  cache=False), frames, gaussians=scene.cloud.n)

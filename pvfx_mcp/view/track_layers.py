"""A timeline's frames as render layers: each selection track's moved Gaussians (covariances from its
motion, rigid poses kept exact), each other track's driven and added Gaussians, per time.

The static pass of a view is the scene less every Gaussian a layer replaces; a track's layer is present
in every frame (at rest before its window), so one hypothesis keeps one hidden set and one cached pass.
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Sequence

import numpy as np

from pvfx_mcp.animation.timeline import SelectionTrack, Timeline, concat_clouds

from .layer import Layer, cloud_layer, moved_layer


class TimelineLayers:
    """Layers of one timeline at ``times`` (evaluated once; covariance maps built on demand per frame)."""

    def __init__(self, tl: Timeline, times: Sequence[float]):
        self.tl = tl
        self.times = [float(t) for t in times]
        self._lock = threading.Lock()
        n = tl.cloud.n
        self._selection = []  # (source, motion, which)
        self._other = []  # (source, frames)
        self.kinds: set[str] = set()
        for src in tl.sources:
            if isinstance(src, SelectionTrack):
                motion, which = src.motions(self.times)
                if motion is not None:
                    self._selection.append((src, motion, which, {}))
            else:
                frames = src.frames(self.times)
                if len(frames) != len(self.times):
                    raise RuntimeError(f"track {src.track_id!r} returned {len(frames)} frames for "
                                       f"{len(self.times)} times")
                self._other.append((src, frames))
        self._n = n
        drivers = [s.rest.xyz for s, *_ in self._selection] + \
                  [tl.cloud.means[s.driven] for s, _ in self._other if len(s.driven)]
        self.rest_xyz = np.concatenate(drivers) if drivers else np.zeros((0, 3), np.float32)
        self.moved_points: list[np.ndarray] = []
        for _, motion, _, _ in self._selection:
            self.moved_points += [f["centers"] for f in motion.frames if "centers" in f]
        for _, frames in self._other:
            for f in frames:
                if f.moved is not None:
                    self.moved_points.append(f.moved.means)
                if f.added is not None and f.added.n:
                    self.moved_points.append(f.added.means)
        # One moving selection, and other tracks that only add Gaussians (emitters): the level of detail may
        # simplify that selection (layer 0); the added layers are drawn in full over it.
        one = len(self._selection) == 1 and not any(len(s.driven) for s, _ in self._other)
        self.single_rest = self._selection[0][0].rest if one else None
        self.motion_key = _motion_key(self._selection[0][0]) if one else None

    def selection_samples(self, rows: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per time, the single moving selection's ``rows`` (into its rest pose): (centres, opacities) as the
        fields leave them (level of detail picks the frames to check from these)."""
        src, motion, which, _ = self._selection[0]
        r = src.rest.rest
        out = []
        for i in which:
            f = motion.frames[i]
            xyz = np.asarray(f["centers"])[rows] if "centers" in f else r.means[rows]
            alpha = np.asarray(f["opacities"])[rows] if "opacities" in f else r.opacities[rows]
            out.append((np.asarray(xyz, np.float64), np.clip(np.asarray(alpha, np.float64), 0.0, 1.0)))
        return out

    def _selection_layer(self, src, motion, which, cache, j) -> Layer:
        i = which[j]
        if i not in cache:
            maps = motion.covariance_maps()
            self.kinds.update(motion.kinds)
            cache[i] = moved_layer(src.rest, motion.frames[i], maps[i], motion.fits[i])
        return cache[i]

    def layers(self, j: int) -> list[Layer]:
        with self._lock:  # render threads build frames on demand; a motion's maps are built once
            return self._layers(j)

    def _layers(self, j: int) -> list[Layer]:
        out = [self._selection_layer(*sel, j) for sel in self._selection]
        next_id = self._n
        for src, frames in self._other:
            f = frames[j]
            if len(src.driven):
                driven = f.moved if f.moved is not None else self.tl.cloud.subset(src.driven)
                out.append(cloud_layer(concat_clouds([driven], self.tl.cloud), ids=src.driven, replaces=True))
            if f.added is not None and f.added.n:
                added = concat_clouds([f.added], self.tl.cloud)  # the scene's SH layout
                out.append(cloud_layer(added, ids=np.arange(next_id, next_id + added.n, dtype=np.int64)))
                next_id += added.n
        return out

    def count(self, j: int) -> int:
        """Gaussians in frame j (the scene plus what the tracks add)."""
        return self._n + sum(f[j].added.n for _, f in self._other if f[j].added is not None)


def _motion_key(src: SelectionTrack) -> str:
    """What fixes a selection track's motion: its code, seed, window and the ctx fields it reads (other
    tracks' paths): a level-of-detail plan checked on one motion is not taken for another."""
    h = hashlib.blake2b(digest_size=16)
    h.update((src.program.sha256 if src.program is not None else "at rest").encode())
    h.update(repr((src.seed, src.window, src.faithful, src.duration)).encode())
    for k in sorted(src.ctx_extra):
        v = src.ctx_extra[k]
        h.update(k.encode())
        h.update(np.ascontiguousarray(v).tobytes() if isinstance(v, np.ndarray) else repr(v).encode())
    return h.hexdigest()


def timeline_layers(tl: Timeline, times: Sequence[float]) -> TimelineLayers:
    return TimelineLayers(tl, times)

"""Generated tracks: Gaussians the server makes. One kind so far, ``params["what"] == "background"``:
what an object leaves behind when it moves away (``pvfx_mcp.layout.background``), drawn on the timeline.

The track reads the object's selection track (``Track.reads = [that id]``); per frame it

- drives the support Gaussians under and around the object (a colour change only: the baked shadow lifts
  as the object leaves), and
- adds the Gaussians synthesised where the footprint had none (fading in as the object leaves),

with the weight w = how far the object's centroid has moved from rest, in footprint radii
(``BackgroundPlan.weight``). ``params["enabled"] = False`` keeps the track but changes nothing.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

from pvfx_mcp.animation.timeline import SelectionTrack, TrackFrame
from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.layout.background import BackgroundPlan, plan_background

_PLANS: OrderedDict = OrderedDict()  # (cloud id, object indices) -> BackgroundPlan (the same object, many renders)
_PLANS_LOCK = threading.Lock()
_PLANS_KEPT = 8


def background_plan(cloud, index: np.ndarray, seed: int = 0) -> BackgroundPlan:
    key = (id(cloud), cloud.n, hashlib.blake2b(np.ascontiguousarray(index).tobytes(), digest_size=16).hexdigest(),
           seed)
    with _PLANS_LOCK:
        hit = _PLANS.get(key)
        if hit is not None:
            _PLANS.move_to_end(key)
            return hit
    mask = np.zeros(cloud.n, bool)
    mask[index] = True
    plan = plan_background(cloud, mask, seed=seed)
    with _PLANS_LOCK:
        _PLANS[key] = plan
        while len(_PLANS) > _PLANS_KEPT:
            _PLANS.popitem(last=False)
    return plan


class BackgroundTrack:
    kind = "generated"

    def __init__(self, track_id: str, cloud, obj: SelectionTrack, plan: BackgroundPlan, enabled: bool = True):
        self.track_id = track_id
        self.cloud = cloud
        self.obj = obj
        self.plan = plan
        self.enabled = enabled
        self.driven = plan.support if enabled else np.zeros(0, np.int64)

    def weights(self, times: Sequence[float]) -> np.ndarray:
        rest = self.obj.rest.xyz.astype(np.float64).mean(axis=0)
        return self.plan.weight(self.obj.centroid_path(times) - rest)

    def frames(self, times: Sequence[float]) -> list[TrackFrame]:
        if not self.enabled or (not len(self.plan.support) and self.plan.added is None):
            return [TrackFrame() for _ in times]
        out = []
        for w in self.weights(times):
            moved = self.plan.support_cloud(self.cloud, w) if len(self.plan.support) else None
            changed = {"sh", "opacities"} if self.plan.fade.any() else {"sh"}
            out.append(TrackFrame(moved=moved, changed=frozenset(changed), added=self.plan.added_cloud(w)))
        return out


def build(env) -> BackgroundTrack:
    params = env.track.params or {}
    if params.get("what", "background") != "background":
        raise InvalidArgument(f"generated track {env.track.id!r}: unknown what={params.get('what')!r} "
                              "(generated tracks make 'background')")
    reads = list(env.track.reads)
    sources = env.extras.get("read_sources") or {}
    obj = sources.get(reads[0]) if reads else None
    if not isinstance(obj, SelectionTrack):
        raise InvalidArgument(f"generated track {env.track.id!r} must read the selection track of the object "
                              "that leaves (reads=[its track id])")
    plan = background_plan(env.cloud, obj.rest.idx, seed=env.seed)
    return BackgroundTrack(env.track.id, env.cloud, obj, plan, enabled=bool(params.get("enabled", True)))

"""Opening an animation for the player: its frame stream, camera and manifest (core; no MCP).

``open_animation`` checks everything it can at once (unknown animation,
hypothesis or version, no code yet, an empty selection: clear errors), then
starts the stream in the background and returns the manifest the page needs
(times, the hypotheses and versions to switch between, the initial camera,
the level of detail). ``StreamRegistry`` keeps the last few streams of each
owner for the app-only chunk tool.
"""

from __future__ import annotations

import secrets
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from pvfx_mcp.errors import InvalidArgument, NotFoundError
from pvfx_mcp.player import encoding as enc
from pvfx_mcp.player.lod import DEFAULT_MAX_GAUSSIANS, choose_detail
from pvfx_mcp.player.stream import FrameStream
from pvfx_mcp.studio.entries import LOCAL_OWNER

DEFAULT_FPS = 12
MAX_FRAMES = 240
FOV_DEG = 40.0
ASPECT = (640, 400)  # the page's default canvas shape, for the initial framing
BACKGROUND = (1.0, 1.0, 1.0)  # as the server's snapshots
MAX_STREAMS_PER_OWNER = 4
# Moving splats on a 1/16384 grid of the scene's longest side (61 microns on a 1 m object, 1/40 px
# at the default framing): 2 bits less per coordinate and frame than the static scene's 1/65535.
FRAME_GRID_LEVELS = 16383


@dataclass
class PlayerStream:
    stream_id: str
    owner: str
    manifest: dict
    stream: FrameStream


def frame_times(duration: float, fps: int) -> list[float]:
    n = int(round(duration * fps)) + 1
    if n > MAX_FRAMES:
        raise InvalidArgument(f"{n} frames ({duration:g} s at {fps} fps) is more than the player's {MAX_FRAMES}: "
                              f"lower fps to {max(1, int(MAX_FRAMES // duration) - 1)} or less")
    return [round(min(duration, i / fps), 6) for i in range(n)]


def orbit_framing(lo: np.ndarray, hi: np.ndarray, view: str) -> dict:
    """The page's initial orbit (target, distance, azimuth, elevation), framed as the server frames its views."""
    from pvfx_mcp.renderer import NAMED_VIEWS
    from pvfx_mcp.view import view_camera

    cam = view_camera(view, lo, hi, ASPECT[0], ASPECT[1])  # checks the name
    az, el = NAMED_VIEWS[view]
    target = (np.asarray(lo, np.float64) + np.asarray(hi, np.float64)) / 2
    return {"target": target.round(6).tolist(), "distance": round(float(np.linalg.norm(cam.position - target)), 6),
            "azimuth": az, "elevation": el, "fov": FOV_DEG, "up": [0.0, 0.0, 1.0]}


def hypotheses_info(anim) -> list[dict]:
    out = []
    for name, h in anim.hypotheses.items():
        if not h.versions:
            continue
        score = h.latest_score()
        out.append({"name": name, "current": h.current, "versions": [v.number for v in h.versions],
                    "score": score.score if score else None})
    return out


def open_animation(studio, animation_id: str, hypothesis: str | None = None, version: int | None = None,
                   owner: str = LOCAL_OWNER, fps: int = DEFAULT_FPS, max_gaussians: int = DEFAULT_MAX_GAUSSIANS,
                   view: str = "front", start: bool = True) -> PlayerStream:
    from pvfx_mcp.studio.exports import _motion_bounds

    if not 1 <= fps <= 30:
        raise InvalidArgument(f"fps must be from 1 to 30, got {fps}")
    anim = studio.animation(animation_id, owner)
    hypothesis = hypothesis or studio._best_or_first(anim)
    hyp, ver = studio._version_of(anim, hypothesis, version)
    timeline = studio.timeline(anim, ver, owner)  # every track's code compiled: a bad one fails here
    scene = studio.scene(anim.scene_id, owner)
    # Dynamic: every Gaussian some track drives (the static part, sent once, excludes them all) and
    # whatever tracks add per frame.
    mask = ~timeline.static_mask
    adds = any(src.kind != "selection" for src in timeline.sources)
    if not mask.any() and not adds:
        raise InvalidArgument(f"animation {anim.id}'s selection {anim.selection_id} is empty: nothing to play. "
                              "Select the object again (select_gaussians) and start a new animation with it")
    times = frame_times(anim.duration, fps)
    detail = choose_detail(scene.cloud, mask, max_gaussians)
    dyn_all = timeline.driven
    dyn_keep = dyn_all[detail.dynamic_index]
    static = scene.cloud.subset(detail.static_index)
    lo, hi = _motion_bounds(timeline, anim.duration)
    all_lo = np.minimum(scene.cloud.means.min(axis=0), lo)
    all_hi = np.maximum(scene.cloud.means.max(axis=0), hi)
    grid = enc.Grid.around(all_lo, all_hi)
    frame_grid = enc.Grid.around(all_lo, all_hi, levels=FRAME_GRID_LEVELS)
    # Only the dynamic part is assembled per frame (driven Gaussians in scene order, then the added ones):
    # the static scene is sent once, so copying it into every frame would be wasted work.
    kept = detail.dynamic_index

    def frames():
        for f in timeline.iter_frames(times, dynamic_only=True):
            added = np.arange(dyn_all.size, f.n)
            yield f.subset(np.concatenate([kept, added]) if added.size else kept)

    frames = frames()
    stream = FrameStream(static, frames, len(times), grid, frame_grid, start=start)
    stream_id = "str_" + secrets.token_hex(6)
    manifest = {
        "player": 1, "stream_id": stream_id, "animation_id": anim.id, "description": anim.description,
        "hypothesis": hyp.name, "version": ver.number, "hypotheses": hypotheses_info(anim),
        "duration": anim.duration, "fps": fps, "times": times, "frames": len(times), "max_gaussians": max_gaussians,
        "scene": {"id": anim.scene_id, "name": scene.name, "count": scene.cloud.n,
                  "sh_degree": scene.cloud.sh_degree},
        "selection": {"id": anim.selection_id, "count": int(anim.selection_count)},
        "tracks": [studio.track_info(anim, t.id) for t in anim.tracks],
        "detail": detail.to_dict(), "camera": orbit_framing(lo, hi, view), "background": list(BACKGROUND),
        "static_count": int(static.n), "dynamic_count": int(len(dyn_keep)),
        "notes": [] if scene.cloud.sh_degree == 0 else
        ["view-dependent colour (SH bands above degree 0) is not streamed: the player shows the base colour"],
    }
    return PlayerStream(stream_id, owner, manifest, stream)


class StreamRegistry:
    """The open streams, per owner (the oldest is closed past MAX_STREAMS_PER_OWNER)."""

    def __init__(self, per_owner: int = MAX_STREAMS_PER_OWNER):
        self.per_owner = per_owner
        self._streams: OrderedDict[str, PlayerStream] = OrderedDict()
        self._lock = threading.Lock()

    def add(self, ps: PlayerStream) -> None:
        with self._lock:
            self._streams[ps.stream_id] = ps
            mine = [k for k, v in self._streams.items() if v.owner == ps.owner]
            for old in mine[:-self.per_owner]:
                self._streams.pop(old).stream.close()

    def get(self, stream_id: str, owner: str) -> PlayerStream:
        with self._lock:
            ps = self._streams.get(stream_id)
            if ps is None or ps.owner != owner:
                raise NotFoundError(f"unknown or expired stream {stream_id!r}: open the animation again "
                                    f"(play_animation); the last {self.per_owner} streams are kept")
            self._streams.move_to_end(stream_id)
            return ps

    def close_all(self) -> None:
        with self._lock:
            for ps in self._streams.values():
                ps.stream.close()
            self._streams.clear()

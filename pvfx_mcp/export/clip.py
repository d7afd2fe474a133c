"""A video clip as plain data, and the one function that draws its frames.

``Clip`` says everything a frame needs besides the scene: the field program's
source, the selection, the frame times, duration, seed and one camera per
frame. It is small and picklable, so the same description drives the
in-process export and the frames rendered as Ray tasks (``export.ray_frames``):
both call ``render_frames`` with the same renderer, so their RGB arrays are
the same bits. A field's result depends only on (source, t, seed, inputs)
(``executor.runtime``), so how the frames are split into batches or tasks
does not change them.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from pvfx_mcp.renderer import Camera


@dataclass(frozen=True)
class Clip:
    source: str  # field code; compiled (validated) where it runs, evaluated only in the executor
    selection: np.ndarray  # (M,) int64 scene ids that move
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


def make_clip(program, mask, times: Sequence[float], duration: float, seed: int, cameras: Sequence[Camera]) -> Clip:
    from pvfx_mcp.animation.apply import selection_index

    idx = selection_index(mask, len(mask)) if np.asarray(mask).dtype == bool else np.asarray(mask, np.int64)
    return Clip(program.source, np.asarray(idx, np.int64), tuple(float(t) for t in times), float(duration),
                int(seed), tuple(cameras))


def render_frames(scene, clip: Clip, indices: Iterable[int], executor, batch: int | None = None,
                  static_cache: bool = False) -> Iterator[np.ndarray]:
    """(H, W, 3) uint8 for the clip's frames ``indices`` (in that order), at full quality (no level of detail):
    the moved selection drawn over the scene. With a fixed camera the static scene is prepared once.

    ``static_cache``: keep that static pass in the scene view's cache (a Ray worker drawing many chunks of
    one clip); the in-process export draws it once per job and keeps it out of the shared cache."""
    from pvfx_mcp.animation.apply import DEFAULT_BATCH
    from pvfx_mcp.animation.motion import Motion, RestPose
    from pvfx_mcp.executor import compile_field
    from pvfx_mcp.view import moved_layer, view_for

    program = compile_field(clip.source)
    mask = np.zeros(scene.cloud.n, dtype=bool)
    mask[clip.selection] = True
    rest = RestPose(scene.cloud, mask)
    sv = view_for(scene)
    idx = [int(i) for i in indices]
    static = sv.static_pass(clip.cameras[0], rest.idx, cache=static_cache) if clip.fixed_camera and idx else None
    step = batch or DEFAULT_BATCH
    for b in range(0, len(idx), step):
        chunk = idx[b:b + step]
        motion = Motion(rest, program, executor, [clip.times[i] for i in chunk], clip.duration, clip.seed)
        for j, (fields, J) in enumerate(zip(motion.frames, motion.covariance_maps())):
            yield sv.image(clip.cameras[chunk[j]], [moved_layer(rest, fields, J, motion.fits[j])],
                           static=static, cache=False)

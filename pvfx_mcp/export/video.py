"""MP4 and GIF from an iterator of uint8 frames, plus camera paths.

MP4: H.264 (libx264) in yuv420p, the combination every player and browser
decodes; yuv420p needs even width and height, so odd frames are padded by one
edge-replicated pixel. GIF: one palette shared by all frames (built from a
sample of them) so static parts do not shimmer, Floyd-Steinberg dithering,
looping forever; GIF frame delays are whole centiseconds, so e.g. 24 fps
plays at 25. GIF frames are held in memory (GIF is for short, small clips).

Writers take ``progress(done, total, message)`` and ``should_cancel()``
callables (a job's context passes its own); the output appears atomically,
and a cancelled or failed write leaves no file behind.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

import numpy as np
from PIL import Image

from pvfx_mcp.errors import InvalidArgument, PvfxError
from pvfx_mcp.workspace.atomic import commit_temp, temp_path_for

Progress = Callable[[int, int, str], None]
ShouldCancel = Callable[[], bool]

MAX_FPS = 60
GIF_SAMPLE_FRAMES = 8


class ExportCancelled(PvfxError):
    """The export was cancelled before it finished; nothing was written."""


def _check_frame(frame: np.ndarray, shape: tuple[int, ...] | None, i: int) -> np.ndarray:
    f = np.asarray(frame)
    if f.dtype != np.uint8 or f.ndim != 3 or f.shape[2] != 3:
        raise InvalidArgument(f"frame {i}: expected an (H, W, 3) uint8 image, got {f.dtype} {f.shape}")
    if shape is not None and f.shape != shape:
        raise InvalidArgument(f"frame {i} is {f.shape[1]}x{f.shape[0]}, frame 0 was {shape[1]}x{shape[0]}")
    return f


def pad_to_even(frame: np.ndarray) -> np.ndarray:
    h, w = frame.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return frame
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def _check_fps(fps: float) -> float:
    if not (0 < fps <= MAX_FPS):
        raise InvalidArgument(f"fps must be in (0, {MAX_FPS}], got {fps}")
    return float(fps)


def _tick(progress: Progress | None, should_cancel: ShouldCancel | None, done: int, total: int | None, what: str):
    if should_cancel is not None and should_cancel():
        raise ExportCancelled(f"{what} cancelled after {done} frames")
    if progress is not None:
        progress(done, total or 0, f"{what}: frame {done}" + (f"/{total}" if total else ""))


def write_mp4(
    frames: Iterable[np.ndarray],
    path: str | os.PathLike,
    fps: float = 24,
    quality: float = 6.5,
    total: int | None = None,
    progress: Progress | None = None,
    should_cancel: ShouldCancel | None = None,
) -> Path:
    """H.264 MP4. ``quality`` 1-10 is imageio's scale, mapped to x264's CRF as
    51 * (1 - quality / 10): 6.5 gives CRF 17, visually lossless. Returns the path."""
    import imageio.v2 as imageio

    fps = _check_fps(fps)
    if not (1 <= quality <= 10):
        raise InvalidArgument(f"quality must be from 1 to 10, got {quality}")
    dest = Path(path)
    tmp = temp_path_for(dest, keep_suffix=True)
    writer = imageio.get_writer(
        tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
        quality=quality, macro_block_size=1, ffmpeg_log_level="error",
    )
    shape = None
    n = 0
    try:
        for i, frame in enumerate(frames):
            f = _check_frame(frame, shape, i)
            shape = f.shape
            writer.append_data(pad_to_even(f))
            n = i + 1
            _tick(progress, should_cancel, n, total, "mp4")
        if n == 0:
            raise InvalidArgument("no frames to write")
        writer.close()
        return commit_temp(tmp, dest)
    except BaseException:
        try:
            writer.close()
        except Exception:  # noqa: BLE001 - the original error matters, not ffmpeg's on abort
            pass
        tmp.unlink(missing_ok=True)
        raise


def _global_palette(frames: Sequence[np.ndarray], colours: int = 256) -> Image.Image:
    """An adaptive palette over a sample of frames, stacked into one image."""
    idx = np.unique(np.linspace(0, len(frames) - 1, min(GIF_SAMPLE_FRAMES, len(frames))).round().astype(int))
    sample = np.concatenate([frames[i] for i in idx], axis=0)
    # Subsample big stacks: the palette needs colour statistics, not every pixel.
    step = max(1, int(math.sqrt(sample.shape[0] * sample.shape[1] / 1_000_000)))
    sample = np.ascontiguousarray(sample[::step, ::step])
    return Image.fromarray(sample).quantize(colors=colours, method=Image.Quantize.MEDIANCUT)


def write_gif(
    frames: Iterable[np.ndarray],
    path: str | os.PathLike,
    fps: float = 15,
    loop: int = 0,
    total: int | None = None,
    progress: Progress | None = None,
    should_cancel: ShouldCancel | None = None,
) -> Path:
    """Looping GIF (``loop=0``: forever) with a shared palette. Returns the path."""
    fps = _check_fps(fps)
    dest = Path(path)
    held: list[np.ndarray] = []
    shape = None
    for i, frame in enumerate(frames):
        f = _check_frame(frame, shape, i)
        shape = f.shape
        held.append(f)
        _tick(progress, should_cancel, i + 1, total, "gif")
    if not held:
        raise InvalidArgument("no frames to write")
    palette = _global_palette(held)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.FLOYDSTEINBERG) for f in held]
    duration_ms = max(20, int(round(100.0 / fps)) * 10)  # whole centiseconds; browsers clamp < 20 ms
    tmp = temp_path_for(dest, keep_suffix=True)
    try:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=duration_ms,
                       loop=loop, optimize=False, disposal=1)
        return commit_temp(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_video(
    frames: Iterable[np.ndarray],
    path: str | os.PathLike,
    fps: float = 24,
    **kwargs,
) -> Path:
    """MP4 or GIF, chosen by the extension of ``path``."""
    suffix = Path(path).suffix.lower()
    if suffix == ".mp4":
        return write_mp4(frames, path, fps, **kwargs)
    if suffix == ".gif":
        return write_gif(frames, path, fps, **kwargs)
    raise InvalidArgument(f"unknown video format {suffix!r}; use .mp4 or .gif")


def rendered_frames(render_frame: Callable[[int], np.ndarray], n_frames: int) -> Iterator[np.ndarray]:
    """Frames produced lazily by ``render_frame(i)``, so at most one is in memory (MP4)."""
    for i in range(n_frames):
        yield render_frame(i)


def export_video(
    render_frame: Callable[[int], np.ndarray],
    n_frames: int,
    path: str | os.PathLike,
    fps: float = 24,
    progress: Progress | None = None,
    should_cancel: ShouldCancel | None = None,
) -> Path:
    """Render ``n_frames`` via ``render_frame(i) -> uint8 (H, W, 3)`` into an MP4/GIF."""
    if n_frames < 1:
        raise InvalidArgument(f"n_frames must be >= 1, got {n_frames}")
    return write_video(rendered_frames(render_frame, n_frames), path, fps,
                       total=n_frames, progress=progress, should_cancel=should_cancel)


# --------------------------------------------------------------------------- camera paths


def fixed(camera, n_frames: int) -> list:
    """The same camera for every frame."""
    return [camera] * int(n_frames)


def orbit(
    target,
    distance: float,
    elevation_deg: float,
    n_frames: int,
    turns: float = 1.0,
    start_azimuth_deg: float = 0.0,
    width: int = 512,
    height: int = 512,
    fov_deg: float = 40.0,
    up=(0.0, 0.0, 1.0),
) -> list:
    """One ``renderer.Camera`` per frame circling ``target`` (``view.orbit_path``: azimuth 0 = front,
    90 = left; the last frame stops one step short of ``turns`` full circles)."""
    from pvfx_mcp.view import orbit_path

    return orbit_path(target, distance, elevation_deg, n_frames, turns, start_azimuth_deg, width, height, fov_deg, up)

"""What a Ray worker process does for pvfx: draw a chunk of a clip's frames.

Imported by the Ray task in ``export.ray_frames`` (and usable without Ray).
Each worker process keeps, across tasks:

- one ``FieldExecutor`` (its own sandboxed field workers): field code runs
  there, in pvfx's restricted executor, never in the Ray process itself;
- the last few scenes it was handed (by object-store id), each with its
  ``SceneView`` and cached static passes, so a clip's scene is fetched and
  prepared once per worker, not once per task.

Threads are pinned (``torch.set_num_threads``) and the device is chosen per
task: CUDA where the task finds it (a GPU task), else the CPU.
"""

from __future__ import annotations

import io
import os
import threading
import time
from collections import OrderedDict

import numpy as np

SCENES_KEPT = 2
_LOCK = threading.Lock()
_EXECUTOR = None
_SCENES: OrderedDict = OrderedDict()


def worker_executor(timeout_s: float, memory_limit_bytes: int):
    """This process's field executor (started on first use; one field worker, Ray schedules the parallelism)."""
    global _EXECUTOR
    from pvfx_mcp.executor import FieldExecutor

    with _LOCK:
        ex = _EXECUTOR
        if ex is None or ex.timeout_s != timeout_s or ex.memory_limit_bytes != memory_limit_bytes:
            if ex is not None:
                ex.close()
            ex = _EXECUTOR = FieldExecutor(timeout_s=timeout_s, memory_limit_bytes=memory_limit_bytes, workers=1)
        return ex


def cached_scene(key: str, fetch):
    """The scene stored under ``key`` (``fetch()`` gets it the first time this process sees it)."""
    with _LOCK:
        hit = _SCENES.get(key)
        if hit is not None:
            _SCENES.move_to_end(key)
            return hit
    scene = fetch()
    with _LOCK:
        _SCENES[key] = scene
        while len(_SCENES) > SCENES_KEPT:
            _SCENES.popitem(last=False)
    return scene


def encode_png(frame: np.ndarray) -> bytes:
    """Lossless, so the server's decoded frame is the rendered one bit for bit."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(frame).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def decode_png(data: bytes) -> np.ndarray:
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im.convert("RGB"))


def render_device(prefer_gpu: bool = True) -> str:
    import torch

    return "cuda" if prefer_gpu and torch.cuda.is_available() else "cpu"


def render_chunk(scene, clip, indices, *, encoding: str, threads: int, timeout_s: float,
                 memory_limit_bytes: int, device: str | None = None) -> dict:
    """Frames ``indices`` of ``clip``: {"frames": [png bytes | uint8 arrays], "device", "pid", "seconds"}, or
    {"error": message} for a failure the user can fix (bad field code, a field timeout): those are not
    retried (they would fail again), unlike a worker that died."""
    import torch

    from pvfx_mcp.errors import PvfxError
    from pvfx_mcp.export.clip import render_frames
    from pvfx_mcp.renderer.splats import use_device

    t0 = time.perf_counter()
    os.environ["PVFX_RENDER_THREADS"] = "1"  # the task's frames one after another, on its own threads
    torch.set_num_threads(max(1, int(threads)))
    dev = device or render_device()
    try:
        executor = worker_executor(timeout_s, memory_limit_bytes)
        with use_device(dev):
            frames = list(render_frames(scene, clip, indices, executor, static_cache=True))
    except PvfxError as exc:
        return {"error": str(exc), "pid": os.getpid()}
    if encoding == "png":
        frames = [encode_png(f) for f in frames]
    return {"frames": frames, "device": dev, "pid": os.getpid(), "seconds": time.perf_counter() - t0}

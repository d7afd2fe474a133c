"""Images rendered side by side: one render thread per core, each torch op on one thread.

A render is thousands of small torch ops; spread over the cores inside each op
(torch's intra-op threads), most of a frame's time went to waking threads and
the cores idled between ops. One op per core and one image per thread keeps
them busy instead: plant 113k, 16 cells at 256 px, 3.4 s with two intra-op
threads, 1.3 s with two render threads of one op thread each (500k: 10.8 s ->
5.4 s). ``pvfx_mcp`` therefore sets ``OMP_NUM_THREADS=1`` unless the caller set
it. Torch releases the GIL inside its ops, so the threads run in parallel.

Tasks run in a copy of the caller's context (stage timing and the render
device follow them); results come back in order. A render's temporaries grow
with its Gaussians (about 430 bytes each: 1.3 GB at 3M), so a call draws at most
as many at once as ``PVFX_RENDER_MEMORY_GB`` holds (3M: one at a time; the peak of
a 3M session was 5.7 GB with two, 4.4 GB with one), and one that goes alone is cut into
bands of rows drawn side by side (``view.bands``).
"""

from __future__ import annotations

import contextvars
import math
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

from pvfx_mcp.errors import RenderCancelled

T = TypeVar("T")
R = TypeVar("R")

BYTES_PER_GAUSSIAN = 430  # a render's peak temporaries per Gaussian drawn (measured at 3M, 256 px)
RENDER_MEMORY_GB = 1.5  # default budget of one call's renders at once (``PVFX_RENDER_MEMORY_GB``)
_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def render_threads() -> int:
    """Render threads: ``PVFX_RENDER_THREADS``, else the cores this process may use (at most 8)."""
    env = os.environ.get("PVFX_RENDER_THREADS", "").strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(8, cores))


_THREAD_PREFIX = "pvfx-render"


def on_render_thread() -> bool:
    """Whether the caller is one of the render threads (its neighbours are busy: work it would hand
    off runs where it is instead, never queued behind itself)."""
    return threading.current_thread().name.startswith(_THREAD_PREFIX)


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(render_threads(), thread_name_prefix=_THREAD_PREFIX)
        return _POOL


def render_memory_bytes() -> int:
    """``PVFX_RENDER_MEMORY_GB`` in bytes; a value that is not a positive number is ignored (as the other
    ``PVFX_`` sizes are), so a typo cannot stop the server."""
    try:
        gb = float(os.environ.get("PVFX_RENDER_MEMORY_GB", "").strip())
    except ValueError:
        gb = RENDER_MEMORY_GB
    return int((gb if math.isfinite(gb) and gb > 0 else RENDER_MEMORY_GB) * (1 << 30))


def side_by_side(gaussians: int | None) -> int:
    """How many renders of ``gaussians`` Gaussians one call draws at once."""
    if not gaussians:
        return render_threads()
    return max(1, min(render_threads(), render_memory_bytes() // max(1, gaussians * BYTES_PER_GAUSSIAN)))


def render_each(fn: Callable[[T], R], items: Sequence[T], should_stop: Callable[[], bool] | None = None,
                done: Callable[[int], None] | None = None, what: str = "images",
                gaussians: int | None = None) -> list[R]:
    """``[fn(item) for item in items]``, the items rendered in parallel.

    ``should_stop``: checked before each item starts (a cancelled call stops within one image per thread
    and raises ``RenderCancelled``, counting ``what`` were finished); ``done(k)``: called in the caller's
    thread as results arrive, with the number finished so far (progress reports). The first failure is
    raised after the others stop. ``gaussians``: about how many each render draws (bounds how many run at
    once, ``side_by_side``).
    """
    items = list(items)
    width = side_by_side(gaussians)
    if len(items) <= 1 or width == 1 or on_render_thread():
        out = []
        for k, item in enumerate(items):  # one item, or already on a render thread: no hand-off
            if should_stop is not None and should_stop():
                raise RenderCancelled(f"cancelled after {k} of {len(items)} {what}")
            out.append(fn(item))
            if done is not None:
                done(k + 1)
        return out
    stop = threading.Event()
    slots = threading.BoundedSemaphore(width)

    def run(item):
        with slots:
            if stop.is_set() or (should_stop is not None and should_stop()):
                stop.set()
                raise RenderCancelled("cancelled")
            return fn(item)

    futures: list[Future] = [_pool().submit(contextvars.copy_context().run, run, item) for item in items]
    results: list = [None] * len(items)
    failure: BaseException | None = None
    finished = 0
    for k, f in enumerate(futures):
        try:
            results[k] = f.result()
        except BaseException as exc:  # noqa: BLE001 (re-raised below, after the others stop)
            stop.set()
            failure = failure or exc
            continue
        finished += 1
        if done is not None and failure is None:
            done(finished)
    if failure is not None:
        for f in futures:
            f.cancel()
        if isinstance(failure, RenderCancelled):
            raise RenderCancelled(f"cancelled after {finished} of {len(items)} {what}") from None
        raise failure
    return results

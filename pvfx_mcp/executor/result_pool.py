"""Parent-private arrays the worker's results are copied into, recycled between calls.

The copy out of the shared output segment must stay (the worker can write there at any time), but
fresh memory costs a page fault per 4 KiB page, about 3x the copy itself: 8 frames at 1M points
(128 MB) spent ~30 ms faulting. A pooled array is handed out again only once nothing views it any
more: every numpy view holds a reference to its base array, so the pool's reference is the only one
left exactly when every array returned from it has been dropped. Arrays a caller keeps stay its own.
"""

from __future__ import annotations

import sys
import threading

import numpy as np

# Free-threaded builds defer reference counting, so the count is no proof there: allocate fresh.
_EXACT_REFCOUNTS = getattr(sys, "_is_gil_enabled", lambda: True)()


class ResultPool:
    """take(shape) -> a float32 array no one else references (recycled when possible)."""

    def __init__(self, max_bytes: int):
        self.max_bytes = int(max_bytes)
        self._arrays: list[np.ndarray] = []  # owned here; in use while something else references them
        self._bytes = 0
        self._lock = threading.Lock()

    def _unreferenced(self, i: int) -> bool:
        # the list slot and getrefcount's own argument: no view, no caller, no other thread's take()
        return sys.getrefcount(self._arrays[i]) == 2

    def take(self, shape: tuple) -> np.ndarray:
        count = int(np.prod(shape))
        if not _EXACT_REFCOUNTS or count * 4 > self.max_bytes:
            return np.empty(shape, np.float32)
        with self._lock:
            for i in range(len(self._arrays)):
                if self._arrays[i].size == count and self._unreferenced(i):
                    return self._arrays[i].reshape(shape)  # a view: it holds the base for the caller
            # no fit: forget arrays (kept by callers first, then unused ones) until the new one fits
            for only_unused in (False, True):
                i = 0
                while self._bytes + count * 4 > self.max_bytes and i < len(self._arrays):
                    if self._unreferenced(i) == only_unused:
                        self._bytes -= self._arrays.pop(i).nbytes
                    else:
                        i += 1
            base = np.empty(count, np.float32)
            self._arrays.append(base)
            self._bytes += base.nbytes
            return base.reshape(shape)

    def clear(self) -> None:
        with self._lock:
            self._arrays.clear()
            self._bytes = 0

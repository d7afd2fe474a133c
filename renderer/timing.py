"""Opt-in stage timing: ``with recording() as stages: ...`` then ``stages`` holds seconds per stage.

The renderer and the layers above it (pvfx_mcp.view, the animation) mark their
stages with ``stage("name")``; with no recorder active that costs one context
variable lookup. Benchmarks print the breakdown.
"""

from __future__ import annotations

import contextlib
import contextvars
import time
from collections import defaultdict

_current: contextvars.ContextVar[dict | None] = contextvars.ContextVar("pvfx_stage_times", default=None)


@contextlib.contextmanager
def recording():
    """Collect stage times (seconds, summed) for the work done inside the block, in this thread/context."""
    stages: dict[str, float] = defaultdict(float)
    token = _current.set(stages)
    try:
        yield stages
    finally:
        _current.reset(token)


@contextlib.contextmanager
def stage(name: str):
    stages = _current.get()
    if stages is None:
        yield
        return
    t0 = time.perf_counter()
    try:
        yield
    finally:
        stages[name] += time.perf_counter() - t0


def current() -> dict | None:
    """The active recorder (to hand to a worker thread with ``attach``), or None."""
    return _current.get()


@contextlib.contextmanager
def attach(stages: dict | None):
    """Record into ``stages`` (a recorder from another thread) inside the block."""
    if stages is None:
        yield
        return
    token = _current.set(stages)
    try:
        yield
    finally:
        _current.reset(token)

"""Field time per tool call: a budget shared by every evaluate() the call makes, and its scope.

A tool call (set_field's dry run and diagnostics, a render, an export) opens a
scope with its owner and a budget::

    with executor.scope(owner="http:abc", budget_s=20.0) as scope:
        ...  # every executor.evaluate() in this thread and context counts against scope.budget
    scope.budget.report()  # {"budget_s": 20.0, "used_s": ..., "queue_wait_s": ..., "exhausted": ...}

Only the time workers spend on the call's samples counts; waiting for a free
worker does not (it is reported as ``queue_wait_s``). When the budget runs out,
evaluate() stops (killing a worker mid-sample if it must) and raises
``FieldBudgetExceeded`` carrying the frames it did evaluate and their times;
later evaluate() calls in the scope raise it at once. A scope is a context
variable, so code between the tool and the executor needs no new parameters.
"""

from __future__ import annotations

import contextvars
import math
import threading
from contextlib import contextmanager
from dataclasses import dataclass

from pvfx_mcp.executor.outcomes import FieldFailure, Outcome


class FieldBudget:
    """Seconds of field time (None: unlimited); thread-safe."""

    def __init__(self, seconds: float | None):
        self.seconds = None if seconds is None else max(0.0, float(seconds))
        self.used_s = 0.0
        self.queue_wait_s = 0.0
        self.exhausted = False
        self.samples = 0  # time samples evaluated under this budget
        self._lock = threading.Lock()

    def remaining(self) -> float:
        if self.seconds is None:
            return math.inf
        with self._lock:
            return self.seconds - self.used_s

    def charge(self, seconds: float, samples: int = 0) -> None:
        with self._lock:
            self.used_s += max(0.0, seconds)
            self.samples += samples
            if self.seconds is not None and self.used_s >= self.seconds:
                self.exhausted = True

    def waited(self, seconds: float) -> None:
        with self._lock:
            self.queue_wait_s += max(0.0, seconds)

    def mark_exhausted(self) -> None:
        with self._lock:
            self.exhausted = True

    def per_sample_s(self) -> float | None:
        return self.used_s / self.samples if self.samples else None

    def report(self) -> dict:
        return {"budget_s": self.seconds, "used_s": round(self.used_s, 3), "queue_wait_s": round(self.queue_wait_s, 3),
                "samples": self.samples, "exhausted": self.exhausted}


class FieldBudgetExceeded(FieldFailure):
    """The call's field-time budget ran out: ``frames`` are the results for ``times_done`` (a prefix of
    the times asked for); ``times_missing`` were not evaluated."""

    def __init__(self, budget: FieldBudget, times_done, times_missing, frames, t: float | None = None):
        self.frames = list(frames)
        self.times_done = [float(x) for x in times_done]
        self.times_missing = [float(x) for x in times_missing]
        self.budget = budget
        per = budget.per_sample_s()
        per_txt = f" (about {per:.2g} s per time sample)" if per else ""
        limit = f"{budget.seconds:g} s" if budget.seconds is not None else "time"
        super().__init__(Outcome.TIMEOUT, f"this call's field-time budget of {limit} ran out{per_txt} "
                         f"with {len(self.times_missing)} time(s) not evaluated; make the field faster "
                         "(vectorise loops with numpy, avoid huge intermediate arrays)", t=t)


@dataclass
class CallScope:
    owner: str
    budget: FieldBudget
    # Scalar extra ctx fields every evaluate() in the scope gets (e.g. the scene's unit_m); an evaluate()'s
    # own ctx_extra adds to them and wins on a clash.
    ctx_extra: dict | None = None


_SCOPE: contextvars.ContextVar[CallScope | None] = contextvars.ContextVar("pvfx_field_scope", default=None)


def current_scope() -> CallScope | None:
    return _SCOPE.get()


@contextmanager
def call_scope(owner: str, budget_s: float | None, ctx_extra: dict | None = None):
    scope = CallScope(owner=str(owner), budget=FieldBudget(budget_s), ctx_extra=dict(ctx_extra or {}))
    token = _SCOPE.set(scope)
    try:
        yield scope
    finally:
        _SCOPE.reset(token)

"""Fair scheduling of the field-worker slots between owners (sessions).

- An owner holds at most ``per_owner`` slots at once (half the pool, at least one), so a
  session with a slow field can never take every worker: another session finds one free.
- When a slot frees, the waiting request whose owner used the least field time recently
  gets it (usage decays with a half-life, so a session is not punished forever), ties by
  arrival. A new or quiet session therefore goes first.
- ``should_yield(owner)``: between two slices of a long call, the holder gives its slot back
  if a waiting owner with less recent usage could use it; it then queues like anyone else.
"""

from __future__ import annotations

import itertools
import threading
import time


class FairScheduler:
    def __init__(self, slots: int, per_owner: int | None = None, half_life_s: float = 30.0):
        self.slots = max(1, int(slots))
        self.per_owner = max(1, int(per_owner if per_owner is not None else self.slots // 2))
        self.half_life_s = float(half_life_s)
        self._cv = threading.Condition()
        self._free = self.slots
        self._held: dict[str, int] = {}
        self._usage: dict[str, tuple[float, float]] = {}  # owner -> (seconds, when)
        self._waiting: list[tuple[int, str]] = []  # (ticket, owner), arrival order
        self._tickets = itertools.count()

    # ---- accounting -------------------------------------------------------
    def _usage_now(self, owner: str, now: float) -> float:
        value, when = self._usage.get(owner, (0.0, now))
        return value * 0.5 ** ((now - when) / self.half_life_s)

    def usage(self, owner: str) -> float:
        with self._cv:
            return self._usage_now(owner, time.monotonic())

    def _next(self, now: float):
        best = None
        for ticket, owner in self._waiting:
            if self._held.get(owner, 0) >= self.per_owner:
                continue
            key = (self._usage_now(owner, now), ticket)
            if best is None or key < best[0]:
                best = (key, ticket)
        return None if best is None else best[1]

    # ---- slots ------------------------------------------------------------
    def acquire(self, owner: str, timeout: float | None = None) -> float:
        """Blocks until ``owner`` may use a worker; returns the seconds it waited. TimeoutError past timeout."""
        t0 = time.monotonic()
        with self._cv:
            ticket = next(self._tickets)
            self._waiting.append((ticket, owner))
            try:
                while not (self._free > 0 and self._next(time.monotonic()) == ticket):
                    left = None if timeout is None else timeout - (time.monotonic() - t0)
                    if left is not None and left <= 0:
                        raise TimeoutError("no field worker became free")
                    self._cv.wait(left)
            finally:
                self._waiting.remove((ticket, owner))
            self._free -= 1
            self._held[owner] = self._held.get(owner, 0) + 1
            self._cv.notify_all()  # another waiter may be next now
        return time.monotonic() - t0

    def release(self, owner: str, used_s: float) -> None:
        with self._cv:
            now = time.monotonic()
            self._usage[owner] = (self._usage_now(owner, now) + max(0.0, used_s), now)
            held = self._held.get(owner, 0) - 1
            if held > 0:
                self._held[owner] = held
            else:
                self._held.pop(owner, None)
            self._free += 1
            if len(self._usage) > 4096:  # forget long-quiet owners
                for o in [o for o in self._usage if o not in self._held and self._usage_now(o, now) < 1e-3]:
                    del self._usage[o]
            self._cv.notify_all()

    def should_yield(self, owner: str, pending_s: float = 0.0) -> bool:
        """A waiting owner with less recent usage than ``owner`` (counting ``pending_s`` it has used in the
        current hold) could take this slot and none is free."""
        with self._cv:
            if self._free > 0 or not self._waiting:
                return False
            now = time.monotonic()
            mine = self._usage_now(owner, now) + pending_s
            return any(o != owner and self._held.get(o, 0) < self.per_owner and self._usage_now(o, now) < mine
                       for _, o in self._waiting)

    def snapshot(self) -> dict:
        with self._cv:
            return {"slots": self.slots, "per_owner": self.per_owner, "free": self._free,
                    "held": dict(self._held), "waiting": [o for _, o in self._waiting]}

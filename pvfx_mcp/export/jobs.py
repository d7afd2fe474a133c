"""Background jobs for long exports (videos, PLY sequences).

Client tool calls time out after ~60 s, so an export returns a job id at once
and the client polls ``status``. ``fn(ctx, *args, **kwargs)`` runs on a
small thread pool; ``ctx.progress(done, total, message)`` reports progress,
``ctx.cancelled()`` says whether ``cancel`` was called (``ctx.check()``
raises instead). Whatever ``fn`` returns is the job's ``result`` (e.g. paths).

Errors are reported as one clean line: a ``PvfxError``'s own message, or
"<ExceptionType>: <message>" for an unexpected bug (whose traceback goes to
the log, never to the client).

With ``persist(job_id, record)`` every state change (and progress, at most
once a second) is saved, and ``restore(records)`` brings the records back
after a restart: a job that was queued or running when the process died is
``interrupted``, with the files it had finished.
"""

from __future__ import annotations

import logging
import secrets
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable

from pvfx_mcp.errors import NotFoundError, PvfxError
from pvfx_mcp.export.video import ExportCancelled

log = logging.getLogger(__name__)

QUEUED, RUNNING, DONE, FAILED, CANCELLED = "queued", "running", "done", "failed", "cancelled"
INTERRUPTED = "interrupted"  # the process stopped while the job was queued or running
FINISHED = (DONE, FAILED, CANCELLED, INTERRUPTED)
PERSIST_EVERY_S = 1.0
KEEP_FINISHED = 200  # finished jobs remembered for status()


class JobCancelled(PvfxError):
    """Raised by ``JobContext.check`` once the job was cancelled."""


@dataclass
class _Job:
    id: str
    kind: str
    state: str = QUEUED
    done: int = 0
    total: int = 0
    message: str = ""
    result: Any = None
    error: str | None = None
    created: float = field(default_factory=time.time)
    started: float | None = None
    finished: float | None = None
    meta: dict[str, Any] = field(default_factory=dict)  # what the submitter keeps with the job (owner, folder)
    cancel_event: threading.Event = field(default_factory=threading.Event)
    future: Future | None = None
    persisted_at: float = 0.0

    def record(self) -> dict[str, Any]:
        """What is saved: the snapshot plus the submitter's meta and the times."""
        return {**self.snapshot(), "meta": self.meta, "created": self.created, "started": self.started,
                "finished": self.finished}

    @classmethod
    def from_record(cls, rec: dict[str, Any]) -> "_Job":
        return cls(id=str(rec["job_id"]), kind=str(rec.get("kind", "")), state=str(rec.get("state", FAILED)),
                   done=int(rec.get("done") or 0), total=int(rec.get("total") or 0),
                   message=str(rec.get("message") or ""), result=rec.get("result"), error=rec.get("error"),
                   created=float(rec.get("created") or time.time()), started=rec.get("started"),
                   finished=rec.get("finished"), meta=dict(rec.get("meta") or {}))

    def snapshot(self) -> dict[str, Any]:
        if self.state == DONE:
            frac = 1.0
        elif self.total > 0:
            frac = min(1.0, max(0.0, self.done / self.total))
        else:
            frac = 0.0
        return {
            "job_id": self.id,
            "kind": self.kind,
            "state": self.state,
            "progress": round(frac, 4),
            "done": self.done,
            "total": self.total,
            "message": self.message,
            "result": self.result,
            "error": self.error,
            "elapsed_s": round((self.finished or time.time()) - (self.started or self.created), 3),
        }


class JobContext:
    """What a job function gets to report progress and notice cancellation."""

    def __init__(self, runner: "JobRunner", job: _Job):
        self._runner = runner
        self._job = job
        self.job_id = job.id

    def progress(self, done: int, total: int = 0, message: str = "") -> None:
        with self._runner._lock:
            self._job.done = int(done)
            if total:
                self._job.total = int(total)
            if message:
                self._job.message = str(message)
        self._runner._save(self._job)

    def cancelled(self) -> bool:
        return self._job.cancel_event.is_set()

    def check(self) -> None:
        if self.cancelled():
            raise JobCancelled(f"job {self.job_id} was cancelled")


class JobRunner:
    def __init__(self, max_workers: int = 1, persist: Callable[[str, dict | None], None] | None = None):
        self._pool = ThreadPoolExecutor(max_workers=max(1, min(2, max_workers)), thread_name_prefix="pvfx-job")
        self._lock = threading.Lock()
        self._jobs: dict[str, _Job] = {}
        self._persist = persist
        self._persist_lock = threading.Lock()

    def submit(self, kind: str, fn: Callable[..., Any], *args, meta: dict[str, Any] | None = None, **kwargs) -> str:
        """Queue ``fn(ctx, *args, **kwargs)``; returns the job id at once (once its record is saved)."""
        with self._lock:
            job_id = f"job_{secrets.token_hex(4)}"
            while job_id in self._jobs:
                job_id = f"job_{secrets.token_hex(4)}"
            job = _Job(job_id, kind, message="queued", meta=dict(meta or {}))
            if self._persist is not None:
                self._persist(job_id, job.record())  # raises (nothing queued) when it cannot be saved
            self._jobs[job_id] = job
            self._forget_old()
        job.future = self._pool.submit(self._run, job, fn, args, kwargs)
        return job_id

    def restore(self, records: list[dict[str, Any]],
                list_written: Callable[[dict[str, Any]], list[str]] | None = None) -> list[str]:
        """Bring back saved job records; those that were queued or running become ``interrupted``
        (``list_written(record)`` names the files they had finished). Returns the ids marked interrupted."""
        interrupted = []
        for rec in records:
            try:
                job = _Job.from_record(rec)
            except (KeyError, TypeError, ValueError):
                continue
            if job.state not in FINISHED:
                was = job.state
                job.state, job.finished = INTERRUPTED, time.time()
                written = list_written(rec) if list_written is not None else []
                job.result = {"files": written, "complete": False}
                job.message = (f"interrupted: the server stopped while this job was {was} "
                               f"({job.done}/{job.total or '?'} done); "
                               + (f"{len(written)} finished file(s) are listed in result.files; " if written
                                  else "nothing was written; ")
                               + "export again to redo it")
                interrupted.append(job.id)
                self._save(job, force=True)
            with self._lock:
                self._jobs[job.id] = job
        return interrupted

    def _save(self, job: _Job, force: bool = False) -> None:
        """Persist a job's record (progress at most once a second); a failure is logged, not raised:
        the job goes on, and its next state change tries again."""
        if self._persist is None:
            return
        now = time.monotonic()
        if not force and now - job.persisted_at < PERSIST_EVERY_S:
            return
        job.persisted_at = now
        try:
            with self._persist_lock:  # records reach the disk in the order their states were taken
                with self._lock:
                    record = job.record()
                self._persist(job.id, record)
        except Exception as exc:  # noqa: BLE001 - a full disk must not kill the export
            log.warning("could not save job %s: %s", job.id, exc)

    def _run(self, job: _Job, fn, args, kwargs) -> None:
        with self._lock:
            cancelled = job.cancel_event.is_set()
            if cancelled:
                job.state, job.message, job.finished = CANCELLED, "cancelled before it started", time.time()
            else:
                job.state, job.started, job.message = RUNNING, time.time(), "running"
        if cancelled:
            self._save(job, force=True)
            return
        self._save(job, force=True)
        ctx = JobContext(self, job)
        try:
            result = fn(ctx, *args, **kwargs)
        except (JobCancelled, ExportCancelled) as exc:
            self._finish(job, CANCELLED, message=str(exc))
        except PvfxError as exc:
            self._finish(job, FAILED, error=str(exc))
        except Exception as exc:  # noqa: BLE001 - a bug: log the traceback, show one line
            log.exception("job %s (%s) failed", job.id, job.kind)
            self._finish(job, FAILED, error=f"{type(exc).__name__}: {exc}")
        else:
            if job.cancel_event.is_set():  # finished anyway; the result stands but say so
                self._finish(job, DONE, result=result, message="finished (cancel came too late)")
            else:
                self._finish(job, DONE, result=result, message="done")

    def _finish(self, job: _Job, state: str, result: Any = None, error: str | None = None, message: str | None = None):
        with self._lock:
            job.state = state
            job.result = result
            job.error = error
            job.message = message if message is not None else (error or state)
            job.finished = time.time()
        self._save(job, force=True)

    def _forget_old(self) -> None:
        finished = [j for j in self._jobs.values() if j.state in FINISHED]
        for j in sorted(finished, key=lambda j: j.finished or 0)[: max(0, len(finished) - KEEP_FINISHED)]:
            del self._jobs[j.id]
            if self._persist is not None:
                try:
                    self._persist(j.id, None)
                except Exception as exc:  # noqa: BLE001
                    log.warning("could not forget job %s: %s", j.id, exc)

    def _get(self, job_id: str) -> _Job:
        job = self._jobs.get(job_id)
        if job is None:
            raise NotFoundError(f"no job {job_id!r}; list_jobs shows the known ones")
        return job

    def status(self, job_id: str) -> dict[str, Any]:
        with self._lock:
            return self._get(job_id).snapshot()

    def meta(self, job_id: str) -> dict[str, Any] | None:
        """What the submitter kept with the job (None for an unknown id)."""
        with self._lock:
            job = self._jobs.get(job_id)
            return dict(job.meta) if job is not None else None

    def cancel(self, job_id: str) -> dict[str, Any]:
        """Ask a job to stop: a queued job never starts; a running one stops at its next check."""
        with self._lock:
            job = self._get(job_id)
            if job.state not in FINISHED:
                job.cancel_event.set()
                if job.state == QUEUED and job.future is not None and job.future.cancel():
                    job.state, job.message, job.finished = CANCELLED, "cancelled before it started", time.time()
                elif job.state == RUNNING:
                    job.message = "cancelling"
            snap = job.snapshot()
        self._save(job, force=True)
        return snap

    def list(self) -> list[dict[str, Any]]:
        with self._lock:
            return [j.snapshot() for j in sorted(self._jobs.values(), key=lambda j: j.created)]

    def wait(self, job_id: str, timeout: float | None = None) -> dict[str, Any]:
        """Block until the job finished (or ``timeout``); returns its status."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            st = self.status(job_id)
            if st["state"] in FINISHED:
                return st
            if deadline is not None and time.monotonic() >= deadline:
                return st
            time.sleep(0.01)

    def shutdown(self, cancel: bool = True) -> None:
        if cancel:
            with self._lock:
                for j in self._jobs.values():
                    j.cancel_event.set()
        self._pool.shutdown(wait=True, cancel_futures=cancel)
        with self._lock:  # futures dropped by cancel_futures never ran _run
            dropped = [j for j in self._jobs.values() if j.state == QUEUED]
            for j in dropped:
                j.state, j.message, j.finished = CANCELLED, "cancelled at shutdown", time.time()
        for j in dropped:
            self._save(j, force=True)

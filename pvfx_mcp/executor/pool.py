"""Worker processes: start (a fresh interpreter, never fork), talk, kill; how many to run.

A worker is ``python -s -P -m pvfx_mcp.executor.worker_main`` with a minimal
environment (no server configuration or secrets), a Unix socket for control
messages and shared-memory file descriptors, stdout/stderr to /dev/null. Its
options (JSON on the command line) carry the parent's ctx registry and, for
tests only, protections to leave out (``SIMULATE_MISSING``).
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from pvfx_mcp.executor import contract as C
from pvfx_mcp.executor import ipc

_PKG_PARENT = str(Path(__file__).resolve().parents[2])
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
                "VECLIB_MAXIMUM_THREADS", "BLIS_NUM_THREADS")
READY_TIMEOUT_S = 60.0
MAX_POOL = 8
try:
    _CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
except (ValueError, OSError, AttributeError):
    _CLOCK_TICKS = 100
BUSY_WORKER_BYTES = 3 << 29  # what a worker busy on a big scene may hold (1.5 GiB), for sizing the pool
# A sample that has used YIELD_AFTER_S of CPU yields the CPU: its worker runs YIELD_NICE steps below the
# server (and stays there until a quick field needs it: ``FieldExecutor._take_worker``), so a slow field (a second a sample) takes what the server's render threads
# and other sessions' quick fields leave, and does not slow their calls. Alone on the machine it still
# gets a whole core (the scheduler only weighs tasks that compete). Field time is CPU time
# (``executor._SampleClock``), so a field that waits does not time out for it. ``PVFX_FIELD_YIELD_AFTER_S``
# overrides the threshold (0: never).
YIELD_AFTER_S = 0.25
YIELD_NICE = 15
# Tests set this to simulate a machine without some protections (names from contract.PROTECTIONS):
# workers started afterwards skip them, and the probes report them missing.
SIMULATE_MISSING: frozenset = frozenset()


def default_pool_size() -> int:
    """Field workers for this machine: one per usable CPU, fewer if memory is short, at most MAX_POOL.
    ``PVFX_FIELD_WORKERS`` overrides it."""
    env = os.environ.get("PVFX_FIELD_WORKERS", "").strip()
    if env.isdigit() and int(env) > 0:
        return min(int(env), 64)
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    try:
        mem = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        mem = 0
    by_memory = max(1, mem // BUSY_WORKER_BYTES) if mem > 0 else cpus
    return max(1, min(cpus, by_memory, MAX_POOL))


def worker_options() -> dict:
    extra = [{"name": f.name, "kind": f.kind, "doc": f.doc, "dtype": f.dtype, "shape": list(f.shape),
              "missing": f.missing} for f in C.ctx_registry() if f.extra]
    return {"ctx_fields": extra, "skip": sorted(SIMULATE_MISSING)}


def yield_after_s() -> float | None:
    """CPU seconds into a sample after which its worker yields the CPU (None: never)."""
    env = os.environ.get("PVFX_FIELD_YIELD_AFTER_S", "").strip()
    try:
        value = float(env) if env else YIELD_AFTER_S
    except ValueError:
        value = YIELD_AFTER_S
    return value if value > 0 and value == value else None


def _write_autogroup_nice(pid: int, nice: int) -> bool:
    """Linux's autogroup scheduling (on by default) weighs each session's processes as one group, and a
    worker leads its own session: only its group's nice sets it below the server, not its own."""
    try:
        with open(f"/proc/{pid}/autogroup", "w") as f:
            f.write(str(nice))
        return True
    except OSError:  # no autogroups here, or (unprivileged) a second write within 100 ms: EAGAIN
        return False


class WorkerGone(Exception):
    """The worker died or closed its channel."""


def _worker_env() -> dict:
    env = {"PYTHONPATH": _PKG_PARENT, "PYTHONDONTWRITEBYTECODE": "1", "PYTHONHASHSEED": "0",
           "LC_ALL": "C.UTF-8", "PATH": "/usr/bin:/bin"}
    env.update({v: "1" for v in _THREAD_VARS})
    return env


class Worker:
    """One worker process and its channel."""

    def __init__(self, memory_limit_bytes: int, options: dict | None = None):
        parent_sock, child_sock = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock = parent_sock
        self.segments_known: dict = {}  # segment id -> generation mapped by this worker
        self.jobs = 0
        self.ready = False
        self.landlock_abi = 0
        self.protections: dict = {}
        self.lowered = False  # running below the server's priority (lower_priority)
        options = worker_options() if options is None else options
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-s", "-P", "-m", "pvfx_mcp.executor.worker_main",
                 str(child_sock.fileno()), str(int(memory_limit_bytes)), json.dumps(options)],
                pass_fds=(child_sock.fileno(),), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL, env=_worker_env(), cwd="/", close_fds=True, start_new_session=True)
        finally:
            child_sock.close()
        self.pid = self.proc.pid

    def wait_ready(self, timeout: float = READY_TIMEOUT_S) -> None:
        if self.ready:
            return
        msg, _ = self.recv(time.monotonic() + timeout)
        if msg.get("type") != "ready":
            raise WorkerGone("worker did not start")
        self.landlock_abi = int(msg.get("landlock_abi", 0))
        got = msg.get("protections")
        self.protections = {k: bool(got.get(k)) for k in C.PROTECTIONS} if isinstance(got, dict) else {}
        self.ready = True

    def send(self, msg: dict, fds=()) -> None:
        try:
            ipc.send(self.sock, msg, fds)
        except OSError as e:
            raise WorkerGone(str(e)) from None

    def recv(self, deadline: float | None):
        """Next message, or TimeoutError at the deadline (monotonic), or WorkerGone."""
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            r, _, _ = select.select([self.sock], [], [], left)
            if not r:
                raise TimeoutError
        try:
            return ipc.recv(self.sock)
        except (ipc.ChannelClosed, OSError) as e:
            raise WorkerGone(str(e)) from None

    def alive(self) -> bool:
        return self.proc.poll() is None

    def cpu_seconds(self) -> float | None:
        """CPU time the process has used so far (user + system, all threads), or None where the
        system does not say (no /proc): field time is then measured on the wall clock."""
        try:
            with open(f"/proc/{self.pid}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            return None
        # the command name (field 2) may hold spaces: the fields after it start past its ")"
        fields = stat[stat.rfind(b")") + 2:].split()
        try:
            return (int(fields[11]) + int(fields[12])) / _CLOCK_TICKS
        except (IndexError, ValueError):
            return None

    def lower_priority(self, nice: int = YIELD_NICE) -> None:
        """Runs the worker ``nice`` steps below the server: its autogroup where the system schedules by
        autogroup, and the process itself where it does not (in a container or a CPU cgroup, where
        autogroups have no effect)."""
        if self.lowered:
            return
        self.lowered = True
        _write_autogroup_nice(self.pid, nice)
        try:
            os.setpriority(os.PRIO_PROCESS, self.pid, os.getpriority(os.PRIO_PROCESS, 0) + nice)
        except OSError:
            pass

    def restore_priority(self) -> bool:
        """Back to the server's priority. False where the system refuses (an unprivileged process may not
        lower a nice value again): the worker should then be replaced."""
        if not self.lowered:
            return True
        try:
            os.setpriority(os.PRIO_PROCESS, self.pid, os.getpriority(os.PRIO_PROCESS, 0))
        except OSError:
            return False
        if os.path.exists(f"/proc/{self.pid}/autogroup") and not _write_autogroup_nice(self.pid, 0):
            return False
        self.lowered = False
        return True

    def exit_signal(self, wait: float = 1.0) -> int | None:
        """The signal that ended the process (waiting up to ``wait`` s for it to be reaped), else None."""
        try:
            rc = self.proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            rc = None
        return -rc if rc is not None and rc < 0 else None

    def kill(self) -> None:
        """SIGKILL and reap (returns once the process is gone)."""
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass
        self.sock.close()

    def close(self) -> None:
        if self.alive():
            try:
                ipc.send(self.sock, {"type": "exit"})
                self.proc.wait(timeout=0.5)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self.kill()


class SpareWorker:
    """Keeps one started worker in reserve so a replacement after a kill is instant."""

    def __init__(self, memory_limit_bytes: int, on_ready=None):
        self.memory_limit_bytes = memory_limit_bytes
        self.on_ready = on_ready  # called with each worker once it is ready (the executor logs protections)
        self._lock = threading.Lock()
        self._spare: Worker | None = None
        self._thread: threading.Thread | None = None
        self._closed = False

    def _start(self) -> None:
        try:
            w = Worker(self.memory_limit_bytes)
            w.wait_ready()
        except (WorkerGone, TimeoutError, OSError):
            return
        if self.on_ready is not None:
            self.on_ready(w)
        with self._lock:
            if self._closed or self._spare is not None:
                w.close()
            else:
                self._spare = w

    def refill(self) -> None:
        with self._lock:
            if self._closed or self._spare is not None or (self._thread and self._thread.is_alive()):
                return
            self._thread = threading.Thread(target=self._start, name="pvfx-spare-worker", daemon=True)
            self._thread.start()

    def take(self) -> Worker:
        """A ready worker: the spare if it is (or soon is) ready, else a fresh one; then refill."""
        t = self._thread
        if t is not None and t.is_alive():
            t.join(timeout=READY_TIMEOUT_S)
        with self._lock:
            w, self._spare = self._spare, None
        if w is None or not w.alive():
            w = Worker(self.memory_limit_bytes)
            w.wait_ready()
            if self.on_ready is not None:
                self.on_ready(w)
        self.refill()
        return w

    def close(self) -> None:
        with self._lock:
            self._closed = True
            w, self._spare = self._spare, None
        if w is not None:
            w.close()

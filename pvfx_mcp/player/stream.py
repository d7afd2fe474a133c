"""A frame stream: the static scene once, then the dynamic Gaussians of each frame, in chunks.

The input is generic: a static cloud (Gaussians that never change) and an
iterator of per-frame dynamic clouds, each with any number of Gaussians (a
selection moved by fields today; tracks with emitters later). The static
part is quantised on a fine grid (``grid``); frames on ``frame_grid``, which
may be coarser (moving splats need less precision than the scene, and each
bit less saves about 1/8 byte per coordinate per frame).

A background thread encodes records (``encoding``) as frames are computed
and packs them into chunks of at most ``CHUNK_BYTES`` (base64 in a tool
result stays under 1 MB). ``chunk(i)`` waits until chunk ``i`` exists, so a
page can start playing while later frames are still being made. A chunk is
``b"PVFC" u32 n`` then ``n`` times ``u32 length, record``.
"""

from __future__ import annotations

import logging
import struct
import threading
import time
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from pvfx_mcp.errors import PvfxError
from pvfx_mcp.player import encoding as enc
from pvfx_mcp.scene import GaussianCloud

log = logging.getLogger(__name__)

CHUNK_BYTES = 700_000  # raw; base64 makes it 933 kB, under the ~1 MB a client accepts in one result
CHUNK_MAGIC = b"PVFC"


class StreamFailed(PvfxError):
    """Making the frames failed (the field raised, or the stream was closed)."""


def cloud_quantised(cloud: GaussianCloud, grid: enc.Grid, previous_rot=None) -> enc.Quantised:
    return enc.quantise(cloud.means, cloud.quats, cloud.scales, cloud.base_rgb(), cloud.opacities, grid,
                        previous_rot=previous_rot)


def pack_chunk(records: list[bytes]) -> bytes:
    parts = [CHUNK_MAGIC, struct.pack("<I", len(records))]
    for r in records:
        parts += [struct.pack("<I", len(r)), r]
    return b"".join(parts)


def unpack_chunk(data: bytes) -> list[bytes]:
    if data[:4] != CHUNK_MAGIC:
        raise ValueError("not a pvfx player chunk")
    (n,), pos, out = struct.unpack_from("<I", data, 4), 8, []
    for _ in range(n):
        (size,) = struct.unpack_from("<I", data, pos)
        out.append(data[pos + 4:pos + 4 + size])
        pos += 4 + size
    return out


@dataclass
class StreamStats:
    records: int = 0
    bytes: int = 0
    frames_done: int = 0
    started: float = field(default_factory=time.perf_counter)
    finished: float | None = None


class FrameStream:
    """Chunks of one animation's frames, produced in the background."""

    def __init__(self, static: GaussianCloud, frames: Iterable[GaussianCloud], n_frames: int, grid: enc.Grid,
                 frame_grid: enc.Grid | None = None, chunk_bytes: int = CHUNK_BYTES, start: bool = True):
        self.grid = grid
        self.frame_grid = frame_grid or grid
        self.n_frames = n_frames
        self.chunk_bytes = chunk_bytes
        self.stats = StreamStats()
        self._static, self._frames = static, frames
        self._chunks: list[bytes] = []
        self._pending: list[bytes] = []
        self._pending_size = 0
        self._done = False
        self._error: str | None = None
        self._closed = False
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="pvfx-player-stream", daemon=True)
        if start:
            self._thread.start()

    # ------------------------------------------------------------------ consumer side
    def chunk(self, index: int, timeout: float = 30.0) -> tuple[bytes, bool]:
        """Chunk ``index`` and whether it is the last; waits for it. Raises StreamFailed or InvalidArgument."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while index >= len(self._chunks) and not self._done and self._error is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise StreamFailed(f"chunk {index} is not ready after {timeout:g} s; ask again")
                self._cond.wait(left)
            if index < len(self._chunks):
                return self._chunks[index], self._done and index == len(self._chunks) - 1
            if self._error is not None:
                raise StreamFailed(self._error)
            from pvfx_mcp.errors import InvalidArgument

            raise InvalidArgument(f"this stream has {len(self._chunks)} chunks (0-{len(self._chunks) - 1})")

    def all_chunks(self, timeout: float = 600.0) -> list[bytes]:
        """Every chunk (waits for the producer to finish)."""
        out, i = [], 0
        while True:
            data, last = self.chunk(i, timeout)
            out.append(data)
            if last:
                return out
            i += 1

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for every frame; True once done. Raises StreamFailed if making them failed."""
        with self._cond:
            self._cond.wait_for(lambda: self._done or self._error is not None, timeout)
            if self._error is not None:
                raise StreamFailed(self._error)
            return self._done

    @property
    def done(self) -> bool:
        return self._done

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def run_here(self) -> None:
        """Produce in the calling thread (exports, benchmarks)."""
        self._run()

    # ------------------------------------------------------------------ producer side
    def _emit(self, record: bytes) -> None:
        if self._closed:
            raise StreamFailed("the stream was closed")
        if self._pending and self._pending_size + len(record) + 4 > self.chunk_bytes - 8:
            self._flush()
        self._pending.append(record)
        self._pending_size += len(record) + 4
        self.stats.records += 1
        self.stats.bytes += len(record)

    def _flush(self) -> None:
        if not self._pending:
            return
        data = pack_chunk(self._pending)
        self._pending, self._pending_size = [], 0
        with self._cond:
            self._chunks.append(data)
            self._cond.notify_all()

    def _segments(self, kind: int, frame: int, q: enc.Quantised, grid: enc.Grid, mode: int,
                  pred: enc.Quantised | None):
        for off in range(0, max(q.n, 1), enc.SEGMENT):
            stop = min(q.n, off + enc.SEGMENT)
            self._emit(enc.encode_record(kind, frame, q.n, off, q.segment(off, stop), grid, mode,
                                         pred.segment(off, stop) if pred is not None else None))

    def _run(self) -> None:
        try:
            static = cloud_quantised(self._static, self.grid)
            self._segments(enc.KIND_STATIC, 0, static, self.grid, enc.PRED_NONE, None)
            prev = prev2 = None
            for f, cloud in enumerate(self._frames):
                if prev is not None and prev.n != cloud.n:  # another count (generated Gaussians): a key frame
                    prev = prev2 = None
                q = cloud_quantised(cloud, self.frame_grid, previous_rot=prev.rot if prev is not None else None)
                mode, pred = enc.predicted_set(prev, prev2)
                q = enc.apply_deadband(q, pred)
                self._segments(enc.KIND_FRAME, f, q, self.frame_grid, mode, pred)
                prev2, prev = prev, q
                self.stats.frames_done = f + 1
                if f == 0:
                    self._flush()  # the first frame goes out at once: the page can show it
            self._flush()
            with self._cond:
                self._done = True
                self.stats.finished = time.perf_counter()
                self._cond.notify_all()
        except Exception as exc:  # noqa: BLE001 - the page and the log get one clean line
            message = str(exc) if isinstance(exc, PvfxError) else f"{type(exc).__name__}: {exc}"
            if not isinstance(exc, PvfxError):
                log.exception("player stream failed")
            with self._cond:
                self._error = f"making the frames failed: {message}"
                self._cond.notify_all()


def decode_chunks(chunks: list[bytes]) -> dict:
    """Reference decoder of a whole stream: {"static": Quantised, "frames": [Quantised, ...]} (tests, tools)."""
    static_parts, frames, current = [], [], []
    prev = prev2 = None

    def assemble(parts):
        return enc.Quantised(*(np.concatenate([getattr(p, k) for p in parts]) for k in
                               ("pos", "rot", "scale", "rgb", "opacity")))

    for data in chunks:
        for record in unpack_chunk(data):
            kind, frame, total, offset, count = enc.HEADER.unpack_from(zlib.decompress(record), 0)[1:6]
            if kind == enc.KIND_STATIC:
                static_parts.append(enc.decode_record(record, None)[1])
                continue
            if prev is not None and prev.n != total:
                prev = prev2 = None
            _, pred = enc.predicted_set(prev, prev2)
            _, q = enc.decode_record(record, pred.segment(offset, offset + count) if pred is not None else None)
            current.append(q)
            if offset + count >= total:
                frames.append(assemble(current))
                current = []
                prev2, prev = prev, frames[-1]
    return {"static": assemble(static_parts) if static_parts else None, "frames": frames}

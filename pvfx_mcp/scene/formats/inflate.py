"""Bounded decompression: never more output than the caller asked for.

``gzip.open(...).read()`` or ``zlib.decompress`` inflate whatever the stream
holds (a 1 MB bomb is 1 GB). These readers take an exact byte count, worked
out from a header the caller has already checked against ``ReadLimits``, and
stop there: a bomb costs at most that many bytes and the time to make them.
"""

from __future__ import annotations

import io
import zlib
from pathlib import Path
from typing import BinaryIO

from pvfx_mcp.errors import SceneFormatError

CHUNK = 1 << 18
GZIP_MAGIC = b"\x1f\x8b"


class BoundedGunzip:
    """Read a gzip stream (one or more members) in pieces of a stated size."""

    def __init__(self, f: BinaryIO, path: Path):
        self._f = f
        self._path = path
        self._d = zlib.decompressobj(16 + zlib.MAX_WBITS)
        self.produced = 0

    def read(self, n: int) -> bytes:
        """Exactly ``n`` bytes, or fewer where the stream ends first."""
        out = bytearray()
        try:
            while len(out) < n:
                data = self._d.unconsumed_tail
                if not data:
                    if self._d.eof:
                        rest = self._d.unused_data
                        if not rest.startswith(GZIP_MAGIC):
                            break  # trailing bytes after the last member are not data
                        self._d = zlib.decompressobj(16 + zlib.MAX_WBITS)
                        data = rest
                    else:
                        data = self._f.read(CHUNK)
                        if not data:
                            break
                out += self._d.decompress(data, n - len(out))
        except zlib.error as exc:
            raise SceneFormatError(f"{self._path}: corrupt gzip data ({exc})") from None
        self.produced += len(out)
        return bytes(out)


def zstd_exact(path: Path, compressed: bytes | memoryview, expected: int, what: str) -> bytes:
    """Decompress one zstd stream that must hold exactly ``expected`` bytes (no more is ever produced)."""
    import zstandard

    try:
        reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(compressed), read_across_frames=True)
        parts, have = [], 0
        while have < expected:
            piece = reader.read(expected - have)
            if not piece:
                break
            parts.append(piece)
            have += len(piece)
        extra = reader.read(1) if have == expected else b""
    except zstandard.ZstdError as exc:
        raise SceneFormatError(f"{path}: corrupt zstd data in the {what} stream ({exc})") from None
    if have != expected:
        raise SceneFormatError(
            f"{path}: the {what} stream holds {have:,} bytes where the header promises {expected:,} (truncated?)"
        )
    if extra:
        raise SceneFormatError(f"{path}: the {what} stream inflates to more than the header promises ({expected:,} bytes)")
    return b"".join(parts)

"""Size limits every scene reader checks *before* it allocates.

A header can promise anything: 10^12 vertices, a gzip stream that inflates a
thousandfold, a 16383 x 16383 WebP. Each reader turns what the header claims
into a byte or element count and asks these limits first, so a hostile file
is answered at once (well under 10 s, the process under 1.5 GB) and an honest
but huge one is refused with the setting that lets it through.

Every limit can be raised from the environment (read at each load, so a
running server follows ``PVFX_MAX_GAUSSIANS`` set before it started).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields
from pathlib import Path

from pvfx_mcp.errors import SceneFormatError

ENV_PREFIX = "PVFX_"
MiB = 1 << 20


@dataclass(frozen=True)
class ReadLimits:
    # Gaussians in one scene. 10 M at SH degree 3 is ~2.7 GB in memory; room captures are 1-6 M.
    max_gaussians: int = 10_000_000
    # ASCII PLY parses at ~45 MB/s: larger files would take minutes, binary PLY is the fix.
    max_ascii_bytes: int = 256 * MiB
    # A PLY header (the text up to end_header) is a few KB; 1 MiB allows thousands of comments.
    max_header_bytes: int = 1 * MiB
    # SOG meta.json holds two 256-entry codebooks: kilobytes.
    max_meta_bytes: int = 16 * MiB
    # Decompressed / compressed size. Quantised splat data shrinks 1.3-7x under gzip or zstd;
    # zero-filled bombs shrink 1000x.
    max_ratio: int = 32

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None) -> "ReadLimits":
        env = os.environ if environ is None else environ
        values = {}
        for f in fields(cls):
            key = ENV_PREFIX + f.name.upper()
            if key in env:
                try:
                    values[f.name] = int(env[key])
                except ValueError:
                    raise SceneFormatError(f"{key}={env[key]!r} is not an integer") from None
                if values[f.name] <= 0:
                    raise SceneFormatError(f"{key} must be positive, not {env[key]}")
        return cls(**values)

    def check_count(self, path: Path | str, count: int, what: str = "Gaussians") -> None:
        """Refuse a claimed element count above the cap (before anything is allocated)."""
        if count > self.max_gaussians:
            raise SceneFormatError(
                f"{path}: the file claims {count:,} {what}, more than the limit of {self.max_gaussians:,} "
                "(set PVFX_MAX_GAUSSIANS to load larger scenes)"
            )

    def check_ratio(self, path: Path | str, expanded: int, compressed: int, what: str) -> None:
        """Refuse data that would inflate more than ``max_ratio`` times (a decompression bomb)."""
        if expanded > self.max_ratio * max(compressed, 1) + 64 * 1024:
            raise SceneFormatError(
                f"{path}: {what} would inflate {compressed:,} bytes to {expanded:,} "
                f"({expanded / max(compressed, 1):,.0f}x, more than the {self.max_ratio}x real splat data "
                "reaches): refused as a decompression bomb (PVFX_MAX_RATIO raises the limit)"
            )


def current_limits() -> ReadLimits:
    return ReadLimits.from_env()

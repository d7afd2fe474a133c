"""What every reader returns, and small helpers they share."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene.model import GaussianCloud

HEAD_BYTES = 64 * 1024  # enough to sniff any format's magic and a PLY header's element lines


@dataclass
class Decoded:
    """A reader's result: the cloud in the file's own frame, before the dirty-data pass."""

    cloud: GaussianCloud
    label_names: dict[int, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    detail: str = ""  # e.g. "SPZ v3", "SOG v2 (bundled)": said in the load notes


def read_head(path: Path, n: int = HEAD_BYTES) -> bytes:
    with open(path, "rb") as f:
        return f.read(n)


def file_size(path: Path) -> int:
    return path.stat().st_size


def need_bytes(path: Path, what: str, need: int, have: int) -> None:
    if need > have:
        raise SceneFormatError(
            f"{path}: truncated {what}: the header promises {need:,} bytes of data but there are only {have:,}"
        )


def check_parent(path: Path) -> None:
    if not path.parent.is_dir():
        raise SceneFormatError(f"cannot write {path}: directory {path.parent} does not exist")


def sh_from_rest(dc: np.ndarray, rest_channel_major: np.ndarray | None) -> np.ndarray:
    """(N, K, 3) SH from f_dc (N, 3) and f_rest laid out channel-major (N, 3 * (K - 1))."""
    n = dc.shape[0]
    k_rest = 0 if rest_channel_major is None else rest_channel_major.shape[1] // 3
    sh = np.empty((n, 1 + k_rest, 3), np.float32)
    sh[:, 0, :] = dc
    for c in range(3):
        if k_rest:
            sh[:, 1:, c] = rest_channel_major[:, c * k_rest:(c + 1) * k_rest]
    return sh

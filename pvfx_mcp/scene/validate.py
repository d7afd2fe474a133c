"""Checks shared by the scene readers: finite values, clear messages."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pvfx_mcp.errors import SceneFormatError

SUPPORTED_EXTENSIONS = (".ply", ".splat")


def check_readable_file(path: Path) -> None:
    """Missing, directory, empty: say so before any parser sees it."""
    if not path.exists():
        raise SceneFormatError(f"{path}: no such file")
    if path.is_dir():
        raise SceneFormatError(f"{path}: is a directory, expected a .ply or .splat file")
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise SceneFormatError(f"{path}: cannot read ({exc.strerror})") from None
    if size == 0:
        raise SceneFormatError(f"{path}: the file is empty")


def check_finite(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Raise naming every property that holds NaN or Inf, with counts."""
    bad = []
    for name, arr in arrays.items():
        if not np.issubdtype(arr.dtype, np.floating):
            continue
        nonfinite = ~np.isfinite(arr)
        if nonfinite.any():
            rows = int(nonfinite.reshape(arr.shape[0], -1).any(axis=1).sum()) if arr.ndim > 1 else int(nonfinite.sum())
            bad.append(f"{rows} in '{name}'")
    if bad:
        raise SceneFormatError(
            f"{path}: non-finite values (NaN or Inf) in Gaussians: " + ", ".join(bad)
            + "; clean the file (drop those Gaussians) and load it again"
        )

"""Atomic file writes: a reader (or a restarted server) sees the old file or
the new one, never a half-written one.

The bytes go to a temp file in the destination's own directory (so the final
``os.replace`` is a rename within one filesystem), are fsynced, then renamed
over the destination; the directory is fsynced too so the rename itself
survives a power cut, not just a killed process. Temp files are named
``.<name>.<random>.tmp`` so loaders can skip leftovers of a crash.
"""

from __future__ import annotations

import os
import secrets
import time
from pathlib import Path

TEMP_SUFFIX = ".tmp"


def is_temp_name(name: str) -> bool:
    """A temp file of an atomic write (``.x.json.1a2b3c4d.tmp`` or, with the
    kept suffix, ``.x.mp4.1a2b3c4d.tmp.mp4``)."""
    return name.startswith(".") and (name.endswith(TEMP_SUFFIX) or f"{TEMP_SUFFIX}." in name)


def temp_path_for(dest: Path, keep_suffix: bool = False) -> Path:
    """A fresh temp path beside ``dest``.

    ``keep_suffix`` appends the destination's suffix after ``.tmp`` for
    writers that pick a format from the extension (ffmpeg, PLY writers);
    such files end in e.g. ``.tmp.mp4`` (``is_temp_name`` knows both forms).
    """
    name = f".{dest.name}.{secrets.token_hex(4)}{TEMP_SUFFIX}"
    if keep_suffix and dest.suffix:
        name += dest.suffix
    return dest.with_name(name)


def fsync_dir(directory: Path) -> None:
    if os.name != "posix":  # directories cannot be opened for fsync on Windows
        return
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path_for(dest)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(dest.parent)
    return dest


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def commit_temp(tmp: Path, dest: Path) -> Path:
    """Finish an atomic write whose temp file another writer produced
    (ffmpeg, a PLY writer): fsync it, rename it over ``dest``."""
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, dest)
    fsync_dir(dest.parent)
    return dest


def atomic_unlink(path: str | os.PathLike) -> bool:
    """Remove a file (a rename-free operation is already atomic); True if it existed."""
    p = Path(path)
    try:
        p.unlink()
    except FileNotFoundError:
        return False
    fsync_dir(p.parent)
    return True


def remove_stale_temps(directory: Path, older_than_s: float = 600.0) -> int:
    """Delete temp files left by crashed writes, older than ``older_than_s``
    (younger ones may belong to a writer still running). Returns the count."""
    if not directory.is_dir():
        return 0
    now = time.time()
    removed = 0
    for p in directory.rglob(".*"):
        if not is_temp_name(p.name) or not p.is_file():
            continue
        try:
            if now - p.stat().st_mtime >= older_than_s:
                p.unlink()
                removed += 1
        except FileNotFoundError:
            pass
    return removed

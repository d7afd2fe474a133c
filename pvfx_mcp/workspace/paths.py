"""Path policy: which files the server may read, where it may write.

Reads (``load_scene``) are allowed only below the *allowed roots*:

* the directories given with the CLI flag ``--allow-root DIR`` (repeatable),
* plus the entries of ``PVFX_ALLOWED_ROOTS`` (separated by ``os.pathsep``,
  i.e. ``:`` on POSIX, ``;`` on Windows);
* when neither is given, the defaults: the current working directory and the
  user's home directory;
* the workspace directory is always allowed.

A path is checked after ``~`` expansion, making it absolute (relative paths
are taken from the current working directory) and resolving every symlink
and ``..``, so a symlink inside a root that points outside it is refused.

Writes never take a caller's path: ``safe_output_path(base, name)`` accepts a
plain relative name (letters, digits, ``. _ -``, optional sub-folders) and
returns a path inside ``base`` (the workspace's exports folder, say).
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from pvfx_mcp.errors import InvalidArgument, PvfxError

ENV_ALLOWED_ROOTS = "PVFX_ALLOWED_ROOTS"

_NAME_PART = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")
MAX_NAME_DEPTH = 3


class PathNotAllowed(PvfxError):
    """A path lies outside the allowed roots, or an output name is unsafe."""


def _resolve(path: str | os.PathLike, base: Path | None = None) -> Path:
    p = Path(os.path.expanduser(os.fspath(path)))
    if not p.is_absolute():
        p = (base or Path.cwd()) / p
    # strict=False: a missing file still resolves (the loader says "no such file").
    return p.resolve(strict=False)


def roots_from_env(environ: dict[str, str] | None = None) -> list[Path]:
    env = os.environ if environ is None else environ
    raw = env.get(ENV_ALLOWED_ROOTS, "")
    return [Path(os.path.expanduser(r)) for r in raw.split(os.pathsep) if r.strip()]


def default_roots() -> list[Path]:
    return [Path.cwd(), Path.home()]


@dataclass(frozen=True)
class AllowedRoots:
    """Resolved directories below which reads are allowed."""

    roots: tuple[Path, ...]

    @classmethod
    def configure(
        cls,
        cli_roots: Iterable[str | os.PathLike] = (),
        workspace: str | os.PathLike | None = None,
        environ: dict[str, str] | None = None,
    ) -> "AllowedRoots":
        """The policy described in the module docstring."""
        chosen = [Path(os.path.expanduser(os.fspath(r))) for r in cli_roots]
        chosen += roots_from_env(environ)
        if not chosen:
            chosen = default_roots()
        if workspace is not None:
            chosen.append(Path(workspace))
        return cls.of(chosen)

    @classmethod
    def of(cls, roots: Iterable[str | os.PathLike]) -> "AllowedRoots":
        resolved: list[Path] = []
        for r in roots:
            rp = _resolve(r)
            if rp not in resolved:
                resolved.append(rp)
        return cls(tuple(resolved))

    def allows(self, path: str | os.PathLike) -> bool:
        rp = _resolve(path)
        return any(rp == r or rp.is_relative_to(r) for r in self.roots)

    def check_read(self, path: str | os.PathLike) -> Path:
        """The resolved path if it lies below an allowed root, else PathNotAllowed."""
        if not os.fspath(path):
            raise InvalidArgument("empty path: give the path of a scene file")
        if "\x00" in os.fspath(path):
            raise InvalidArgument(f"path {os.fspath(path)!r} contains a NUL character; give a plain file path")
        rp = _resolve(path)
        if any(rp == r or rp.is_relative_to(r) for r in self.roots):
            check_file_type(rp)
            return rp
        shown = ", ".join(str(r) for r in self.roots) or "none"
        raise PathNotAllowed(
            f"{path} (resolved to {rp}) is outside the allowed roots ({shown}); "
            f"start the server with --allow-root DIR or set {ENV_ALLOWED_ROOTS}"
        )


def _kind(mode: int) -> str | None:
    """What a non-file, non-folder is (None for regular files and folders, which readers may open)."""
    for test, name in ((stat.S_ISFIFO, "named pipe (FIFO)"), (stat.S_ISSOCK, "socket"),
                       (stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device")):
        if test(mode):
            return name
    return None if stat.S_ISREG(mode) or stat.S_ISDIR(mode) else "special file"


def check_file_type(path: str | os.PathLike) -> None:
    """Refuse pipes, sockets and devices before anything opens them (opening a FIFO blocks until a
    writer comes; /dev/zero never ends). ``stat`` does not open the file, so it cannot block."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return  # missing or unreadable: the reader says so in its own words
    kind = _kind(mode)
    if kind is not None:
        raise PathNotAllowed(f"{path} is a {kind}, not a file: give the path of a saved file")


def open_regular_file(path: str | os.PathLike, max_bytes: int, what: str = "file"):
    """Open a regular file for reading (binary), refusing other file types and files over ``max_bytes``.

    The type is checked on the opened descriptor (no window for a swap to a FIFO after the check);
    ``O_NONBLOCK`` keeps the open itself from waiting on a pipe."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise PvfxError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise PvfxError(f"{path} is a folder, not a {what}") from None
    except (OSError, ValueError) as exc:
        raise PvfxError(f"{path}: cannot open the {what} ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise PvfxError(f"{path} is a folder, not a {what}")
        kind = _kind(st.st_mode)
        if kind is not None:
            raise PathNotAllowed(f"{path} is a {kind}, not a {what}: give the path of a saved file")
        if st.st_size > max_bytes:
            raise PvfxError(f"{path}: {st.st_size:,} bytes is more than a {what} may have ({max_bytes:,})")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def check_output_name(name: str) -> list[str]:
    """Split a relative output name into safe parts, or raise PathNotAllowed."""
    if not isinstance(name, str) or not name:
        raise PathNotAllowed("output name is empty: give a file name such as 'orbit.mp4'")
    if "\\" in name or "\x00" in name:
        raise PathNotAllowed(f"output name {name!r} contains a backslash or NUL; use '/' between folders")
    if name.startswith("/") or name.startswith("~") or re.match(r"^[A-Za-z]:", name):
        raise PathNotAllowed(
            f"output name {name!r} is absolute; outputs go into the workspace, give a relative name such as 'orbit.mp4'"
        )
    parts = name.split("/")
    if len(parts) > MAX_NAME_DEPTH:
        raise PathNotAllowed(f"output name {name!r} has more than {MAX_NAME_DEPTH} levels")
    for part in parts:
        if part in ("", ".", ".."):
            raise PathNotAllowed(f"output name {name!r} contains an empty, '.' or '..' part")
        if not _NAME_PART.match(part):
            raise PathNotAllowed(
                f"output name {name!r}: each part must start with a letter or digit and use only "
                "letters, digits, '.', '_' or '-' (at most 128 characters)"
            )
    return parts


def safe_output_path(
    base: str | os.PathLike,
    name: str,
    suffixes: Iterable[str] | None = None,
) -> Path:
    """A path for ``name`` inside ``base`` (created), never outside it.

    ``suffixes`` (e.g. ``(".mp4", ".gif")``) restricts the extension.
    """
    parts = check_output_name(name)
    if suffixes is not None:
        allowed = tuple(s.lower() for s in suffixes)
        if not parts[-1].lower().endswith(allowed):
            raise PathNotAllowed(f"output name {name!r} must end with one of {', '.join(allowed)}")
    base_r = _resolve(base)
    base_r.mkdir(parents=True, exist_ok=True)
    out = base_r.joinpath(*parts)
    # A symlink planted inside the workspace must not lead a write outside it.
    out_r = out.resolve(strict=False)
    if not out_r.is_relative_to(base_r):
        raise PathNotAllowed(f"output name {name!r} resolves outside the workspace ({out_r})")
    out_r.parent.mkdir(parents=True, exist_ok=True)
    return out_r

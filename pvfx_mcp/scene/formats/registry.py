"""The one list of scene formats: name -> reader, writer, description, how to recognise it.

Loading, saving, ``pvfx-mcp convert``, the CLI help, the MCP tool texts and
every "unknown format" message read this list; nothing else spells formats
out. A file is recognised by its name and checked by its first bytes: where
the bytes clearly say another format (a PLY named ``.spz``), the bytes win and
the load notes say so.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from pvfx_mcp.errors import PvfxError, SceneFormatError
from pvfx_mcp.scene.formats import compressed_ply, ply, sanitize, sog, spz, splat
from pvfx_mcp.scene.formats.base import Decoded, read_head
from pvfx_mcp.scene.formats.inflate import GZIP_MAGIC
from pvfx_mcp.scene.formats.limits import ReadLimits, current_limits
from pvfx_mcp.scene.formats.ply_header import is_ply
from pvfx_mcp.scene.model import GaussianCloud


@dataclass(frozen=True)
class SceneFormat:
    name: str  # "ply", "spz", ...: Scene.format and the CLI's word for it
    title: str
    suffixes: tuple[str, ...]  # matched against the end of the lower-cased file name, longest first
    description: str
    reader: Callable[[Path, ReadLimits], Decoded]
    writer: Callable[..., Path] | None = None
    sniff: Callable[[bytes], bool] | None = None  # True when the first bytes are unmistakably this format
    writes: str = ""  # what the writer produces

    @property
    def label(self) -> str:
        return "/".join(self.suffixes)


FORMATS: tuple[SceneFormat, ...] = (
    SceneFormat("ply", "3DGS PLY", (".ply",), "standard (Inria) 3DGS PLY, binary or ASCII, SH degree 0-3",
                ply.read, ply.write, sniff=lambda head: is_ply(head) and not compressed_ply.sniff(head),
                writes="binary little-endian PLY with every extra property; load -> save -> load is bit-exact"),
    SceneFormat("compressed-ply", "PlayCanvas compressed PLY", (".compressed.ply",),
                "PlayCanvas's chunked, quantised PLY", compressed_ply.read, sniff=compressed_ply.sniff),
    SceneFormat("splat", "antimatter15 .splat", (".splat",), "antimatter15 .splat (SH degree 0)",
                splat.read, splat.write, writes="32 bytes a Gaussian; SH above degree 0 is dropped"),
    SceneFormat("spz", "Niantic SPZ", (".spz",), "Niantic SPZ, versions 1-4 (Scaniverse, web viewers)",
                spz.read, spz.write, sniff=spz.sniff,
                writes=f"SPZ v{spz.WRITE_VERSION} (gzip, 24-bit positions, 8-bit attributes), axes as stored"),
    SceneFormat("sog", "PlayCanvas SOG", (".sog", "meta.json"),
                "PlayCanvas SOG v1/v2: a .sog file, or unbundled as a folder or its meta.json",
                sog.read, sniff=lambda head: sog.sniff_zip(head) or sog.sniff_meta(head)),
)
BY_NAME = {f.name: f for f in FORMATS}
UNSUPPORTED_HINT = "convert other formats with PlayCanvas's splat-transform"


@dataclass
class Loaded:
    """A file read through the registry, dirty data already dropped or clamped."""

    cloud: GaussianCloud  # the file's own frame
    label_names: dict[int, str]
    format: SceneFormat
    notes: list[str]  # what was read and what was done to it, in words for the model
    detail: str


# ---------------------------------------------------------------------------- words for people and models
def readable_text() -> str:
    """'.ply, .compressed.ply, .splat, .spz, .sog (or an unbundled SOG folder / meta.json)'."""
    return ", ".join(f.suffixes[0] for f in FORMATS) + " (or an unbundled SOG folder / meta.json)"


def writable_text() -> str:
    return ", ".join(f.suffixes[0] for f in FORMATS if f.writer)


def formats_table() -> str:
    """One line a format, for CLI help and documentation."""
    lines = []
    for f in FORMATS:
        rw = "read, write" if f.writer else "read"
        lines.append(f"  {f.label:<20} {rw:<12} {f.description}" + (f"; writes {f.writes}" if f.writes else ""))
    return "\n".join(lines)


# ---------------------------------------------------------------------------- recognising a file
def check_path_text(path: Path | str) -> None:
    if "\x00" in str(path):
        raise SceneFormatError(f"{str(path)!r}: the path contains a NUL byte; give the file's real path")


def format_for_name(name: str) -> SceneFormat | None:
    lower = name.lower()
    matches = [(len(s), f) for f in FORMATS for s in f.suffixes if lower.endswith(s)]
    return max(matches, key=lambda m: m[0])[1] if matches else None


def unknown_format(path: Path | str, what: str) -> SceneFormatError:
    return SceneFormatError(f"{path}: {what}; pvfx reads {readable_text()}; {UNSUPPORTED_HINT}")


def detect(path: Path) -> tuple[SceneFormat, list[str]]:
    """The format to read ``path`` with, and a note where its content overrode its name."""
    check_path_text(path)
    try:
        if not path.exists():
            raise SceneFormatError(f"{path}: no such file")
        if path.is_dir():
            if (path / sog.META).is_file():
                return BY_NAME["sog"], []
            raise SceneFormatError(
                f"{path}: is a directory, expected a scene file; a folder loads only as an unbundled SOG "
                f"(with {sog.META} inside). pvfx reads {readable_text()}"
            )
        if path.stat().st_size == 0:
            raise SceneFormatError(f"{path}: the file is empty")
        head = read_head(path)
    except OSError as exc:
        raise SceneFormatError(f"{path}: cannot read ({exc.strerror or exc})") from None
    lower = path.name.lower()
    if lower.endswith("lod-meta.json"):
        raise SceneFormatError(
            f"{path}: a streamed LOD SOG (lod-meta.json) is not a single scene; pvfx reads {readable_text()}; "
            "write one level with splat-transform (-L 0) to a .sog"
        )
    by_name = format_for_name(lower)
    by_bytes = next((f for f in FORMATS if f.sniff and f.sniff(head)), None)
    if by_bytes is None and head[:2] == GZIP_MAGIC and by_name in (None, BY_NAME["spz"]):
        by_bytes = BY_NAME["spz"]  # v1-v3 spz is plain gzip: a weak sign, trusted only without a contrary name
    if by_bytes is None:
        if by_name is None:
            suffix = "".join(path.suffixes[-2:]) or "(none)"
            raise unknown_format(path, f"unknown scene extension {path.suffix.lower() or '(none)'!r} "
                                       f"(name ends {suffix!r}) and no format recognised in its first bytes")
        return by_name, []
    if by_name is None:
        return by_bytes, [f"the name has no known scene extension; read by its content as {by_bytes.title}"]
    if by_bytes is not by_name and {by_bytes.name, by_name.name} != {"ply", "compressed-ply"}:
        return by_bytes, [f"the file's content is {by_bytes.title}, not the {by_name.title} its name says; "
                          f"read as {by_bytes.title}"]
    return by_bytes, []


# ---------------------------------------------------------------------------- reading and writing
def read_scene(path: str | Path, limits: ReadLimits | None = None) -> Loaded:
    """Any registered format, sizes checked against ``limits``, dirty data dropped or clamped."""
    check_path_text(path)
    path = Path(path)
    fmt, notes = detect(path)
    limits = limits or current_limits()
    try:
        decoded = fmt.reader(path, limits)
        cloud, cleaned = sanitize.clean(decoded.cloud, path)
    except PvfxError:
        raise
    except MemoryError:
        raise SceneFormatError(
            f"{path}: not enough memory to load this {fmt.title} file; free memory or lower PVFX_MAX_GAUSSIANS"
        ) from None
    except Exception as exc:  # a reader's unforeseen corner: still the file's problem, said as such
        raise SceneFormatError(
            f"{path}: cannot read as {fmt.title}: the file is corrupt or unusual ({type(exc).__name__}: "
            f"{str(exc)[:200]})"
        ) from None
    notes = [f"read as {decoded.detail or fmt.title}"] + notes + decoded.notes + cleaned
    return Loaded(cloud, decoded.label_names, fmt, notes, decoded.detail)


def write_scene(
    cloud: GaussianCloud,
    path: str | Path,
    label_names: dict[int, str] | None = None,
    comments: list[str] | tuple[str, ...] = (),
    format: str | None = None,
    **options,
) -> Path:
    """Write ``cloud`` in the format its name (or ``format``) says; the writers are the registry's.

    ``options`` go to the writer (``version=`` for spz).
    """
    check_path_text(path)
    path = Path(path)
    fmt = BY_NAME.get(format) if format else format_for_name(path.name)
    if fmt is None or fmt.writer is None:
        what = f"format {format!r}" if format else f"{path.name!r}"
        raise SceneFormatError(f"cannot write {path}: pvfx writes {writable_text()}, not {what}")
    return fmt.writer(cloud, path, label_names=label_names, comments=comments, **options)

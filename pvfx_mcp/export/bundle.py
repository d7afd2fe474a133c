"""Animation bundles: one zip that holds an animation and what it refers to.

``bundle.json``: {"format": "pvfx-bundle", "version": 1, "animation": the
``Animation`` model dump (plan revisions, every version's code, scores,
diagnostics), "scene": the scene reference (source path or builtin name, up
axis, centring), "selection": {"count", "n_total", "meta"}, "extras": {...}};
``selection.npy``: the selected Gaussian indices (int64) of the first selection track; version 2 adds
``tracks/<track id>.npy`` for every other track with a selection, listed in ``"track_selections": {id:
{"count"}}`` (version 1 bundles, written before tracks, load as one track). Loading checks the
file type, sizes, compression ratio, JSON depth and types before it trusts
anything, then validates the animation back into the pydantic model.
"""

from __future__ import annotations

import io
import json
import os
import re
import struct
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.workspace.atomic import atomic_write_bytes
from pvfx_mcp.workspace.paths import open_regular_file

FORMAT = "pvfx-bundle"
VERSION = 2  # 2: per-track selections


@dataclass
class Bundle:
    animation: Any  # an Animation (or the model class passed to load_bundle)
    scene: dict[str, Any]
    selection: np.ndarray | None  # int64 indices
    selection_meta: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, Any] = field(default_factory=dict)
    track_selections: dict[str, np.ndarray] = field(default_factory=dict)  # track id -> int64 indices


def _npy(idx) -> tuple[np.ndarray, bytes]:
    idx = np.asarray(idx)
    idx = np.flatnonzero(idx) if idx.dtype == bool else idx.astype(np.int64).ravel()
    npy = io.BytesIO()
    np.save(npy, idx, allow_pickle=False)
    return idx, npy.getvalue()


def bundle_bytes(
    animation,
    scene: dict[str, Any],
    selection: np.ndarray | None = None,
    selection_meta: dict[str, Any] | None = None,
    extras: dict[str, Any] | None = None,
    track_selections: dict[str, np.ndarray] | None = None,
) -> bytes:
    anim = animation.model_dump(mode="json") if hasattr(animation, "model_dump") else dict(animation)
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "animation": anim, "scene": dict(scene),
                           "extras": dict(extras or {})}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        if selection is not None:
            idx, raw = _npy(selection)
            doc["selection"] = {"count": int(idx.size), "meta": dict(selection_meta or {})}
            zf.writestr("selection.npy", raw)
        if track_selections:
            doc["track_selections"] = {}
            for tid, sel in track_selections.items():
                if not _TRACK_ID.match(str(tid)):
                    raise InvalidArgument(f"track id {tid!r} cannot name a bundle member")
                idx, raw = _npy(sel)
                doc["track_selections"][tid] = {"count": int(idx.size)}
                zf.writestr(f"tracks/{tid}.npy", raw)
        zf.writestr("bundle.json", json.dumps(doc, indent=1, sort_keys=True))
    return buf.getvalue()


def write_bundle(path: str | os.PathLike, animation, scene: dict[str, Any], selection: np.ndarray | None = None,
                 selection_meta: dict[str, Any] | None = None, extras: dict[str, Any] | None = None,
                 track_selections: dict[str, np.ndarray] | None = None) -> Path:
    """Write the bundle zip atomically; returns the path."""
    return atomic_write_bytes(path, bundle_bytes(animation, scene, selection, selection_meta, extras,
                                                 track_selections))


# What a bundle may hold. Checked before anything is inflated, and again while inflating (the sizes
# a zip declares can lie), so a hostile bundle is refused in well under a second and small memory.
MAX_BUNDLE_BYTES = 256 * 2**20  # the zip on disk
MAX_DIRECTORY_BYTES = 2**20  # its central directory (a few entries; a million tiny ones is a bomb)
MAX_ENTRIES = 64
MAX_JSON_BYTES = 32 * 2**20  # bundle.json, inflated
MAX_SELECTION = 64 * 2**20  # indices in selection.npy (int64: 512 MiB inflated)
MAX_TRACK_SELECTIONS = 8  # tracks/<id>.npy members (an animation has at most 8 tracks)
_TRACK_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,31}$")
MAX_RATIO = 200  # inflated / compressed, for members over 1 MiB (real bundles compress ~5x)
MAX_DEPTH = 64  # JSON nesting (the animation model is about 8 deep)
_CHUNK = 2**20


class BundleError(InvalidArgument):
    """A file that is not a readable pvfx bundle; the message says what is wrong with it."""


class _SceneRef(BaseModel):
    model_config = ConfigDict(extra="allow")  # id, owner, shared... travel along

    source: str = Field(min_length=1, max_length=4096)
    up: str | None = None
    center: bool | str = False
    name: str | None = Field(None, max_length=200)


class _SelectionInfo(BaseModel):
    model_config = ConfigDict(extra="allow")

    count: int = Field(ge=0)
    meta: dict[str, Any] = Field(default_factory=dict)


class _Document(BaseModel):
    """bundle.json's envelope; the animation inside is validated by its own model."""

    format: str
    version: int = Field(ge=1)
    animation: dict[str, Any]
    scene: _SceneRef
    selection: _SelectionInfo | None = None
    track_selections: dict[str, _SelectionInfo] = Field(default_factory=dict, max_length=MAX_TRACK_SELECTIONS)
    extras: dict[str, Any] = Field(default_factory=dict)


def load_bundle(path: str | os.PathLike, model=None) -> Bundle:
    """Read a bundle; ``model`` defaults to ``pvfx_mcp.animation.model.Animation``.

    Every problem is a ``BundleError`` naming the file and what is wrong (never a parser's crash)."""
    if model is None:
        from pvfx_mcp.animation.model import Animation as model
    p = Path(path)
    with open_regular_file(p, MAX_BUNDLE_BYTES, "bundle") as fh:
        _check_directory(p, fh)
        try:
            zf = zipfile.ZipFile(fh)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError, OSError) as exc:
            raise BundleError(f"{p} is not a pvfx animation bundle (not a readable zip: {exc})") from None
        with zf:
            doc = _parse_document(p, _read_member(p, zf, "bundle.json", MAX_JSON_BYTES))
            sel = None
            if doc.selection is not None:
                if "selection.npy" not in zf.NameToInfo:
                    raise BundleError(f"{p}: bundle.json describes a selection but selection.npy is missing")
                sel = _parse_indices(p, _read_member(p, zf, "selection.npy", 8 * MAX_SELECTION + 4096))
                if sel.size != doc.selection.count:
                    raise BundleError(f"{p}: selection.npy holds {sel.size} indices, bundle.json says "
                                      f"{doc.selection.count}")
            tracks = {}
            for tid, info in doc.track_selections.items():
                name = f"tracks/{tid}.npy"
                if not _TRACK_ID.match(tid):
                    raise BundleError(f"{p}: track_selections names {tid[:40]!r}, not a track id")
                if name not in zf.NameToInfo:
                    raise BundleError(f"{p}: bundle.json lists a selection for track {tid!r} but {name} is missing")
                tracks[tid] = _parse_indices(p, _read_member(p, zf, name, 8 * MAX_SELECTION + 4096), name)
                if tracks[tid].size != info.count:
                    raise BundleError(f"{p}: {name} holds {tracks[tid].size} indices, bundle.json says {info.count}")
    try:
        anim = model.model_validate(doc.animation)
    except ValidationError as exc:
        raise BundleError(f"{p}: the animation in the bundle is invalid: {_first_problem(exc)}") from None
    except RecursionError:
        raise BundleError(f"{p}: the animation in the bundle is nested too deeply") from None
    meta = doc.selection.meta if doc.selection is not None else {}
    return Bundle(anim, doc.scene.model_dump(exclude_unset=True), sel, meta, doc.extras, tracks)


def _check_directory(p: Path, fh) -> None:
    """Read the end-of-central-directory record ourselves: refuse huge directories and zip64
    before ``zipfile`` builds an object per entry."""
    size = fh.seek(0, os.SEEK_END)
    tail_len = min(size, 22 + 65535)
    fh.seek(size - tail_len)
    tail = fh.read(tail_len)
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < 22:
        raise BundleError(f"{p} is not a pvfx animation bundle (not a zip file)")
    _, _, _, _, entries, dir_size, _, _ = struct.unpack("<4s4H2LH", tail[at:at + 22])
    if entries == 0xFFFF or dir_size == 0xFFFFFFFF:
        raise BundleError(f"{p}: a zip64 archive is not a pvfx bundle (bundles are small zips)")
    if entries > MAX_ENTRIES or dir_size > MAX_DIRECTORY_BYTES:
        raise BundleError(f"{p}: {entries} entries ({dir_size:,} bytes of directory) is not a pvfx bundle "
                          f"(it has 2 entries)")
    fh.seek(0)


def _read_member(p: Path, zf: zipfile.ZipFile, name: str, limit: int) -> bytes:
    info = zf.NameToInfo.get(name)
    if info is None:
        raise BundleError(f"{p} is not a pvfx animation bundle ({name} is missing)")
    if info.file_size > limit:
        raise BundleError(f"{p}: {name} inflates to {info.file_size:,} bytes, more than {limit:,}")
    if info.file_size > _CHUNK and info.file_size > MAX_RATIO * max(1, info.compress_size):
        raise BundleError(f"{p}: {name} inflates {info.file_size // max(1, info.compress_size)}x "
                          f"({info.compress_size:,} -> {info.file_size:,} bytes): a decompression bomb, refused")
    out = bytearray()
    try:
        with zf.open(info) as member:
            while chunk := member.read(_CHUNK):  # bounded reads: the declared size may be a lie
                out += chunk
                if len(out) > limit or len(out) > info.file_size:
                    raise BundleError(f"{p}: {name} inflates past its declared size; refused")
    except BundleError:
        raise
    except (zipfile.BadZipFile, NotImplementedError, RuntimeError, ValueError, EOFError, OSError, zlib.error) as exc:
        raise BundleError(f"{p}: {name} cannot be read ({exc}): the bundle is damaged; export it again") from None
    return bytes(out)


def _parse_document(p: Path, raw: bytes) -> _Document:
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise BundleError(f"{p}: bundle.json is not UTF-8 text") from None
    except RecursionError:
        raise BundleError(f"{p}: bundle.json is nested more than {MAX_DEPTH} levels deep") from None
    except ValueError as exc:
        raise BundleError(f"{p}: bundle.json is not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise BundleError(f"{p}: bundle.json holds a {type(data).__name__}, expected an object "
                          '{"format": "pvfx-bundle", ...}')
    if _depth(data) > MAX_DEPTH:
        raise BundleError(f"{p}: bundle.json is nested more than {MAX_DEPTH} levels deep")
    if data.get("format") != FORMAT:
        raise BundleError(f"{p} is not a pvfx animation bundle (format {str(data.get('format'))[:40]!r})")
    version = data.get("version")
    if isinstance(version, int) and not isinstance(version, bool) and version > VERSION:
        raise BundleError(f"{p} was written by a newer pvfx (bundle version {version}); upgrade pvfx")
    try:
        return _Document.model_validate(data)
    except ValidationError as exc:
        raise BundleError(f"{p}: bundle.json is not a valid pvfx bundle: {_first_problem(exc)}") from None


def _depth(data: Any) -> int:
    """Nesting depth, without recursion (a deep document must not crash the check meant to catch it)."""
    deepest, stack = 0, [(data, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        if d > MAX_DEPTH:
            break
        children = node.values() if isinstance(node, dict) else node if isinstance(node, list) else ()
        stack.extend((c, d + 1) for c in children if isinstance(c, (dict, list)))
    return deepest


def _parse_indices(p: Path, raw: bytes, name: str = "selection.npy") -> np.ndarray:
    """A 1-D integer array (selection.npy, tracks/<id>.npy), checked against its own header before any
    array is made."""
    buf = io.BytesIO(raw)
    try:
        major, _ = np.lib.format.read_magic(buf)
        reader = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
        shape, fortran, dtype = reader(buf)
    except (ValueError, TypeError, SyntaxError, struct.error) as exc:
        raise BundleError(f"{p}: {name} is not a numpy array file ({exc})") from None
    if dtype.kind not in "iu" or len(shape) != 1:
        raise BundleError(f"{p}: {name} must hold a 1-D integer array (got {dtype} {shape})")
    count = int(shape[0])
    if count > MAX_SELECTION:
        raise BundleError(f"{p}: {name} holds {count:,} indices, more than {MAX_SELECTION:,}")
    if len(raw) - buf.tell() != count * dtype.itemsize:
        raise BundleError(f"{p}: {name} is truncated or padded ({len(raw) - buf.tell()} data bytes "
                          f"for {count} indices)")
    return np.frombuffer(raw, dtype=dtype, count=count, offset=buf.tell()).astype(np.int64)


def _first_problem(exc: ValidationError) -> str:
    err = exc.errors()[0]
    where = ".".join(str(x) for x in err.get("loc", ()))
    return f"{where}: {err.get('msg')}" if where else str(err.get("msg"))

"""Hostile animation bundles, one per class of attack, made on the fly (nothing is stored in the repository).

``make_all(folder, valid)`` writes them and returns {name: (path, words the refusal must contain)};
``valid`` is the bytes of a real bundle (its animation and selection are reused where an attack
needs a well-formed rest).
"""

from __future__ import annotations

import io
import json
import os
import struct
import zipfile
from pathlib import Path

import numpy as np

GIB = 2**30


def _zip(path: Path, members: dict[str, bytes], compression=zipfile.ZIP_DEFLATED) -> Path:
    with zipfile.ZipFile(path, "w", compression=compression) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def _doc(valid: bytes) -> dict:
    with zipfile.ZipFile(io.BytesIO(valid)) as zf:
        return json.loads(zf.read("bundle.json"))


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return buf.getvalue()


def _npy_header_claiming(count: int) -> bytes:
    """A .npy whose header promises ``count`` int64 values, followed by 16 bytes of data."""
    real = _npy(np.zeros(2, np.int64))
    header = real[: real.index(b"\n") + 1].replace(b"(2,)", f"({count},)".encode())
    pad = 64 - len(header) % 64  # keep the 64-byte alignment numpy expects
    header = header[:-1] + b" " * pad + b"\n"
    header = header[:8] + struct.pack("<H", len(header) - 10) + header[10:]
    return header + bytes(16)


def _bomb(path: Path, name: str, size: int, declared: int | None = None, others: dict | None = None) -> Path:
    """A zip whose member inflates to ``size`` bytes of zeros (about 1 MB per GiB compressed), after
    ``others``; ``declared`` writes a smaller (lying) size into the bomb's headers."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for other, data in (others or {}).items():
            zf.writestr(other, data)
        with zf.open(name, "w") as member:
            chunk = bytes(2**24)
            for _ in range(size // len(chunk)):
                member.write(chunk)
    if declared is not None:
        data = bytearray(path.read_bytes())
        for sig, off in ((b"PK\x03\x04", 22), (b"PK\x01\x02", 24)):  # local header, central directory
            at = data.rindex(sig)  # the bomb is the last member
            struct.pack_into("<L", data, at + off, declared)
        path.write_bytes(bytes(data))
    return path


def make_all(folder: Path, valid: bytes) -> dict[str, tuple[Path, list[str]]]:
    folder.mkdir(parents=True, exist_ok=True)
    doc = _doc(valid)
    with zipfile.ZipFile(io.BytesIO(valid)) as zf:
        selection = zf.read("selection.npy")
    out: dict[str, tuple[Path, list[str]]] = {}

    def add(name, path, *words):
        out[name] = (path, list(words))

    def with_doc(name, new_doc, *words, extra=None):
        members = {"bundle.json": new_doc if isinstance(new_doc, bytes) else json.dumps(new_doc).encode()}
        members["selection.npy"] = selection if extra is None else extra
        add(name, _zip(folder / f"{name}.pvfx.zip", members), *words)

    fifo = folder / "fifo.pvfx.zip"
    if hasattr(os, "mkfifo"):
        os.mkfifo(fifo)
        add("fifo", fifo, "named pipe")
    add("bomb_1gib", _bomb(folder / "bomb.pvfx.zip", "bundle.json", GIB), "bundle.json", "inflates")
    # zipfile stops at the declared size; the checksum then fails.
    add("bomb_lying_size", _bomb(folder / "liar.pvfx.zip", "bundle.json", GIB, declared=1000), "damaged")
    json_doc = {"bundle.json": json.dumps(doc)}
    add("bomb_selection", _bomb(folder / "selbomb.pvfx.zip", "selection.npy", GIB // 2, others=json_doc),
        "selection.npy", "decompression bomb")
    add("bomb_selection_lying", _bomb(folder / "selliar.pvfx.zip", "selection.npy", GIB // 4, declared=4000,
                                      others=json_doc), "selection.npy", "damaged")
    entries = folder / "entries.pvfx.zip"
    with zipfile.ZipFile(entries, "w", compression=zipfile.ZIP_STORED) as zf:
        for i in range(20_000):
            zf.writestr(f"{i}", b"")
    add("many_entries", entries, "entries")
    (folder / "not_a_zip.pvfx.zip").write_bytes(b"PK\x03\x04 this is not really a zip" * 10)
    add("not_a_zip", folder / "not_a_zip.pvfx.zip", "not a")
    (folder / "empty.pvfx.zip").write_bytes(b"")
    add("empty", folder / "empty.pvfx.zip", "not a")
    half = valid[: len(valid) // 2]
    (folder / "truncated.pvfx.zip").write_bytes(half)
    add("truncated", folder / "truncated.pvfx.zip", "not a")
    corrupt = bytearray(valid)
    at = corrupt.index(b"PK\x03\x04") + 30 + len("bundle.json") + 5
    corrupt[at:at + 8] = b"\xff" * 8
    (folder / "corrupt.pvfx.zip").write_bytes(bytes(corrupt))
    add("corrupt_data", folder / "corrupt.pvfx.zip", "cannot be read")
    (folder / "folder.pvfx.zip").mkdir()
    add("a_folder", folder / "folder.pvfx.zip", "folder")
    add("no_json", _zip(folder / "no_json.pvfx.zip", {"other.txt": b"x"}), "bundle.json is missing")

    with_doc("json_deep", b"[" * 200_000 + b"]" * 200_000, "nested")
    with_doc("json_deep_in_object", {**doc, "extras": json.loads("[" * 500 + "]" * 500)}, "nested")
    with_doc("json_not_utf8", b"\xff\xfe{}", "UTF-8")
    with_doc("json_garbage", b"{not json", "not valid JSON")
    with_doc("json_a_list", [doc], "list", "expected an object")
    with_doc("json_a_string", "pvfx-bundle", "str", "expected an object")
    with_doc("json_null", None, "NoneType", "expected an object")
    with_doc("wrong_format", {**doc, "format": ["pvfx-bundle"]}, "not a pvfx animation bundle")
    with_doc("version_a_string", {**doc, "version": "one"}, "version")
    with_doc("version_from_the_future", {**doc, "version": 99}, "newer pvfx")
    with_doc("animation_a_list", {**doc, "animation": [1, 2]}, "animation")
    with_doc("scene_a_number", {**doc, "scene": 5}, "scene")
    with_doc("scene_source_a_number", {**doc, "scene": {"source": 3}}, "scene.source")
    with_doc("scene_missing", {k: v for k, v in doc.items() if k != "scene"}, "scene")
    with_doc("selection_a_string", {**doc, "selection": "all"}, "selection")
    with_doc("selection_count_negative", {**doc, "selection": {"count": -1}}, "selection.count")
    with_doc("extras_a_list", {**doc, "extras": [1]}, "extras")
    with_doc("animation_duration_negative", {**doc, "animation": {**doc["animation"], "duration": -1}},
             "animation", "duration")
    with_doc("animation_hypotheses_wrong", {**doc, "animation": {**doc["animation"], "hypotheses": [1]}},
             "animation", "hypotheses")
    with_doc("selection_count_mismatch", {**doc, "selection": {**doc["selection"], "count": 3}}, "says 3")
    with_doc("selection_huge_header", doc, "selection.npy", extra=_npy_header_claiming(10**12))
    with_doc("selection_floats", {**doc, "selection": {"count": 3}}, "integer", extra=_npy(np.zeros(3)))
    with_doc("selection_2d", {**doc, "selection": {"count": 4}}, "1-D", extra=_npy(np.zeros((2, 2), np.int64)))
    with_doc("selection_not_npy", doc, "not a numpy", extra=b"hello")
    with_doc("selection_out_of_range", {**doc, "selection": {"count": 1}}, "does not fit",
             extra=_npy(np.array([10**9], np.int64)))
    with_doc("selection_negative", {**doc, "selection": {"count": 1}}, "does not fit",
             extra=_npy(np.array([-5], np.int64)))
    with_doc("scene_outside_roots", {**doc, "scene": {"source": "/etc/passwd"}}, "outside the allowed roots")
    with_doc("scene_up_nonsense", {**doc, "scene": {**doc["scene"], "up": "sideways"}}, "sideways")
    many = {**doc["animation"], "hypotheses": {
        f"H{i}": {**next(iter(doc["animation"]["hypotheses"].values())), "name": f"H{i}"} for i in range(40)}}
    with_doc("too_many_hypotheses", {**doc, "animation": many}, "hypotheses")
    return out

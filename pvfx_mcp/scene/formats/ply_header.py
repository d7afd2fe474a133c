"""A PLY header read by hand, so sizes are checked before any data is touched.

plyfile allocates whatever a header claims (an ASCII header promising 10^12
vertices is a MemoryError) and parses every element, a mesh's faces included,
before the caller can look. This parser reads only the header text (at most
``ReadLimits.max_header_bytes``), and ``element_offset`` / ``check_binary_size``
turn it into byte counts the file must hold.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene.formats.limits import ReadLimits

PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


@dataclass
class PlyProperty:
    name: str
    type: str  # numpy kind+size without byte order, e.g. "f4"
    list_count_type: str | None = None  # set for list properties

    @property
    def is_list(self) -> bool:
        return self.list_count_type is not None


@dataclass
class PlyElementHeader:
    name: str
    count: int
    properties: list[PlyProperty] = field(default_factory=list)

    @property
    def has_lists(self) -> bool:
        return any(p.is_list for p in self.properties)

    def names(self) -> list[str]:
        return [p.name for p in self.properties]

    def row_dtype(self, byte_order: str) -> np.dtype:
        """Structured dtype of one binary row (scalar properties only)."""
        return np.dtype([(p.name, byte_order + p.type) for p in self.properties])


@dataclass
class PlyHeader:
    format: str  # ascii | binary_little_endian | binary_big_endian
    elements: list[PlyElementHeader]
    comments: list[str]
    data_offset: int  # bytes from the start of the file to the first data byte

    @property
    def byte_order(self) -> str | None:
        return FORMATS[self.format]

    def element(self, name: str) -> PlyElementHeader | None:
        return next((e for e in self.elements if e.name == name), None)

    def element_names(self) -> str:
        return ", ".join(f"{e.name} ({e.count:,})" for e in self.elements) or "none"


def is_ply(head: bytes) -> bool:
    return head[:4] in (b"ply\n", b"ply\r")


def read_header(path: Path, limits: ReadLimits) -> PlyHeader:
    with open(path, "rb") as f:
        blob = f.read(limits.max_header_bytes)
    if not is_ply(blob):
        raise SceneFormatError(f"{path}: not a valid PLY header (a PLY file starts with the line 'ply')")
    end = blob.find(b"end_header")
    if end < 0:
        if len(blob) >= limits.max_header_bytes:
            raise SceneFormatError(
                f"{path}: not a valid PLY header: no 'end_header' in the first {limits.max_header_bytes:,} bytes"
            )
        raise SceneFormatError(f"{path}: not a valid PLY header: it ends before 'end_header' (file cut short?)")
    stop = blob.find(b"\n", end)
    if stop < 0:
        raise SceneFormatError(f"{path}: not a valid PLY header: no line break after 'end_header'")
    try:
        text = blob[:end].decode("ascii")
    except UnicodeDecodeError:
        raise SceneFormatError(f"{path}: not a valid PLY header: it holds non-ASCII bytes") from None
    return _parse(path, text.splitlines()[1:], stop + 1)


def _parse(path: Path, lines: list[str], data_offset: int) -> PlyHeader:
    fmt = None
    elements: list[PlyElementHeader] = []
    comments: list[str] = []
    for number, raw in enumerate(lines, start=2):
        line = raw.strip()
        if not line:
            continue
        words = line.split()
        key = words[0]

        def bad(why: str) -> SceneFormatError:
            return SceneFormatError(f"{path}: not a valid PLY header: line {number} ({line[:80]!r}): {why}")

        if key == "comment" or key == "obj_info":
            comments.append(raw.strip()[len(key):].strip())
        elif key == "format":
            if len(words) != 3 or words[1] not in FORMATS:
                raise bad("format must be ascii, binary_little_endian or binary_big_endian")
            fmt = words[1]
        elif key == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise bad("expected 'element NAME COUNT' with a non-negative integer COUNT")
            elements.append(PlyElementHeader(words[1], int(words[2])))
        elif key == "property":
            if not elements:
                raise bad("a property before any element")
            if len(words) == 3 and words[1] in PLY_TYPES:
                elements[-1].properties.append(PlyProperty(words[2], PLY_TYPES[words[1]]))
            elif len(words) == 5 and words[1] == "list" and words[2] in PLY_TYPES and words[3] in PLY_TYPES:
                elements[-1].properties.append(PlyProperty(words[4], PLY_TYPES[words[3]], PLY_TYPES[words[2]]))
            else:
                raise bad("expected 'property TYPE NAME' or 'property list COUNT_TYPE TYPE NAME'")
        else:
            raise bad(f"unknown keyword {key!r}")
    if fmt is None:
        raise SceneFormatError(f"{path}: not a valid PLY header: no 'format' line")
    for e in elements:
        seen = set()
        for p in e.properties:
            if p.name in seen:
                raise SceneFormatError(f"{path}: PLY element '{e.name}' declares property '{p.name}' twice")
            seen.add(p.name)
    return PlyHeader(fmt, elements, comments, data_offset)


def element_offset(path: Path, header: PlyHeader, name: str) -> int:
    """Byte offset of element ``name``'s data in a binary PLY (the elements before it must be fixed-size)."""
    offset = header.data_offset
    for e in header.elements:
        if e.name == name:
            return offset
        if e.has_lists:
            raise SceneFormatError(
                f"{path}: PLY element '{e.name}' (with list properties) comes before '{name}'; "
                "pvfx reads 3DGS PLYs whose Gaussians are not preceded by variable-size elements"
            )
        offset += e.count * e.row_dtype("<").itemsize
    raise SceneFormatError(f"{path}: PLY has no '{name}' element (elements: {header.element_names()})")


def check_binary_size(path: Path, header: PlyHeader, name: str, file_size: int) -> int:
    """Offset of element ``name``; raise if the file is shorter than the header claims."""
    element = header.element(name)
    offset = element_offset(path, header, name)
    need = offset + element.count * element.row_dtype("<").itemsize
    if need > file_size:
        raise SceneFormatError(
            f"{path}: truncated or corrupt PLY data: the header claims {element.count:,} '{name}' rows "
            f"({need:,} bytes with the header) but the file holds {file_size:,} bytes; the header claims "
            "more Gaussians than the file holds, or the file was cut short"
        )
    return offset

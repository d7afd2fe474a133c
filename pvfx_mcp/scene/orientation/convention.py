"""What a file's origin says about its up axis, before looking at its contents.

- **Trainer convention.** 3DGS trainers keep the frame of the structure-from-
  motion solve (COLMAP), whose axes are the first camera's: x right, y down,
  z forward. Photos are taken upright, so a file as trained has up near -y
  (every real capture in ``../shared/data/scenes`` does). The PLY exports of
  SuperSplat, PlayCanvas and antimatter15's ``.splat`` keep those axes; the
  scene readers bring other formats (e.g. spz's) to them. A strong prior for
  a file as trained, and none for an in-memory cloud (a rotated copy, a test).
- **pvfx's own note.** A PLY that pvfx wrote in its canonical frame says so in
  its header (``comment pvfx canonical frame: +z up ...``).
"""

from __future__ import annotations

from pathlib import Path

from pvfx_mcp.scene.orientation.cues import Cue, toward

TRAINER_UP = "-y"
W_CONVENTION = 1.5
W_PVFX_NOTE = 8.0
PVFX_CANONICAL_NOTE = "pvfx canonical frame: +z up"
HEADER_BYTES = 65_536


def convention_cue(axis: str = TRAINER_UP) -> Cue:
    return Cue("convention", toward(axis, W_CONVENTION),
               f"files as trained keep the camera convention of structure from motion, where up is {axis}")


def header_note_cue(source_path: str | Path | None) -> Cue | None:
    """+z when a PLY header carries pvfx's canonical-frame comment."""
    if source_path is None or Path(source_path).suffix.lower() != ".ply":
        return None
    try:
        with open(source_path, "rb") as f:
            head = f.read(HEADER_BYTES)
    except OSError:
        return None
    end = head.find(b"end_header")
    header = head[: end if end >= 0 else len(head)].decode("latin-1")
    for line in header.splitlines():
        if line.startswith("comment ") and PVFX_CANONICAL_NOTE in line:
            return Cue("pvfx note", toward("+z", W_PVFX_NOTE), "the file's header says pvfx wrote it with +z up")
    return None

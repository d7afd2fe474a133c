"""Images for clients: contact sheets, JPEG under a byte budget, highlight tints, PNG for files."""

from pvfx_mcp.imaging.encode import (
    MAX_EDGE,
    MAX_RESULT_BYTES,
    EncodedImage,
    base64_size,
    encode_for_client,
    encode_many_for_client,
    encode_png,
    save_png,
    split_budget,
)
from pvfx_mcp.imaging.highlight import outline, tint
from pvfx_mcp.imaging.sheet import Cell, SheetLayout, contact_sheet, sheet_layout

__all__ = [
    "MAX_EDGE",
    "MAX_RESULT_BYTES",
    "Cell",
    "EncodedImage",
    "SheetLayout",
    "base64_size",
    "contact_sheet",
    "encode_for_client",
    "encode_many_for_client",
    "encode_png",
    "outline",
    "save_png",
    "sheet_layout",
    "split_budget",
    "tint",
]

"""Contact sheets: several labelled renders tiled into one image.

One image with many views costs a client far fewer tokens and round trips
than many images, and the caption under each cell ("hyp B · left · t=2.0s")
tells the model what it is looking at.
"""

from __future__ import annotations

import math
import unicodedata
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

BACKGROUND = (24, 24, 28)
CAPTION_BG = (46, 46, 54)  # lighter than the usual black render background
TEXT = (240, 240, 240)
HEADER_TEXT = (255, 214, 102)
LINE_SPACING = 1.2  # a caption's further lines, in font sizes
CAPTION_LINES_MAX = 2  # a label too long for one line at the cell's width wraps to this many


@dataclass(frozen=True)
class Cell:
    image: np.ndarray  # (H, W, 3) uint8
    label: str = ""


@dataclass(frozen=True)
class Box:
    x: int
    y: int
    w: int
    h: int


@dataclass(frozen=True)
class SheetLayout:
    """Pixel geometry of a sheet; every box is in sheet coordinates."""

    width: int
    height: int
    rows: int
    columns: int
    cell_w: int
    cell_h: int
    caption_h: int
    title_box: Box | None
    col_header_boxes: tuple[Box, ...]
    row_header_boxes: tuple[Box, ...]
    image_boxes: tuple[Box, ...]  # one per cell, row-major
    caption_boxes: tuple[Box, ...]


@lru_cache(maxsize=16)
def font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """Pillow's bundled font (Pillow >= 10.1 scales it; covers Latin-1 punctuation such as '·')."""
    return ImageFont.load_default(size=size)


_ASCII_FOR = {"–": "-", "—": "-", "×": "x", "→": "->", "←": "<-", "±": "+/-", "°": " deg", "≤": "<=", "≥": ">="}


@lru_cache(maxsize=4096)
def _printable(ch: str) -> str:
    """``ch`` if the bundled font has a glyph for it, else an ASCII stand-in
    (the font draws an empty box for characters it lacks, e.g. 'é' or '→')."""
    if ch.isascii():
        return ch
    tofu = bytes(font(20).getmask("\uffff"))
    if bytes(font(20).getmask(ch)) != tofu:
        return ch
    if ch in _ASCII_FOR:
        return _ASCII_FOR[ch]
    base = unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode()
    return base or "?"


def printable(text: str) -> str:
    return "".join(_printable(c) for c in text)


def default_font_size(cell_w: int) -> int:
    # Readable after a client downsizes the sheet to ~1568 px: ~1/20 of a cell.
    return int(max(14, min(32, round(cell_w / 20))))


def _text_width(text: str, size: int) -> int:
    left, _, right, _ = font(size).getbbox(text)
    return int(right - left)


def fit_text(text: str, size: int, max_w: int) -> str:
    """``text`` (made printable) cut with an ellipsis so it fits ``max_w`` pixels."""
    text = printable(text)
    if _text_width(text, size) <= max_w:
        return text
    lo, hi = 0, len(text)
    while lo < hi:  # longest prefix that fits with the ellipsis
        mid = (lo + hi + 1) // 2
        if _text_width(text[:mid] + "…", size) <= max_w:
            lo = mid
        else:
            hi = mid - 1
    return text[:lo] + "…"


def sheet_layout(
    n_cells: int,
    cell_w: int,
    cell_h: int,
    columns: int | None = None,
    *,
    title: bool = False,
    row_headers: bool = False,
    col_headers: bool = False,
    font_size: int | None = None,
    gap: int = 4,
    header_w: int | None = None,
    caption_lines: int = 1,
) -> SheetLayout:
    """``caption_lines``: lines of text each cell's caption holds."""
    if n_cells < 1:
        raise ValueError("a contact sheet needs at least one cell")
    columns = columns or math.ceil(math.sqrt(n_cells))
    columns = max(1, min(columns, n_cells))
    rows = math.ceil(n_cells / columns)
    fs = font_size or default_font_size(cell_w)
    caption_h = int(fs * (1.6 + LINE_SPACING * (max(1, caption_lines) - 1)))
    title_h = int(fs * 2.0) if title else 0
    col_h = caption_h if col_headers else 0
    row_w = (header_w or max(4 * fs, cell_w // 4)) if row_headers else 0
    pitch_x = cell_w + gap
    pitch_y = cell_h + caption_h + gap
    x0 = gap + (row_w + gap if row_headers else 0)
    y0 = gap + (title_h + gap if title else 0) + (col_h + gap if col_headers else 0)
    width = x0 + columns * pitch_x
    height = y0 + rows * pitch_y
    images, captions = [], []
    for i in range(n_cells):
        r, c = divmod(i, columns)
        x, y = x0 + c * pitch_x, y0 + r * pitch_y
        images.append(Box(x, y, cell_w, cell_h))
        captions.append(Box(x, y + cell_h, cell_w, caption_h))
    title_box = Box(gap, gap, width - 2 * gap, title_h) if title else None
    col_boxes = tuple(
        Box(x0 + c * pitch_x, y0 - gap - col_h, cell_w, col_h) for c in range(columns)
    ) if col_headers else ()
    row_boxes = tuple(
        Box(gap, y0 + r * pitch_y, row_w, cell_h + caption_h) for r in range(rows)
    ) if row_headers else ()
    return SheetLayout(width, height, rows, columns, cell_w, cell_h, caption_h,
                       title_box, col_boxes, row_boxes, tuple(images), tuple(captions))


def _as_cell(item: Cell | tuple[np.ndarray, str] | np.ndarray) -> Cell:
    if isinstance(item, Cell):
        return item
    if isinstance(item, tuple):
        return Cell(np.asarray(item[0]), str(item[1]))
    return Cell(np.asarray(item), "")


def _check_image(img: np.ndarray) -> np.ndarray:
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"cells must be (H, W, 3) uint8 images, got {img.dtype} {img.shape}")
    return img


def _wrap_lines(text: str, size: int, max_w: int, max_lines: int) -> list[str]:
    words, lines, cur = text.split(), [], ""
    for w in words:
        trial = f"{cur} {w}".strip()
        if _text_width(trial, size) <= max_w or not cur:
            cur = trial
        else:
            lines.append(cur)
            cur = w
    if cur:
        lines.append(cur)
    if len(lines) > max_lines:
        lines = lines[: max_lines - 1] + [" ".join(lines[max_lines - 1 :])]
    return [fit_text(line, size, max_w) for line in lines]


def contact_sheet(
    cells: Sequence[Cell | tuple[np.ndarray, str] | np.ndarray],
    columns: int | None = None,
    *,
    title: str | None = None,
    row_headers: Sequence[str] | None = None,
    col_headers: Sequence[str] | None = None,
    font_size: int | None = None,
    gap: int = 4,
) -> np.ndarray:
    """Tile labelled cells (row-major) into one (H, W, 3) uint8 image.

    Cells of different sizes are centred in a slot of the largest size.
    ``col_headers`` fixes the column count when ``columns`` is not given
    (e.g. rows = hypotheses, columns = times); ``row_headers`` label rows.
    """
    return laid_out_sheet(cells, columns, title=title, row_headers=row_headers, col_headers=col_headers,
                          font_size=font_size, gap=gap)[0]


def laid_out_sheet(
    cells: Sequence[Cell | tuple[np.ndarray, str] | np.ndarray],
    columns: int | None = None,
    *,
    title: str | None = None,
    row_headers: Sequence[str] | None = None,
    col_headers: Sequence[str] | None = None,
    font_size: int | None = None,
    gap: int = 4,
) -> tuple[np.ndarray, SheetLayout, tuple[Box, ...]]:
    """``contact_sheet`` plus its layout and where each cell's pixels landed (sheet coordinates), so a
    pixel of the sheet maps back to a pixel of the cell's image."""
    items = [_as_cell(c) for c in cells]
    for it in items:
        _check_image(it.image)
    cell_h = max(it.image.shape[0] for it in items)
    cell_w = max(it.image.shape[1] for it in items)
    if columns is None and col_headers:
        columns = len(col_headers)
    fs = font_size or default_font_size(cell_w)
    pad = max(2, fs // 3)
    # A label too long for one line wraps (up to CAPTION_LINES_MAX) rather than cut its end off ("A v1 ·
    # front · …" at 96 px); every caption is as tall as the longest needs.
    captions = [_wrap_lines(printable(it.label), fs, cell_w - 2 * pad, CAPTION_LINES_MAX) if it.label else []
                for it in items]
    lines = max([len(c) for c in captions] + [1])
    layout = sheet_layout(
        len(items), cell_w, cell_h, columns,
        title=bool(title), row_headers=bool(row_headers), col_headers=bool(col_headers),
        font_size=fs, gap=gap, caption_lines=lines,
    )
    sheet = Image.new("RGB", (layout.width, layout.height), BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    f = font(fs)
    placed = []
    for it, caption, ib, cb in zip(items, captions, layout.image_boxes, layout.caption_boxes):
        h, w = it.image.shape[:2]
        placed.append(Box(ib.x + (ib.w - w) // 2, ib.y + (ib.h - h) // 2, w, h))
        sheet.paste(Image.fromarray(it.image), (placed[-1].x, placed[-1].y))
        draw.rectangle([cb.x, cb.y, cb.x + cb.w - 1, cb.y + cb.h - 1], fill=CAPTION_BG)
        if caption:
            draw.multiline_text((cb.x + pad, cb.y + cb.h // 2), "\n".join(caption), font=f, fill=TEXT, anchor="lm",
                                spacing=int(fs * (LINE_SPACING - 1.0)))
    if layout.title_box and title:
        tb = layout.title_box
        tf = font(int(fs * 1.25))
        draw.text((tb.x + pad, tb.y + tb.h // 2), fit_text(title, int(fs * 1.25), tb.w - 2 * pad),
                  font=tf, fill=TEXT, anchor="lm")
    for text, hb in zip(col_headers or (), layout.col_header_boxes):
        draw.text((hb.x + hb.w // 2, hb.y + hb.h // 2), fit_text(str(text), fs, hb.w - 2 * pad),
                  font=f, fill=HEADER_TEXT, anchor="mm")
    for text, hb in zip(row_headers or (), layout.row_header_boxes):
        lines = _wrap_lines(str(text), fs, hb.w - 2 * pad, max_lines=max(1, hb.h // int(fs * 1.3)))
        draw.multiline_text((hb.x + hb.w // 2, hb.y + hb.h // 2), "\n".join(lines), font=f,
                            fill=HEADER_TEXT, anchor="mm", align="center")
    return np.asarray(sheet), layout, tuple(placed)

import numpy as np
import pytest

from pvfx_mcp.imaging import Cell, contact_sheet, sheet_layout, tint
from pvfx_mcp.imaging.sheet import CAPTION_BG, default_font_size, fit_text, laid_out_sheet, printable

from .conftest import photo_like


def _cells(n, h=90, w=120):
    return [Cell(photo_like(h, w, seed=i), f"hyp {chr(65 + i // 3)} · front · t={i * 0.4:.1f}s") for i in range(n)]


def test_layout_geometry_and_cell_pixels():
    cells = _cells(5)
    sheet = contact_sheet(cells, columns=3)
    lay = sheet_layout(5, 120, 90, 3, caption_lines=2)  # the labels wrap at 120 px (below)
    assert sheet.shape == (lay.height, lay.width, 3)
    assert (lay.rows, lay.columns) == (2, 3)
    for cell, b in zip(cells, lay.image_boxes):
        np.testing.assert_array_equal(sheet[b.y : b.y + b.h, b.x : b.x + b.w], cell.image)
    # boxes do not overlap and stay inside the sheet
    boxes = list(lay.image_boxes) + list(lay.caption_boxes)
    for i, a in enumerate(boxes):
        assert a.x >= 0 and a.y >= 0 and a.x + a.w <= lay.width and a.y + a.h <= lay.height
        for b in boxes[i + 1 :]:
            assert a.x + a.w <= b.x or b.x + b.w <= a.x or a.y + a.h <= b.y or b.y + b.h <= a.y


def test_labels_are_drawn_in_the_caption_bar():
    img = photo_like(90, 120)
    labelled = contact_sheet([Cell(img, "hyp B · left · t=2.0s")])
    blank = contact_sheet([Cell(img, "")])
    cb = sheet_layout(1, 120, 90).caption_boxes[0]
    bar_l = labelled[cb.y : cb.y + cb.h, cb.x : cb.x + cb.w].astype(int)
    bar_b = blank[cb.y : cb.y + cb.h, cb.x : cb.x + cb.w]
    assert (bar_b == CAPTION_BG).all()
    text_px = (np.abs(bar_l - np.array(CAPTION_BG)).sum(axis=2) > 150).sum()
    assert text_px > 100  # bright glyph pixels
    # different labels, different pixels
    other = contact_sheet([Cell(img, "hyp A · top · t=0.0s")])
    assert not np.array_equal(other, labelled)


def test_headers_and_title_add_space_and_ink():
    cells = _cells(6)
    plain = contact_sheet(cells, columns=3)
    full = contact_sheet(cells, title="melt · 2 hypotheses", row_headers=["hyp A", "hyp B"],
                         col_headers=["t=0s", "t=1s", "t=2s"])
    lay = sheet_layout(6, 120, 90, 3, title=True, row_headers=True, col_headers=True,
                       font_size=None, caption_lines=2)
    assert full.shape == (lay.height, lay.width, 3)
    assert full.shape[0] > plain.shape[0] and full.shape[1] > plain.shape[1]
    for b in (lay.title_box, *lay.col_header_boxes, *lay.row_header_boxes):
        region = full[b.y : b.y + b.h, b.x : b.x + b.w].astype(int)
        assert (region.max(axis=2) > 150).sum() > 20, b
    # col headers fix the column count
    assert (lay.rows, lay.columns) == (2, 3)


def test_a_label_too_long_for_a_small_cell_wraps_instead_of_losing_its_end():
    """At 120 px "hyp A · front · t=0.0s" does not fit one line: the caption grows to two, and the time is
    drawn on the second (a user test could not tell a 96-px sheet's cells apart: "A v1 · front · ...")."""
    label = "hyp A · front · t=0.0s"
    _, small, _ = laid_out_sheet([Cell(photo_like(90, 120), label)])
    _, wide, _ = laid_out_sheet([Cell(photo_like(90, 400), label)])
    fs = default_font_size(120)
    assert small.caption_h == int(fs * 2.8) and wide.caption_h == int(default_font_size(400) * 1.6)
    sheet = contact_sheet([Cell(photo_like(90, 120), label)])
    cb = small.caption_boxes[0]
    lower = sheet[cb.y + cb.h // 2 : cb.y + cb.h, cb.x : cb.x + cb.w].astype(int)
    assert ((np.abs(lower - np.array(CAPTION_BG)).sum(axis=2) > 150).sum()) > 30  # the second line's ink
    one_line = contact_sheet([Cell(photo_like(90, 120), "hyp A")])
    assert one_line.shape[0] == sheet.shape[0] - (small.caption_h - int(fs * 1.6))  # short labels: one line


def test_mixed_sizes_are_centred_and_long_labels_fit():
    small = np.full((40, 60, 3), 200, np.uint8)
    big = photo_like(80, 100)
    sheet = contact_sheet([(small, "x" * 300), (big, "b")], columns=2)
    lay = sheet_layout(2, 100, 80, 2)
    b = lay.image_boxes[0]
    np.testing.assert_array_equal(sheet[b.y + 20 : b.y + 60, b.x + 20 : b.x + 80], small)
    assert fit_text("x" * 300, 16, 100).endswith("…")


def test_unsupported_characters_fall_back_to_ascii():
    assert printable("café → 2×") == "cafe -> 2x"


def test_bad_cells_are_rejected():
    with pytest.raises(ValueError):
        contact_sheet([np.zeros((4, 4), np.uint8)])
    with pytest.raises(ValueError):
        contact_sheet([])


def test_tint_blends_outlines_and_dims():
    img = np.full((40, 40, 3), 100, np.uint8)
    mask = np.zeros((40, 40), bool)
    mask[10:30, 10:30] = True
    out = tint(img, mask, colour=(255, 0, 0), strength=0.5, outline_width=2, dim_outside=0.5)
    assert tuple(out[20, 20]) == (178, 50, 50)
    assert tuple(out[9, 20]) == (255, 0, 0) and tuple(out[8, 20]) == (255, 0, 0)
    assert tuple(out[0, 0]) == (50, 50, 50)
    plain = tint(img, mask, outline_width=0)
    np.testing.assert_array_equal(plain[~mask], img[~mask])

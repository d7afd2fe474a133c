import base64
import io

import numpy as np
import pytest
from PIL import Image

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.imaging import (
    MAX_RESULT_BYTES,
    base64_size,
    encode_for_client,
    encode_many_for_client,
    encode_png,
    split_budget,
)

from .conftest import photo_like


def _decode(data: bytes) -> Image.Image:
    im = Image.open(io.BytesIO(data))
    im.load()
    return im


def test_long_edge_capped_and_quality_first(photo):
    enc = encode_for_client(photo, budget_bytes=5_000_000)
    im = _decode(enc.data)
    assert im.format == "JPEG" and im.size == (enc.width, enc.height) == (1568, 958)
    assert enc.quality == 85
    # content survives: close to a plain resize of the original
    ref = np.asarray(Image.fromarray(photo).resize(im.size, Image.LANCZOS), dtype=np.float32)
    got = np.asarray(im, dtype=np.float32)
    assert np.abs(got - ref).mean() < 12  # pixel noise is lossy at q85 with 4:2:0 chroma
    blocks = lambda a: a[:952, :1568].reshape(119, 8, 196, 8, 3).mean(axis=(1, 3))  # noqa: E731
    assert np.abs(blocks(got) - blocks(ref)).mean() < 2


def test_budget_holds_by_stepping_quality_then_size(photo):
    full = encode_for_client(photo, budget_bytes=10**8)
    assert len(full.data) > 400_000  # photo-like: far beyond a flat pattern
    steps = []
    for budget in (400_000, 200_000, 100_000, 40_000):
        enc = encode_for_client(photo, budget_bytes=budget)
        assert len(enc.data) <= budget
        assert _decode(enc.data).size == (enc.width, enc.height)
        steps.append((enc.width, enc.quality))
    # quality goes down to 60 before any pixel is dropped; tighter budgets shrink the image
    widths = [w for w, _ in steps]
    assert widths == sorted(widths, reverse=True) and widths[-1] < 1568
    for w, q in steps:
        assert w == 1568 or q == 60


def test_small_image_is_not_upscaled():
    img = photo_like(120, 200, seed=3)
    enc = encode_for_client(img)
    assert (enc.width, enc.height) == (200, 120)


def test_impossible_budget_is_a_clear_error(photo):
    with pytest.raises(InvalidArgument, match="too small"):
        encode_for_client(photo, budget_bytes=300)


def test_split_budget_accounts_for_base64():
    per = split_budget(4)
    assert 4 * base64_size(per) <= MAX_RESULT_BYTES - 24_000
    assert per > 0.74 * (MAX_RESULT_BYTES - 24_000) / 4


def test_many_images_fit_one_result():
    images = [photo_like(600, 900, seed=s) for s in range(5)]
    images.append(np.zeros((700, 700, 3), np.uint8))  # cheap: leaves bytes for the rest
    encs = encode_many_for_client(images)
    total_b64 = sum(len(base64.b64encode(e.data)) for e in encs)
    assert total_b64 <= MAX_RESULT_BYTES - 24_000
    assert all(max(e.width, e.height) <= 1568 for e in encs)
    # the black image took little, so its unused share went to the photos after it
    order = encode_many_for_client(images[::-1])
    assert sum(len(e.data) for e in order) > sum(len(e.data) for e in encs) * 0.9


def test_png_is_lossless():
    img = photo_like(64, 80, seed=1)
    back = np.asarray(_decode(encode_png(img)))
    np.testing.assert_array_equal(back, img)

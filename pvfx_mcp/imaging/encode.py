"""Encoding images for MCP clients (JPEG under a byte budget) and for files (PNG).

Client limits (see the MCP notes): a whole tool result must stay under about
1 MB *after* base64 (4/3 of the raw bytes); Claude downsamples any image
whose long edge exceeds 1568 px, so larger ones only cost bytes and latency.
``encode_for_client`` first caps the long edge, then steps JPEG quality down
(85 -> 60) and only then shrinks the image until it fits its byte budget.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from PIL import Image

from pvfx_mcp.errors import InvalidArgument

MAX_EDGE = 1568  # long edge above which Claude resizes server-side
MAX_RESULT_BYTES = 1_000_000  # whole tool result, base64 included (Claude Desktop's "1MB")
TEXT_RESERVE_BYTES = 24_000  # room for the JSON/text blocks beside the images
QUALITIES = (85, 80, 75, 70, 65, 60)
MIN_EDGE = 64


@dataclass(frozen=True)
class EncodedImage:
    data: bytes
    width: int
    height: int
    quality: int | None  # None for PNG
    mime_type: str = "image/jpeg"

    @property
    def base64_size(self) -> int:
        return base64_size(len(self.data))


def base64_size(n_bytes: int) -> int:
    return 4 * math.ceil(n_bytes / 3)


def raw_budget_for_base64(b64_bytes: int) -> int:
    """Largest raw size whose base64 fits ``b64_bytes``."""
    return max(0, (b64_bytes // 4) * 3)


def split_budget(
    n_images: int,
    total_bytes: int = MAX_RESULT_BYTES,
    reserve_bytes: int = TEXT_RESERVE_BYTES,
) -> int:
    """Raw JPEG bytes each of ``n_images`` may take so that the whole result,
    base64 included, stays under ``total_bytes`` (``reserve_bytes`` kept for text)."""
    if n_images < 1:
        raise InvalidArgument("split_budget needs at least one image")
    per_b64 = (total_bytes - reserve_bytes) // n_images
    return raw_budget_for_base64(per_b64)


def _to_pil(image: np.ndarray | Image.Image) -> Image.Image:
    if isinstance(image, Image.Image):
        return image.convert("RGB")
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        raise InvalidArgument(f"images must be uint8, got {arr.dtype}")
    if arr.ndim == 2:
        arr = np.repeat(arr[..., None], 3, axis=2)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise InvalidArgument(f"images must be (H, W, 3), got {arr.shape}")
    return Image.fromarray(np.ascontiguousarray(arr[..., :3]))


def _resize_to_edge(img: Image.Image, max_edge: int) -> Image.Image:
    w, h = img.size
    if max(w, h) <= max_edge:
        return img
    s = max_edge / max(w, h)
    return img.resize((max(1, round(w * s)), max(1, round(h * s))), Image.LANCZOS)


def _jpeg(img: Image.Image, quality: int) -> bytes:
    buf = io.BytesIO()
    # 4:2:0 chroma subsampling: the usual photo setting, ~30% smaller than 4:4:4.
    img.save(buf, format="JPEG", quality=quality, optimize=True, subsampling=2)
    return buf.getvalue()


def encode_for_client(
    image: np.ndarray | Image.Image,
    max_edge: int = MAX_EDGE,
    budget_bytes: int | None = None,
    qualities: Sequence[int] = QUALITIES,
) -> EncodedImage:
    """JPEG with long edge <= ``max_edge`` and ``len(data) <= budget_bytes`` (raw, before base64)."""
    if max_edge < MIN_EDGE:
        raise InvalidArgument(f"max_edge must be at least {MIN_EDGE} px, got {max_edge}")
    img = _resize_to_edge(_to_pil(image), max_edge)
    budget = split_budget(1) if budget_bytes is None else int(budget_bytes)
    while True:
        data = b""
        for q in qualities:
            data = _jpeg(img, q)
            if len(data) <= budget:
                return EncodedImage(data, img.width, img.height, q)
        long_edge = max(img.size)
        if long_edge <= MIN_EDGE:
            raise InvalidArgument(
                f"an image budget of {budget} bytes is too small even for a {img.width}x{img.height} JPEG; "
                "ask for fewer images or views"
            )
        # JPEG size scales roughly with pixel count; aim a little below the budget.
        shrink = min(0.9, math.sqrt(budget / len(data)) * 0.95)
        new_edge = max(MIN_EDGE, int(long_edge * shrink))
        img = _resize_to_edge(img, new_edge)
        # Pixels matter more to a vision model than JPEG artefacts: once
        # shrinking, stay at the lowest quality so as few pixels go as possible.
        qualities = (qualities[-1],)


def encode_many_for_client(
    images: Sequence[np.ndarray | Image.Image],
    max_edge: int = MAX_EDGE,
    total_bytes: int = MAX_RESULT_BYTES,
    reserve_bytes: int = TEXT_RESERVE_BYTES,
) -> list[EncodedImage]:
    """Encode several images whose base64 sizes sum to at most
    ``total_bytes - reserve_bytes``. Bytes an image does not use pass on to
    the ones after it, so a simple view leaves room for a detailed one."""
    if not images:
        return []
    left_b64 = total_bytes - reserve_bytes
    out: list[EncodedImage] = []
    for i, img in enumerate(images):
        share_b64 = left_b64 // (len(images) - i)
        enc = encode_for_client(img, max_edge=max_edge, budget_bytes=raw_budget_for_base64(share_b64))
        left_b64 -= enc.base64_size
        out.append(enc)
    return out


def encode_png(image: np.ndarray | Image.Image, compress_level: int = 6) -> bytes:
    """Lossless PNG bytes, for files (exports, renders on disk)."""
    buf = io.BytesIO()
    _to_pil(image).save(buf, format="PNG", compress_level=compress_level)
    return buf.getvalue()


def save_png(image: np.ndarray | Image.Image, path) -> None:
    """Write a PNG atomically (a reader never sees half a file)."""
    from pvfx_mcp.workspace.atomic import atomic_write_bytes

    atomic_write_bytes(path, encode_png(image))

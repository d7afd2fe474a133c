"""Highlights drawn over renders: tint a masked region, outline it, dim the rest."""

from __future__ import annotations

import numpy as np


def _dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """Binary dilation with a square of side 2*radius+1 (shifts; no scipy needed)."""
    out = mask.copy()
    h, w = mask.shape
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            if dx == 0 and dy == 0:
                continue
            src = mask[max(0, -dy) : h - max(0, dy), max(0, -dx) : w - max(0, dx)]
            out[max(0, dy) : h - max(0, -dy), max(0, dx) : w - max(0, -dx)] |= src
    return out


def outline(mask: np.ndarray, width: int = 2) -> np.ndarray:
    """Pixels within ``width`` of the mask's border, outside it."""
    mask = np.asarray(mask, dtype=bool)
    return _dilate(mask, width) & ~mask


def tint(
    image: np.ndarray,
    mask: np.ndarray,
    colour: tuple[int, int, int] = (255, 60, 60),
    strength: float = 0.45,
    outline_width: int = 2,
    dim_outside: float = 0.0,
) -> np.ndarray:
    """``image`` with ``colour`` blended into ``mask`` (H, W) bool or a float
    weight in [0, 1], an outline around it, and the rest dimmed by ``dim_outside``."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"tint expects an (H, W, 3) uint8 image, got {img.dtype} {img.shape}")
    m = np.asarray(mask)
    if m.shape != img.shape[:2]:
        raise ValueError(f"mask shape {m.shape} does not match image {img.shape[:2]}")
    weight = np.clip(m.astype(np.float32), 0.0, 1.0)[..., None]
    col = np.asarray(colour, dtype=np.float32)
    out = img.astype(np.float32)
    if dim_outside > 0:
        out = out * (1.0 - dim_outside * (1.0 - weight))
    out = out * (1.0 - strength * weight) + col * (strength * weight)
    if outline_width > 0:
        edge = outline(weight[..., 0] > 0.5, outline_width)
        out[edge] = col
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


DIFFERENCE_LEVEL = 12.0  # mean channel change (0-255) below which a pixel counts as unchanged (JPEG noise)


def difference_from_rest(frame: np.ndarray, rest: np.ndarray, colour: tuple[int, int, int] = (255, 0, 200),
                         rest_colour: tuple[int, int, int] = (0, 170, 255)) -> np.ndarray:
    """``frame`` with what changed from ``rest`` tinted (strength grows with the change) and the changed
    region outlined: small motions a 224 px cell hides become visible."""
    f, r = np.asarray(frame), np.asarray(rest)
    if f.shape != r.shape:
        raise ValueError(f"frame {f.shape} and rest {r.shape} differ in shape")
    change = np.abs(f.astype(np.float32) - r.astype(np.float32)).mean(axis=2)
    weight = np.clip((change - DIFFERENCE_LEVEL) / 48.0, 0.0, 1.0)
    out = tint(f, weight, colour, strength=0.7, outline_width=0)
    edge = outline(change > DIFFERENCE_LEVEL, 1)
    out[edge] = rest_colour
    return out


def onion_skin(frames: list[np.ndarray]) -> np.ndarray:
    """All ``frames`` of one view ghosted into one image (their mean): the path of a motion at a glance."""
    if not frames:
        raise ValueError("onion_skin needs at least one frame")
    return np.clip(np.mean([np.asarray(f, np.float32) for f in frames], axis=0) + 0.5, 0, 255).astype(np.uint8)

"""Rough colour names for candidate summaries ("the red one") and a distinct tint palette."""

from __future__ import annotations

import colorsys

import numpy as np


def color_name(rgb) -> str:
    """A coarse English name for an RGB colour in [0, 1] (hue buckets plus light/dark greys)."""
    r, g, b = (float(np.clip(v, 0.0, 1.0)) for v in rgb)
    h, l, s = colorsys.rgb_to_hls(r, g, b)
    if l < 0.12:
        return "black"
    if l > 0.88 and s < 0.5:
        return "white"
    if s < 0.18 or (l > 0.75 and s < 0.3):
        return "grey" if l < 0.7 else "white"
    deg = h * 360.0
    if deg < 15 or deg >= 345:
        name = "red"
    elif deg < 40:
        name = "brown" if l < 0.45 else "orange"
    elif deg < 70:
        name = "olive" if l < 0.3 else "yellow"
    elif deg < 160:
        name = "green"
    elif deg < 200:
        name = "cyan"
    elif deg < 255:
        name = "blue"
    elif deg < 290:
        name = "purple"
    else:
        name = "pink" if l > 0.5 else "magenta"
    if name in ("red", "orange") and l < 0.35 and s < 0.6:
        name = "brown"
    if l < 0.3 and name not in ("brown", "olive"):
        return "dark " + name
    if l > 0.7:
        return "light " + name
    return name


def distinct_colors(k: int) -> np.ndarray:
    """k well-separated saturated colours (golden-ratio hues, alternating lightness), (k, 3) in [0, 1]."""
    out = np.zeros((max(k, 0), 3), np.float32)
    for i in range(k):
        h = (i * 0.61803398875 + 0.05) % 1.0
        l = 0.5 if i % 2 == 0 else 0.62
        out[i] = colorsys.hls_to_rgb(h, l, 0.95)
    return out

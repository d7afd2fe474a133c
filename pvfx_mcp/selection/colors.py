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


_ACHROMATIC = ("grey", "white", "black")
_HUE_FAMILY = {"brown": "orange", "olive": "yellow", "magenta": "pink"}  # a dark orange is still orange


def dominant_color_name(rgb: np.ndarray, weights: np.ndarray, sample: int = 2000, chromatic_share: float = 0.25,
                        second_share: float = 0.3) -> str:
    """The colour a person would name an object by. Its mean colour is a meaningless grey when it has
    several (an orange robot with white and black parts), so: the hue family carrying most of the weight
    among its coloured Gaussians, when those carry at least ``chromatic_share`` of it ("orange", or
    "orange and blue" when a second family holds ``second_share`` of the coloured weight); otherwise the
    commonest of grey, white and black."""
    rgb = np.asarray(rgb, np.float64)
    w = np.asarray(weights, np.float64)
    if not len(rgb):
        return "grey"
    if len(rgb) > sample:  # deterministic, evenly spread subsample
        idx = np.linspace(0, len(rgb) - 1, sample).astype(np.int64)
        rgb, w = rgb[idx], w[idx]
    chroma: dict[str, float] = {}
    plain: dict[str, float] = {}
    for c, wi in zip(rgb, w):
        name = color_name(c).removeprefix("light ").removeprefix("dark ")
        name = _HUE_FAMILY.get(name, name)
        bucket = plain if name in _ACHROMATIC else chroma
        bucket[name] = bucket.get(name, 0.0) + float(wi)
    total = sum(chroma.values()) + sum(plain.values()) or 1.0
    if chroma and sum(chroma.values()) / total >= chromatic_share:
        ranked = sorted(chroma.items(), key=lambda kv: -kv[1])
        coloured = sum(chroma.values())
        if len(ranked) > 1 and ranked[1][1] / coloured >= second_share:
            return f"{ranked[0][0]} and {ranked[1][0]}"
        return ranked[0][0]
    return max(plain.items(), key=lambda kv: kv[1])[0] if plain else "grey"


def distinct_colors(k: int) -> np.ndarray:
    """k well-separated saturated colours (golden-ratio hues, alternating lightness), (k, 3) in [0, 1]."""
    out = np.zeros((max(k, 0), 3), np.float32)
    for i in range(k):
        h = (i * 0.61803398875 + 0.05) % 1.0
        l = 0.5 if i % 2 == 0 else 0.62
        out[i] = colorsys.hls_to_rgb(h, l, 0.95)
    return out

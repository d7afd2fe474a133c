"""Guess which of the six file axes points up, with a confidence and the cue used.

Two stages, both on axis-aligned statistics so a capture turned by 90 degrees
gives the turned answer:

1. **Axis** - horizontal surfaces dominate scenes of objects on supports
   (floors, tables, mats, box lids, leaves): the flattest Gaussians have their
   thin axis along up. The axis holding the largest opacity-weighted share of
   flat Gaussians whose thin axis lies within ~25 degrees of it wins. Where
   there are no flat Gaussians, the axis with the densest end layer wins.
2. **Sign** - the bottom end of a standing scene is a support or a base: the
   outermost layer there is denser, wider and holds more horizontal flat
   Gaussians than the tapering top. The log-ratios of those three measures
   between the two ends vote for the sign.

Confidence = axis margin x sign margin, both squashed to 0..1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvfx_mcp.scene.model import GaussianCloud

MAX_SAMPLES = 60_000
FLAT_RATIO = 0.3  # thinnest / middle scale below this = a flat Gaussian
ALIGNED_COS = 0.9  # thin axis within ~25 degrees of a coordinate axis
END_SLAB = 0.05  # outermost 5% of the robust extent along the axis


@dataclass(frozen=True)
class UpDetection:
    axis: str  # "+x" ... "-z"
    confidence: float  # 0..1
    cue: str  # human-readable reason
    axis_scores: tuple[float, float, float]  # share of horizontal flats per file axis
    sign_score: float  # > 0 votes for "+", < 0 for "-"


def thin_axes(quats: np.ndarray, scales: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit direction of each Gaussian's smallest axis, and thinnest/middle scale ratio."""
    w, x, y, z = quats.astype(np.float64).T
    rot = np.empty((len(w), 3, 3))
    rot[:, 0] = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1)
    rot[:, 1] = np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1)
    rot[:, 2] = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)
    order = np.argsort(scales, axis=1)
    idx = np.arange(len(w))
    thin = rot[idx, :, order[:, 0]]  # column of the rotation = the local axis in world
    ratio = scales[idx, order[:, 0]] / np.maximum(scales[idx, order[:, 1]], 1e-30)
    return thin, ratio


def detect_up(cloud: GaussianCloud) -> UpDetection:
    idx = _sample(cloud.n)
    means = cloud.means[idx].astype(np.float64)
    weight = cloud.opacities[idx].astype(np.float64)
    thin, ratio = thin_axes(cloud.quats[idx], cloud.scales[idx])
    flat = ratio < FLAT_RATIO
    aligned = np.abs(thin) > ALIGNED_COS  # (M, 3)
    flat_w = weight * flat
    total_flat = flat_w.sum()
    axis_scores = np.array(
        [(flat_w * aligned[:, a]).sum() / total_flat if total_flat > 0 else 0.0 for a in range(3)]
    )
    ends = [_end_stats(means, weight, flat & aligned[:, a], a) for a in range(3)]
    if axis_scores.max() >= 0.02:
        order = np.argsort(-axis_scores)
        best, second = axis_scores[order[0]], axis_scores[order[1]]
        axis = int(order[0])
        axis_margin = (best - second) / best
        axis_cue = (
            f"flat Gaussians lie horizontal across {'xyz'[axis]} "
            f"({best:.0%} of them vs {second:.0%} for {'xyz'[order[1]]})"
        )
    else:  # no flat Gaussians to read: fall back to the densest end layer
        density = np.array([max(e[0]["density"], e[1]["density"]) for e in ends])
        order = np.argsort(-density)
        axis = int(order[0])
        axis_margin = 1.0 - density[order[1]] / density[order[0]]
        axis_cue = f"densest end layer is along {'xyz'[axis]} (few flat Gaussians to read)"

    low, high = ends[axis]  # low = the "-" end, high = the "+" end
    terms = {
        "denser": np.log((low["count"] + 1.0) / (high["count"] + 1.0)),
        "wider": np.log((low["spread"] + 1e-9) / (high["spread"] + 1e-9)),
        "more horizontal flat Gaussians": 2.0 * (low["flat"] - high["flat"]),
    }
    score = float(sum(terms.values()))  # > 0: the low end is the bottom, so up = +axis
    sign = "+" if score > 0 else "-"
    bottom = "-" if score > 0 else "+"
    strongest = max(terms, key=lambda k: terms[k] * np.sign(score))
    ratio_desc = {
        "denser": _ratio(low["count"], high["count"], score),
        "wider": _ratio(low["spread"], high["spread"], score),
        "more horizontal flat Gaussians": None,
    }[strongest]
    sign_cue = f"the {bottom}{'xyz'[axis]} end is {strongest}" + (f" ({ratio_desc:.1f}x)" if ratio_desc else "")
    sign_cue += " than the other, as a base or support is"
    confidence = min(1.0, axis_margin / 0.5) * float(np.tanh(abs(score) / 1.5))
    return UpDetection(
        axis=f"{sign}{'xyz'[axis]}",
        confidence=round(float(confidence), 3),
        cue=f"{axis_cue}; {sign_cue}",
        axis_scores=tuple(float(s) for s in axis_scores),
        sign_score=score,
    )


def _ratio(low: float, high: float, score: float) -> float:
    a, b = (low, high) if score > 0 else (high, low)
    return float(a / b) if b > 0 else float("inf")


def _sample(n: int) -> np.ndarray:
    if n <= MAX_SAMPLES:
        return np.arange(n)
    return np.sort(np.random.default_rng(0).choice(n, MAX_SAMPLES, replace=False))


def _end_stats(means: np.ndarray, weight: np.ndarray, horizontal_flat: np.ndarray, a: int):
    """Opacity-weighted count, lateral spread and horizontal-flat share of both end layers."""
    h = means[:, a]
    lo, hi = np.percentile(h, [0.5, 99.5])
    extent = max(hi - lo, 1e-12)
    others = [i for i in range(3) if i != a]
    stats = []
    for in_slab in (h <= lo + END_SLAB * extent, h >= hi - END_SLAB * extent):
        w = weight[in_slab]
        if w.sum() <= 0:
            stats.append({"count": 0.0, "spread": 0.0, "flat": 0.0, "density": 0.0})
            continue
        lat = means[in_slab][:, others]
        centre = (lat * w[:, None]).sum(0) / w.sum()
        spread = float(np.sqrt(((lat - centre) ** 2 * w[:, None]).sum() / w.sum()))
        stats.append(
            {
                "count": float(w.sum()),
                "spread": spread,
                "flat": float((w * horizontal_flat[in_slab]).sum() / w.sum()),
                "density": float(w.sum() / weight.sum() / END_SLAB),
            }
        )
    return stats

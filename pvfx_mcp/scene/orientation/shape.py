"""Cues read from the Gaussians themselves (no file, no cameras).

Each function returns a ``Cue``. Weights are in nats and say how far a cue
is trusted on real captures (see ``benchmarks/bench_up.py``):

- ``support``: a thin layer at one end that is much wider than everything
  standing on it, made of flat Gaussians lying across the axis (a floor, a
  table top, a mat). Decisive where it exists, absent on floorless objects.
- ``flat``: horizontal surfaces dominate scenes of objects on supports: the
  axis across which most flat Gaussians lie. Weak: walls and the sides of an
  object are vertical.
- ``long axis``: tall objects stand on their long axis (a person, a guitar,
  a bottle). Weak on its own: a lying hammer is long too.
- ``symmetry``: objects are mirror-symmetric left to right and often front
  to back, but gravity makes top and bottom differ; the axis whose mirror
  image matches the scene worst is up.
- ``wide base``: the bottom end of a standing thing is wider than its
  tapering top (a base, feet, a stand, a pot). (Which end is *denser* says
  little on a real capture without its support: the bottom was never seen,
  while a lid on top is seen well; the support cue covers floors.)
- ``cap``: a well-observed horizontal lid (the top of a box, a head, a dome)
  closes the top end, while the bottom of an object cut off its support was
  never seen by the cameras and is open.
- ``light``: captures are lit from above; the upper parts are brighter.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from pvfx_mcp.scene.frame import AXES
from pvfx_mcp.scene.orientation.cues import Cue, axis_and_sign, axis_index, axis_name, opposite
from pvfx_mcp.scene.orientation.sample import OrientationSample

W_SUPPORT = 6.0
W_FLAT = 3.0
W_LONG = 1.5
W_SYMMETRY = 0.5
W_WIDE = 0.5
W_CAP = 2.0
W_LIGHT = 4.0

GRID = 32  # support: lateral occupancy grid cells per side
LAYERS = 64  # support: height bins over the robust extent
SUPPORT_ZONE = 0.3  # a support lies in the outer 30% of the extent
END_SLAB = 0.05  # base/cap: the outermost 5% of the extent
SYMMETRY_POINTS = 6_000


def _lateral(a: int) -> list[int]:
    return [i for i in range(3) if i != a]


# ------------------------------------------------------------------ support plane
def support_strengths(s: OrientationSample) -> tuple[np.ndarray, list[dict]]:
    """(6,) strength in 0..1 of a support under each candidate up (AXES order), and what was found."""
    strengths = np.zeros(6)
    found: list[dict] = [{} for _ in range(6)]
    for a in range(3):
        lat = _lateral(a)
        u = (s.means[:, lat] - s.lo[lat]) / s.extent[lat]
        h0 = s.height(a)
        inside = (h0 >= 0) & (h0 <= 1) & np.all((u >= 0) & (u <= 1), axis=1)
        ci = np.minimum((u[inside] * GRID).astype(int), GRID - 1)
        w = s.weight[inside]
        hor = s.horizontal_flat(a)[inside].astype(np.float64)
        for up_positive in (True, False):  # the support is at the far end from up
            h = h0[inside] if up_positive else 1.0 - h0[inside]
            li = np.minimum((h * LAYERS).astype(int), LAYERS - 1)
            flat_index = (li * GRID + ci[:, 0]) * GRID + ci[:, 1]
            occ = np.bincount(flat_index, weights=w, minlength=LAYERS * GRID * GRID).reshape(LAYERS, GRID, GRID) > 0.3
            layer_w = np.bincount(li, weights=w, minlength=LAYERS)
            layer_hor = np.bincount(li, weights=w * hor, minlength=LAYERS)
            beyond = np.logical_or.accumulate(occ[::-1], axis=0)[::-1]  # beyond[k]: cells used by layers >= k
            beyond_w = np.cumsum(layer_w[::-1])[::-1]
            all_cells = max(int(beyond[0].sum()), 1)
            total_w = max(float(layer_w.sum()), 1e-12)
            best, best_info = 0.0, {}
            for k in range(int(LAYERS * SUPPORT_ZONE)):
                above_cells = int(beyond[k + 3].sum())
                if beyond_w[k + 3] / total_w < 0.05 or above_cells == 0:
                    continue
                layer = int((occ[k] | occ[k + 1]).sum())
                hs = float(layer_hor[k:k + 2].sum() / max(layer_w[k:k + 2].sum(), 1e-12))
                ratio = layer / above_cells
                cover = layer / all_cells
                score = (np.clip((ratio - 1.3) / 1.2, 0, 1) * np.clip(hs / 0.3, 0, 1)
                         * np.clip(cover / 0.3, 0, 1))
                if score > best:
                    best, best_info = float(score), {"ratio": float(ratio), "horizontal": hs, "cover": float(cover)}
            j = 2 * a + (0 if up_positive else 1)
            strengths[j], found[j] = best, best_info
    return strengths, found


def support_cue(s: OrientationSample) -> Cue:
    strengths, found = support_strengths(s)
    j = int(np.argmax(strengths))
    if strengths[j] <= 0:
        return Cue("support", np.zeros(6), "no floor, table or mat: nothing at either end is wider than what stands on it")

    def describe(a: str, b: str) -> str:
        info = found[AXES.index(a)]
        if not info:
            return f"no wide flat layer at the {opposite(a)} end, while there is one at the {opposite(b)} end"
        return (f"a wide flat layer at the {opposite(a)} end (a floor, table or mat: {info['ratio']:.1f}x the "
                "footprint of what stands on it)")

    up = AXES[j]
    return Cue("support", W_SUPPORT * strengths, describe(up, opposite(up)), describe)


# ------------------------------------------------------------------ axis cues
def flat_cue(s: OrientationSample) -> Cue:
    w = s.weight * s.flat
    total = w.sum()
    shares = np.array([(w * s.horizontal_flat(a)).sum() / total if total > 0 else 0.0 for a in range(3)])

    def describe(a: str, b: str) -> str:
        i, k = axis_index(a), axis_index(b)
        return (f"more flat Gaussians lie across {a[1]} ({shares[i]:.0%}) than across {b[1]} ({shares[k]:.0%}), "
                "as floors and table tops do")

    top = int(np.argmax(shares))
    runner = int(np.argsort(shares)[-2])
    return Cue("flat", axis_and_sign(W_FLAT * (shares - shares.mean()), np.zeros(3)),
               describe(axis_name(top, True), axis_name(runner, True)), describe)


def elongation_cue(s: OrientationSample) -> Cue:
    ext = s.extent

    def describe(a: str, b: str) -> str:
        i, k = axis_index(a), axis_index(b)
        return f"the scene is {ext[i] / ext[k]:.1f}x longer along {a[1]} than along {b[1]} (tall things stand on their long axis)"

    order = np.argsort(-ext)
    return Cue("long axis", axis_and_sign(W_LONG * np.log(ext / ext.max()), np.zeros(3)),
               describe(axis_name(order[0], True), axis_name(order[1], True)), describe)


def mirror_asymmetry(s: OrientationSample, points: int = SYMMETRY_POINTS) -> np.ndarray:
    """(3,) how badly the scene matches its mirror image across each axis (1 = as well as it matches itself)."""
    keep = np.all((s.means >= s.lo) & (s.means <= s.hi), axis=1)
    pts = s.means[keep]
    if len(pts) < 50:
        return np.ones(3)
    if len(pts) > points:
        pts = pts[np.random.default_rng(1).choice(len(pts), points, replace=False)]
    tree = cKDTree(pts)
    self_d = np.median(tree.query(pts, k=2, workers=-1)[0][:, 1])
    out = np.empty(3)
    centre = np.median(pts, axis=0)
    for a in range(3):
        m = pts.copy()
        m[:, a] = 2 * centre[a] - m[:, a]
        out[a] = np.median(tree.query(m, k=1, workers=-1)[0]) / max(self_d, 1e-12)
    return np.maximum(out, 1e-3)


def symmetry_cue(s: OrientationSample) -> Cue:
    asym = mirror_asymmetry(s)

    def describe(a: str, b: str) -> str:
        i, k = axis_index(a), axis_index(b)
        return (f"its mirror image along {a[1]} matches it {asym[i] / asym[k]:.1f}x worse than along {b[1]} "
                "(left and right match, top and bottom differ)")

    order = np.argsort(-asym)
    return Cue("symmetry", axis_and_sign(W_SYMMETRY * np.log(asym), np.zeros(3)),
               describe(axis_name(order[0], True), axis_name(order[-1], True)), describe)


# ------------------------------------------------------------------ sign cues
def end_stats(s: OrientationSample, a: int) -> list[dict]:
    """Weighted share, lateral spread and horizontal-flat share of the '-' and '+' end slabs of axis a."""
    h = s.height(a)
    lat = _lateral(a)
    hor = s.horizontal_flat(a)
    total = max(float(s.weight.sum()), 1e-12)
    mid = (h > 0.25) & (h < 0.75)
    out = []
    for slab in (h <= END_SLAB, h >= 1 - END_SLAB):
        w = s.weight[slab]
        ws = float(w.sum())
        if ws <= 0:
            out.append({"share": 0.0, "spread": 0.0, "horizontal": 0.0})
            continue
        pts = s.means[slab][:, lat]
        c = (pts * w[:, None]).sum(0) / ws
        spread = float(np.sqrt(((pts - c) ** 2 * w[:, None]).sum() / ws))
        out.append({"share": ws / total / END_SLAB, "spread": spread,
                    "horizontal": float((w * hor[slab]).sum() / ws)})
    body = s.means[mid][:, lat] if mid.any() else s.means[:, lat]
    body_spread = float(np.sqrt(((body - body.mean(0)) ** 2).sum(1).mean())) if len(body) else 1.0
    for o in out:
        o["relative_spread"] = o["spread"] / max(body_spread, 1e-12)
    return out


def _sign_cue(name: str, votes: np.ndarray, sentence: Callable[[str], str]) -> Cue:
    """A cue that only says which end of each axis is up; ``sentence(up)`` explains one reading."""
    a = int(np.argmax(np.abs(votes)))
    return Cue(name, axis_and_sign(np.zeros(3), votes), sentence(axis_name(a, votes[a] > 0)),
               lambda up, other: sentence(up))


def wide_base_cue(s: OrientationSample, ends: list[list[dict]]) -> Cue:
    """The bottom end is wider than the tapering top (a base, feet, a stand, a pot)."""
    votes, ratio = np.zeros(3), np.ones(3)
    for a in range(3):
        low, high = ends[a]
        ratio[a] = (low["spread"] + 1e-3 * s.size) / (high["spread"] + 1e-3 * s.size)
        votes[a] = W_WIDE * np.log(ratio[a])

    def sentence(up: str) -> str:
        r = ratio[axis_index(up)]
        r = r if up[0] == "+" else 1 / r
        return (f"its {opposite(up)} end is {r:.1f}x as wide as its {up} end, as a base, feet or a stand are"
                if r >= 1 else f"its {opposite(up)} end is narrower than its {up} end")

    return _sign_cue("wide base", votes, sentence)


def cap_cue(s: OrientationSample, ends: list[list[dict]]) -> Cue:
    votes = np.zeros(3)
    for a in range(3):
        caps = []
        for e in ends[a]:
            # A lid: lying across the axis, dense (well observed), no wider than the body under it.
            caps.append(e["horizontal"] * np.clip(e["share"] - 1.0, 0, 2) * (e["relative_spread"] < 1.2))
        votes[a] = W_CAP * (caps[1] - caps[0])
    return _sign_cue("cap", votes, lambda up: (
        f"a dense horizontal lid closes the {up} end while the {opposite(up)} end is open, as the unseen bottom "
        "of a thing lifted off its support is"))


def light_cue(s: OrientationSample) -> Cue:
    votes = np.zeros(3)
    lum = s.luminance
    for a in range(3):
        h = s.height(a)
        inside = (h >= 0) & (h <= 1)
        if inside.sum() < 10 or np.std(lum[inside]) < 1e-6:
            continue
        votes[a] = W_LIGHT * float(np.corrcoef(h[inside], lum[inside])[0, 1])
    return _sign_cue("light", votes, lambda up: f"it is brighter toward {up}, as things lit from above are")


def shape_cues(s: OrientationSample) -> list[Cue]:
    ends = [end_stats(s, a) for a in range(3)]
    return [support_cue(s), flat_cue(s), elongation_cue(s), symmetry_cue(s), wide_base_cue(s, ends),
            cap_cue(s, ends), light_cue(s)]

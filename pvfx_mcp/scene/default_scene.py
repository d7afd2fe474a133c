"""The embedded default scene: a procedural tabletop, deterministic from a seed.

A wooden table on a tiled floor with a glazed vase holding a leafy plant, a
yellow toy bulldozer, a red ball and a blue mug on it. Metres, canonical
frame (+z up, +x forward, +y left); the table top is at z = 0.75. Every
Gaussian carries an object label (``label`` property; names in
``LABEL_NAMES``) so selections have ground truth. Objects stand at least a few
centimetres apart on the table so they separate by position.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.interpolate import PchipInterpolator

from pvfx_mcp.errors import NotFoundError
from pvfx_mcp.scene import procedural as pg
from pvfx_mcp.scene.frame import CanonicalFrame
from pvfx_mcp.scene.model import GaussianCloud
from pvfx_mcp.scene.procedural import SurfaceSamples

DEFAULT_SCENE_NAMES = ("tabletop",)
LABEL_NAMES = {0: "floor", 1: "table", 2: "vase", 3: "plant", 4: "bulldozer", 5: "ball", 6: "mug"}
TABLE_TOP_Z = 0.75

# Object placements on the table top (x forward, y left), metres.
VASE_AT = np.array([0.02, 0.30])
BULLDOZER_AT = np.array([0.0, -0.30])
BALL_AT = np.array([0.20, 0.03])
BALL_RADIUS = 0.055
MUG_AT = np.array([-0.20, 0.05])
MUG_RADIUS = 0.04

FLOOR_HALF = (0.75, 0.95)  # the tiled floor at z = 0 (half extents in x, y)
# The table: a top slab, four legs and four apron boards under the top's rim.
TABLE_TOP_HALF = np.array([0.36, 0.56, 0.02])  # half extents (x, y, thickness)
LEG_XY = np.array([[sx * 0.31, sy * 0.50] for sx in (-1, 1) for sy in (-1, 1)])
LEG_HALF = np.array([0.022, 0.022, 0.355])  # a leg stands on the floor, its top meets the slab
APRON_Z, APRON_HALF_Z = 0.68, 0.03
APRONS = (  # (centre xy, half xy): two along y at x = +-0.31, two along x at y = +-0.50
    *(((0.0, sy * 0.50), (0.288, 0.01)) for sy in (-1, 1)),
    *(((sx * 0.31, 0.0), (0.01, 0.478)) for sx in (-1, 1)),
)


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the canonical frame (metres)."""

    min: tuple[float, float, float]
    max: tuple[float, float, float]

    @classmethod
    def of(cls, lo, hi) -> "Box":
        return cls(tuple(float(v) for v in lo), tuple(float(v) for v in hi))

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        p = np.asarray(points, np.float64)
        return np.all((p >= np.asarray(self.min) - margin) & (p <= np.asarray(self.max) + margin), axis=1)


@dataclass(frozen=True)
class TabletopGeometry:
    """What the generator built, as data: ground truth for layout and placement tests."""

    floor_z: float
    floor: Box
    table_top: Box  # the slab (top face at TABLE_TOP_Z)
    legs: tuple[Box, ...]
    aprons: tuple[Box, ...]
    objects: dict[str, Box]  # the objects' boxes from the generated Gaussians (label -> box)

    @property
    def under_table(self) -> Box:
        """The free volume under the slab and above the floor (legs and aprons stand in it)."""
        return Box((self.table_top.min[0], self.table_top.min[1], self.floor_z),
                   (self.table_top.max[0], self.table_top.max[1], self.table_top.min[2]))


def tabletop_geometry(seed: int = 0) -> TabletopGeometry:
    """The built-in scene's geometry: analytic table parts, object boxes from the labelled Gaussians."""
    top_lo = (-TABLE_TOP_HALF[0], -TABLE_TOP_HALF[1], TABLE_TOP_Z - 2 * TABLE_TOP_HALF[2])
    top_hi = (TABLE_TOP_HALF[0], TABLE_TOP_HALF[1], TABLE_TOP_Z)
    legs = tuple(Box.of((x - LEG_HALF[0], y - LEG_HALF[1], 0.0), (x + LEG_HALF[0], y + LEG_HALF[1], 2 * LEG_HALF[2]))
                 for x, y in LEG_XY)
    aprons = tuple(Box.of((cx - hx, cy - hy, APRON_Z - APRON_HALF_Z), (cx + hx, cy + hy, APRON_Z + APRON_HALF_Z))
                   for (cx, cy), (hx, hy) in APRONS)
    cloud = _generate_cached("tabletop", int(seed))
    labels = cloud.extra["label"]
    objects = {}
    for label, name in LABEL_NAMES.items():
        if name in ("floor", "table"):
            continue
        pts = cloud.means[labels == label].astype(np.float64)
        objects[name] = Box.of(pts.min(0), pts.max(0))
    return TabletopGeometry(floor_z=0.0, floor=Box.of((-FLOOR_HALF[0], -FLOOR_HALF[1], 0.0), (*FLOOR_HALF, 0.0)),
                            table_top=Box.of(top_lo, top_hi), legs=legs, aprons=aprons, objects=objects)


def load_default_scene(name: str = "tabletop", seed: int = 0):
    """The built-in scene as a ``Scene`` (a fresh copy; generation is cached)."""
    from pvfx_mcp.scene.scene import Scene

    if name not in DEFAULT_SCENE_NAMES:
        raise NotFoundError(f"no built-in scene {name!r}; built-in scenes: {', '.join(DEFAULT_SCENE_NAMES)}")
    cloud = _generate_cached(name, int(seed)).copy()
    frame = CanonicalFrame.for_up("+z", 1.0, "builtin", "generated with +z up")
    return Scene(
        cloud=cloud,
        frame=frame,
        source=f"builtin:{name}",
        format="builtin",
        labels=cloud.extra["label"].astype(np.int32),
        label_names=dict(LABEL_NAMES),
        name=name,
    )


@lru_cache(maxsize=4)
def _generate_cached(name: str, seed: int) -> GaussianCloud:
    return generate_tabletop(seed)


# Each object's contact shadow painted into the table top: (centre, radius), by label.
CONTACT_SHADOWS = {2: (VASE_AT, 0.06), 4: (BULLDOZER_AT, 0.11), 5: (BALL_AT, 0.03), 6: (MUG_AT, MUG_RADIUS)}


def generate_tabletop(seed: int = 0, without: str | None = None) -> GaussianCloud:
    """The tabletop. ``without``: an object's name (``LABEL_NAMES``): the scene as if it had never been there,
    its Gaussians and its contact shadow on the table left out; every other Gaussian is bit-identical (the
    object is still generated, so the random sequence is the same)."""
    skip = None
    if without is not None:
        skip = next((k for k, v in LABEL_NAMES.items() if v == without and v not in ("floor", "table")), None)
        if skip is None:
            names = [v for v in LABEL_NAMES.values() if v not in ("floor", "table")]
            raise NotFoundError(f"no object {without!r} in the tabletop; objects: {', '.join(names)}")
    rng = np.random.default_rng(seed)
    builders = [
        (0, _floor),
        (1, lambda r: _table(r, shadows=[v for k, v in CONTACT_SHADOWS.items() if k != skip])),
        (2, _vase),
        (3, _plant),
        (4, _bulldozer),
        (5, _ball),
        (6, _mug),
    ]
    clouds = []
    for label, build in builders:
        cloud = build(rng)
        cloud.extra["label"] = np.full(cloud.n, label, np.int32)
        if label != skip:
            clouds.append(cloud)
    return pg.merge_clouds(clouds)


def _object(parts: list[tuple[SurfaceSamples, np.ndarray]], rng, two_sided=False, ambient=0.5, **kw) -> GaussianCloud:
    """Gaussians for (samples, albedo) parts, with baked lighting."""
    clouds = []
    for samples, albedo in parts:
        shade = pg.lambert(samples.normals, two_sided=two_sided, ambient=ambient)[:, None]
        clouds.append(pg.gaussians_from_samples(samples, albedo * shade, rng, **kw))
    return pg.merge_clouds(clouds)


def _tint(n: int, rgb, rng, noise: np.ndarray | float = 0.0, jitter: float = 0.02) -> np.ndarray:
    base = np.asarray(rgb, np.float64)[None, :]
    var = 1.0 + np.asarray(noise)[..., None] if np.ndim(noise) else 1.0 + noise
    return base * var + rng.normal(0.0, jitter, (n, 3))


# ---- floor and table ---------------------------------------------------------


def _floor(rng) -> GaussianCloud:
    s = pg.rectangle((0.0, 0.0, 0.0), (1, 0, 0), (0, 1, 0), *FLOOR_HALF, 0.012, rng)
    x, y = s.points[:, 0], s.points[:, 1]
    tile = 0.3
    ix, iy = np.floor(x / tile), np.floor(y / tile)
    tile_var = np.sin(ix * 12.9898 + iy * 78.233) * 43758.5453 % 1.0  # per-tile shade
    albedo = np.array([0.76, 0.73, 0.68]) * (0.92 + 0.12 * tile_var[:, None])
    albedo *= 1.0 + 0.05 * pg.smooth_noise(s.points, rng, 0.15)[:, None]
    gx, gy = np.abs(x / tile - np.round(x / tile)), np.abs(y / tile - np.round(y / tile))
    grout = (np.minimum(gx, gy) * tile) < 0.005
    albedo[grout] = [0.42, 0.40, 0.38]
    # Soft shadow under the table (light from above).
    inside = np.clip(1.0 - np.maximum(np.abs(x) - 0.36, np.abs(y) - 0.56).clip(0) / 0.12, 0, 1)
    albedo *= (1.0 - 0.45 * inside)[:, None]
    albedo += rng.normal(0, 0.006, albedo.shape)
    return _object([(s, albedo)], rng, ambient=0.8)


def _wood(points: np.ndarray, rng, base=(0.52, 0.33, 0.17)) -> np.ndarray:
    warp = 0.6 * pg.smooth_noise(points, rng, 0.25)
    rings = 0.5 + 0.5 * np.sin(2 * np.pi * (points[:, 0] / 0.018 + warp))
    fine = pg.smooth_noise(points * np.array([1.0, 0.05, 1.0]), rng, 0.01, octaves=2)
    shade = 0.82 + 0.18 * rings**3 + 0.04 * fine
    return np.asarray(base)[None, :] * shade[:, None] + rng.normal(0, 0.01, (len(points), 3))


def _table(rng, shadows=tuple(CONTACT_SHADOWS.values())) -> GaussianCloud:
    top_half = TABLE_TOP_HALF
    top_c = (0.0, 0.0, TABLE_TOP_Z - top_half[2])
    top = pg.concat([  # fine where it is seen most, coarse underneath
        pg.box(top_c, top_half, 0.0065, rng, faces=("+z",)),
        pg.box(top_c, top_half, 0.005, rng, faces=("+x", "-x", "+y", "-y")),
        pg.box(top_c, top_half, 0.012, rng, faces=("-z",)),
    ])
    albedo = _wood(top.points, rng)
    x = top.points[:, 0]
    # Boards running along y, with dark seams between them.
    seam = np.abs((x + 0.36) / 0.144 - np.round((x + 0.36) / 0.144)) * 0.144 < 0.0015
    albedo[seam & (top.normals[:, 2] > 0.5)] *= 0.55
    # Contact shadows around the objects' bases.
    on_top = top.normals[:, 2] > 0.5
    for centre, radius in shadows:
        d = np.linalg.norm(top.points[:, :2] - centre, axis=1)
        albedo[on_top] *= (1.0 - 0.35 * np.clip(1.0 - (d[on_top] - radius) / 0.035, 0, 1))[:, None]
    parts = [(top, albedo)]
    for x, y in LEG_XY:
        leg = pg.box((x, y, LEG_HALF[2]), LEG_HALF, 0.009, rng, faces=("+x", "-x", "+y", "-y"))
        parts.append((leg, _wood(leg.points, rng, base=(0.45, 0.28, 0.14))))
    for (cx, cy), (hx, hy) in APRONS:  # apron boards joining the legs
        apron = pg.box((cx, cy, APRON_Z), (hx, hy, APRON_HALF_Z), 0.009, rng, faces=("+x", "-x", "+y", "-y", "-z"))
        parts.append((apron, _wood(apron.points, rng, base=(0.45, 0.28, 0.14))))
    return _object(parts, rng, ambient=0.55, opacity=0.99)


# ---- vase and plant ------------------------------------------------------------

VASE_HEIGHT = 0.24
_VASE_PROFILE = PchipInterpolator(
    [0.0, 0.03, 0.09, 0.16, 0.20, 0.232, 0.24], [0.05, 0.068, 0.082, 0.05, 0.034, 0.041, 0.044]
)
VASE_WALL = 0.005


def _vase(rng) -> GaussianCloud:
    base = np.array([VASE_AT[0], VASE_AT[1], TABLE_TOP_Z])
    outer = pg.revolution(_VASE_PROFILE, 0.0005, VASE_HEIGHT, 0.0035, rng, center=base)
    inner = pg.revolution(lambda z: _VASE_PROFILE(z) - VASE_WALL, 0.19, VASE_HEIGHT, 0.0035, rng, center=base, inward=True)
    r_top = float(_VASE_PROFILE(VASE_HEIGHT))
    lip = pg.disc(base + [0, 0, VASE_HEIGHT], r_top, 0.0025, rng, inner=r_top - VASE_WALL)
    h = outer.points[:, 2] - TABLE_TOP_Z
    glaze = np.array([0.13, 0.42, 0.52])
    bands = 1.0 + 0.04 * np.sin(h * 2 * np.pi / 0.03)  # faint throwing rings
    grad = 0.8 + 0.35 * (h / VASE_HEIGHT)
    noise = 0.06 * pg.smooth_noise(outer.points, rng, 0.05)
    albedo_out = glaze[None, :] * (grad * bands + noise)[:, None]
    foot = h < 0.008  # unglazed clay foot ring
    albedo_out[foot] = [0.62, 0.48, 0.36]
    albedo_in = np.tile([[0.07, 0.24, 0.3]], (len(inner), 1))
    albedo_lip = np.tile([[0.5, 0.7, 0.72]], (len(lip), 1))
    return _object([(outer, albedo_out), (inner, albedo_in), (lip, albedo_lip)], rng, ambient=0.5, opacity=0.99)


def _tube(path_fn, radius: float, spacing: float, rng) -> SurfaceSamples:
    """A thin tube along path_fn(u) for u in [0, 1]."""

    def fn(u, t):
        p = path_fn(u)
        d = path_fn(np.minimum(u + 1e-3, 1.0)) - path_fn(np.maximum(u - 1e-3, 0.0))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        ref = np.where(np.abs(d[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
        a = np.cross(d, ref)
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        b = np.cross(d, a)
        return p + radius * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)

    s = pg.sample_surface(fn, (0.0, 1.0), (0.0, 2 * np.pi), spacing, rng)
    centre = path_fn(s.uv[:, 0])
    flip = ((s.points - centre) * s.normals).sum(1) < 0
    s.normals[flip] = -s.normals[flip]
    return s


def _leaf(base, azimuth, elevation, length, width, rng) -> SurfaceSamples:
    """A pointed, slightly folded and drooping leaf starting at ``base``."""

    def fn(u, v):
        half_w = width * np.sin(np.pi * np.clip(u, 0, 1)) ** 0.8 * (1.0 - 0.35 * u)
        x = length * u
        y = half_w * v
        z = 0.18 * np.abs(y) - 1.2 * length * (u**2) * 0.35  # V fold along the midrib, droop to the tip
        ce, se = np.cos(elevation), np.sin(elevation)
        xr, zr = ce * x - se * z, se * x + ce * z  # tilt up by the elevation
        ca, sa = np.cos(azimuth), np.sin(azimuth)
        return np.asarray(base) + np.stack([ca * xr - sa * y, sa * xr + ca * y, zr], 1)

    return pg.sample_surface(fn, (0.0, 1.0), (-1.0, 1.0), 0.0032, rng)


def _plant(rng) -> GaussianCloud:
    soil_z = TABLE_TOP_Z + VASE_HEIGHT - 0.02
    soil_r = float(_VASE_PROFILE(VASE_HEIGHT - 0.02)) - VASE_WALL
    centre = np.array([VASE_AT[0], VASE_AT[1], soil_z])
    soil = pg.disc(centre, soil_r, 0.003, rng)
    soil_rgb = _tint(len(soil), (0.22, 0.15, 0.1), rng, 0.25 * pg.smooth_noise(soil.points, rng, 0.01), 0.03)
    parts = [(soil, soil_rgb)]
    n_leaves = 13
    golden = np.pi * (3 - np.sqrt(5))
    for i in range(n_leaves):
        az = i * golden + rng.normal(0, 0.15)
        frac = i / (n_leaves - 1)
        stem_h = 0.06 + 0.16 * (1 - frac) ** 0.7 + rng.normal(0, 0.01)  # inner leaves taller
        reach = 0.03 + 0.05 * frac
        tip = centre + [reach * np.cos(az), reach * np.sin(az), stem_h]
        start = centre + [0.006 * np.cos(az), 0.006 * np.sin(az), 0.0]
        mid = centre + [0.3 * reach * np.cos(az), 0.3 * reach * np.sin(az), 0.6 * stem_h]

        def path(u, a=start, b=mid, c=tip):
            u = np.asarray(u)[:, None]
            return (1 - u) ** 2 * a + 2 * u * (1 - u) * b + u**2 * c

        stem = _tube(path, 0.0022, 0.0025, rng)
        parts.append((stem, _tint(len(stem), (0.22, 0.42, 0.12), rng, 0.0, 0.02)))
        length = 0.085 + 0.03 * rng.random()
        leaf = _leaf(tip, az, 0.55 - 0.5 * frac + rng.normal(0, 0.08), length, 0.028 + 0.008 * rng.random(), rng)
        u, v = leaf.uv[:, 0], leaf.uv[:, 1]
        green = np.array([0.16, 0.50, 0.14]) * (0.9 + 0.25 * rng.random())
        vein = np.exp(-((v / 0.08) ** 2))  # lighter midrib
        side_veins = 0.5 + 0.5 * np.sin((u * 9 - np.abs(v) * 2.5) * 2 * np.pi)
        albedo = green[None, :] * (1.0 + 0.35 * vein + 0.06 * side_veins - 0.1 * np.abs(v))[:, None]
        albedo += np.array([0.08, 0.05, -0.02]) * (u**3)[:, None]  # slight yellowing at the tip
        parts.append((leaf, albedo + rng.normal(0, 0.015, albedo.shape)))
    return _object(parts, rng, two_sided=True, ambient=0.55, opacity=0.98)


# ---- bulldozer -------------------------------------------------------------------

YELLOW = np.array([0.95, 0.72, 0.08])
DARK = np.array([0.12, 0.12, 0.13])


def _rot_z_to(axis: str) -> np.ndarray:
    """Rotation taking +z to the given axis ('+y' or '-y')."""
    return np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float) if axis == "+y" else np.array(
        [[1, 0, 0], [0, 0, -1], [0, 1, 0]], float
    )


def _bulldozer(rng) -> GaussianCloud:
    ox, oy, oz = BULLDOZER_AT[0], BULLDOZER_AT[1], TABLE_TOP_Z
    sp = 0.0032
    parts = []
    for side in (-1, 1):  # tracks: a box with half-cylinder ends, treads as stripes
        yc = oy + side * 0.055
        body = pg.box((ox, yc, oz + 0.025), (0.07, 0.0175, 0.025), sp, rng, faces=("+y", "-y", "+z", "-z"))
        parts.append((body, _treads(body.points, rng)))
        for end in (-1, 1):
            r = 0.025

            def cyl(a, t, end=end, yc=yc):
                ang = a * np.pi - np.pi / 2  # half circle facing outward
                return np.stack(
                    [ox + end * (0.07 + r * np.cos(ang)), yc + t, oz + 0.025 + r * np.sin(ang) * end], 1
                )

            cap = pg.sample_surface(cyl, (0.0, 1.0), (-0.0175, 0.0175), sp, rng)
            flip = (cap.points[:, 0] - (ox + end * 0.07)) * cap.normals[:, 0] < 0
            cap.normals[flip] = -cap.normals[flip]
            parts.append((cap, _treads(cap.points, rng)))
            for s_end in (-1, 1):  # half-disc side plates of the rounded ends
                plate = pg.disc((0, 0, 0), r, sp, rng)
                keep = plate.points[:, 0] * end >= 0
                plate = pg.SurfaceSamples(plate.points[keep], plate.normals[keep], plate.tangents[keep], sp, plate.uv[keep])
                plate = plate.transformed(_rot_z_to("+y" if s_end > 0 else "-y"), (ox + end * 0.07, yc + s_end * 0.0175, oz + 0.025))
                parts.append((plate, np.tile(DARK, (len(plate), 1)) * 1.2))
        for wx in (-0.07, -0.035, 0.0, 0.035, 0.07):  # road wheels on the outer side
            wheel = pg.disc((0, 0, 0), 0.014, 0.0022, rng).transformed(
                _rot_z_to("+y" if side > 0 else "-y"), (ox + wx, yc + side * 0.0185, oz + 0.025)
            )
            rr = np.linalg.norm(wheel.points[:, [0, 2]] - [ox + wx, oz + 0.025], axis=1)
            rgb = np.where((rr < 0.006)[:, None], [0.55, 0.55, 0.55], YELLOW * 0.85)
            parts.append((wheel, rgb))
    hull = pg.box((ox - 0.01, oy, oz + 0.075), (0.07, 0.05, 0.025), sp, rng, faces=("+x", "-x", "+y", "-y", "+z", "-z"))
    parts.append((hull, _paint(hull.points, rng)))
    hood = pg.box((ox + 0.035, oy, oz + 0.104), (0.025, 0.035, 0.004), sp, rng, faces=("+x", "-x", "+y", "-y", "+z"))
    parts.append((hood, _paint(hood.points, rng) * 0.9))
    cab = pg.box((ox - 0.05, oy, oz + 0.128), (0.03, 0.042, 0.028), sp, rng, faces=("+x", "-x", "+y", "-y"))
    rel = cab.points - [ox - 0.05, oy, oz + 0.128]
    window = (np.abs(rel[:, 2]) < 0.018) & ((np.abs(rel[:, 0]) < 0.022) | (np.abs(rel[:, 1]) < 0.034)) & (rel[:, 2] > -0.012)
    cab_rgb = _paint(cab.points, rng)
    cab_rgb[window] = [0.18, 0.26, 0.32]
    parts.append((cab, cab_rgb))
    roof = pg.box((ox - 0.05, oy, oz + 0.159), (0.034, 0.046, 0.003), sp, rng)
    parts.append((roof, np.tile(DARK * 1.3, (len(roof), 1))))
    pipe = pg.revolution(lambda z: np.full_like(z, 0.005), 0.0, 0.04, 0.0022, rng, center=(ox + 0.03, oy + 0.028, oz + 0.1))
    parts.append((pipe, np.tile(DARK, (len(pipe), 1))))

    def blade_fn(u, v):  # u across (y), v up; curved face, concave to the front
        x = ox + 0.118 + 0.012 * (2 * v - 1) ** 2 - 0.006 * v
        return np.stack([x, oy + u, oz + 0.004 + 0.064 * v], 1)

    blade_front = pg.sample_surface(blade_fn, (-0.085, 0.085), (0.0, 1.0), sp, rng)
    fix = blade_front.normals[:, 0] < 0
    blade_front.normals[fix] = -blade_front.normals[fix]
    blade_back = pg.sample_surface(lambda u, v: blade_fn(u, v) - [0.005, 0, 0], (-0.085, 0.085), (0.0, 1.0), sp, rng)
    fix = blade_back.normals[:, 0] > 0
    blade_back.normals[fix] = -blade_back.normals[fix]
    edge = blade_front.points[:, 2] < oz + 0.009  # steel cutting edge
    front_rgb = _paint(blade_front.points, rng)
    front_rgb[edge] = [0.5, 0.5, 0.52]
    parts += [(blade_front, front_rgb), (blade_back, _paint(blade_back.points, rng) * 0.85)]
    for side in (-1, 1):  # push arms from the hull to the blade
        arm = pg.box((ox + 0.085, oy + side * 0.062, oz + 0.04), (0.03, 0.006, 0.007), sp, rng)
        parts.append((arm, _paint(arm.points, rng) * 0.9))
    return _object(parts, rng, ambient=0.5, opacity=0.99)


def _paint(points: np.ndarray, rng) -> np.ndarray:
    return YELLOW[None, :] * (1.0 + 0.04 * pg.smooth_noise(points, rng, 0.05))[:, None] + rng.normal(0, 0.01, (len(points), 3))


def _treads(points: np.ndarray, rng) -> np.ndarray:
    grousers = 0.5 + 0.5 * np.sign(np.sin(points[:, 0] * 2 * np.pi / 0.009) + np.sin(points[:, 2] * 2 * np.pi / 0.009))
    return DARK[None, :] * (0.8 + 0.6 * grousers)[:, None] + rng.normal(0, 0.01, (len(points), 3))


# ---- ball and mug ------------------------------------------------------------------


def _ball(rng) -> GaussianCloud:
    centre = np.array([BALL_AT[0], BALL_AT[1], TABLE_TOP_Z + BALL_RADIUS])
    s = pg.sphere(centre, BALL_RADIUS, 0.0028, rng)
    axis = np.array([0.3, 0.5, 0.81])
    axis /= np.linalg.norm(axis)
    stripe = np.abs(s.normals @ axis) < 0.12  # a white band on a tilted great circle
    albedo = np.tile([[0.82, 0.08, 0.07]], (len(s), 1))
    albedo[stripe] = [0.92, 0.9, 0.86]
    albedo *= (1.0 + 0.03 * pg.smooth_noise(s.points, rng, 0.04))[:, None]
    return _object([(s, albedo)], rng, ambient=0.45, opacity=0.99)


def _mug(rng) -> GaussianCloud:
    base = np.array([MUG_AT[0], MUG_AT[1], TABLE_TOP_Z])
    h, r, wall = 0.095, MUG_RADIUS, 0.0035
    sp = 0.003
    outer = pg.revolution(lambda z: np.full_like(z, r), 0.0005, h, sp, rng, center=base)
    inner = pg.revolution(lambda z: np.full_like(z, r - wall), 0.008, h, sp, rng, center=base, inward=True)
    rim = pg.disc(base + [0, 0, h], r, 0.002, rng, inner=r - wall)
    bottom = pg.disc(base + [0, 0, 0.008], r - wall, sp, rng)
    # Handle: half a torus in the y-z plane, sticking out toward -y.
    handle = pg.torus((0, 0, 0), 0.026, 0.0055, sp, rng, arc=(-np.pi / 2, np.pi / 2))
    to_world = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # local x -> -y, y -> z, z -> x
    handle = handle.transformed(to_world, base + [0.0, -(r - 0.003), 0.05])
    blue = np.array([0.16, 0.3, 0.66])
    hgt = outer.points[:, 2] - TABLE_TOP_Z
    albedo_out = blue[None, :] * (1.0 + 0.05 * pg.smooth_noise(outer.points, rng, 0.04))[:, None]
    albedo_out[(hgt > 0.07) & (hgt < 0.078)] = [0.9, 0.88, 0.82]  # a cream band
    cream = np.array([0.9, 0.88, 0.82])
    parts = [
        (outer, albedo_out),
        (inner, np.tile(cream * 0.9, (len(inner), 1))),
        (rim, np.tile(cream, (len(rim), 1))),
        (bottom, np.tile(cream * 0.8, (len(bottom), 1))),
        (handle, np.tile(blue, (len(handle), 1))),
    ]
    return _object(parts, rng, ambient=0.5, opacity=0.99)

"""Helpers for particle fields and contact: pure numpy functions of their arguments (and ctx).

They are pre-bound in field code (contract.HELPERS) and run in the worker like
the user's own code (same allocation caps and deadline). Every result is a
function of (arguments, ctx.seed, ctx's read-only arrays) only, so each frame
is computed from scratch and a particle keeps its birth time, lifetime and
velocity on every frame without state.

Contact is closed form (see docs/architecture.md, "Particles and contact"):
``ballistic`` computes a parabola, the time it meets the support under it
(``support_height``: the scene's support surfaces as height maps on the
layout grid, through ctx.support_tops / ctx.support_grid), a bounce that
keeps ``restitution`` of the normal speed and loses ``friction`` x the normal
impulse of the tangential speed, and so on for up to MAX_BOUNCES bounces;
when a bounce would rise less than REST_FRACTION of the source's size the
point slides (decelerating by friction x g) and stays at rest.
"""

from __future__ import annotations

import numpy as np

MAX_BOUNCES = 16
REST_FRACTION = 0.01  # a bounce lower than this share of the source's size ends in sliding / rest
DEFAULT_G_M = 9.81
_U64 = np.uint64
_MIX1, _MIX2, _GOLD = _U64(0xBF58476D1CE4E5B9), _U64(0x94D049BB133111EB), _U64(0x9E3779B97F4A7C15)
# (uint64 array arithmetic wraps modulo 2**64, which a hash wants)


def _ids(ctx) -> np.ndarray:
    k = int(getattr(ctx, "k", 0) or 0)
    return np.arange(k if k > 0 else int(ctx.n), dtype=np.uint64)


def pid_random(ctx, salt=0):
    """(K,) floats in [0, 1), one per particle (per point in scene fields), fixed for a (seed, salt):
    a hash of the id, so it does not depend on the order of other draws."""
    offset = ((int(ctx.seed) * 1_000_003 + int(salt) * 7_919) * 0x9E3779B97F4A7C15) % 2**64  # Python ints: exact
    x = _ids(ctx) * _GOLD + _U64(offset)
    x = (x ^ (x >> _U64(30))) * _MIX1
    x = (x ^ (x >> _U64(27))) * _MIX2
    x = x ^ (x >> _U64(31))
    return (x >> _U64(11)).astype(np.float64) / float(2**53)


def particle_life(t, ctx, start=0.0, end=None, lifetime=1.0, spread=0.3):
    """(age, frac, alive) per particle: births spread evenly (by a hash of pid) over [start, end)
    (end defaults to ctx.duration), each lifetime = lifetime x (1 +/- spread); age = t - birth (< 0
    before birth), frac = age / own lifetime clipped to [0, 1], alive = 1.0 while 0 <= age < lifetime."""
    end = float(ctx.duration) if end is None else float(end)
    u, v = pid_random(ctx, 101), pid_random(ctx, 202)
    birth = float(start) + (end - float(start)) * u
    life = np.maximum(float(lifetime) * (1.0 + float(spread) * (2.0 * v - 1.0)), 1e-3)
    age = float(t) - birth
    alive = ((age >= 0.0) & (age < life)).astype(np.float32)
    return age, np.clip(age / life, 0.0, 1.0), alive


def _gravity(ctx, gravity) -> float:
    if gravity is not None:
        return max(float(gravity), 1e-9)
    unit_m = getattr(ctx, "unit_m", None)
    return DEFAULT_G_M / float(unit_m) if unit_m else DEFAULT_G_M


def _has_supports(ctx) -> bool:
    return getattr(ctx, "support_tops", None) is not None and getattr(ctx, "support_grid", None) is not None


def support_height(ctx, xy, z=None):
    """(M,) height of the support surface under each xy (M, 2) (or (M, 3): its first two columns):
    the highest support top at or below z (M,) (a scalar, or None: the highest of all), from the
    scene's layout; the scene's bottom where there is none."""
    # reading ctx.support_tops raises the registry's message where the caller did not supply it
    return heights_under(ctx.support_tops, ctx.support_grid, xy, z)


def heights_under(tops, grid, xy, z=None, none=None):
    """support_height on the arrays themselves: ``tops`` (L, GX, GY) support top heights per cell (lowest
    level first, the scene's bottom where a level has none), ``grid`` (origin x, origin y, cell);
    ``none``: the height where no support is at or below z (default: the lowest of the maps)."""
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim == 1:
        xy = xy.reshape(1, -1)
    ox, oy, cell = (float(v) for v in grid)
    ix = np.clip(np.floor((xy[:, 0] - ox) / cell), 0, tops.shape[1] - 1).astype(np.int64)
    iy = np.clip(np.floor((xy[:, 1] - oy) / cell), 0, tops.shape[2] - 1).astype(np.int64)
    h = tops[:, ix, iy].astype(np.float64)  # (L, M)
    if z is None:
        return h.max(axis=0)
    bottom = float(tops.min()) if none is None else float(none)
    tol = 0.5 * cell
    zz = np.broadcast_to(np.asarray(z, dtype=np.float64), (xy.shape[0],))
    return np.where(h <= zz[None, :] + tol, h, bottom).max(axis=0)


def _ground(ctx, xy, z, fixed):
    """The ground under each point at or below z; -inf where there is none (below every support)."""
    if fixed is not None:
        return np.full(xy.shape[0], float(fixed))
    if not _has_supports(ctx):
        return np.full(xy.shape[0], -np.inf)
    return heights_under(ctx.support_tops, ctx.support_grid, xy, z, none=-np.inf)


def _fall_time(vz, dz, g):
    """Time until a point dz above the ground (dz < 0: below it), rising at vz, comes down to it (the later
    root)."""
    return (vz + np.sqrt(np.maximum(vz * vz + 2.0 * g * dz, 0.0))) / g  # dz < 0: it rises to a ground above it


def ballistic(t, p0, v0, ctx, t0=0.0, gravity=None, restitution=0.4, friction=0.4, z=None):
    """(M, 3) positions at time t of points launched from p0 (M, 3) with velocity v0 (M, 3) at time t0
    (a scalar or (M,)) under gravity (scene units / s^2; default 9.81 m/s^2 through ctx.unit_m, else 9.81),
    bouncing on the support under each point (the scene's supports; z= a fixed ground height instead)
    with `restitution` (share of the normal speed kept) and Coulomb `friction` (tangential speed lost =
    friction x the normal impulse; sliding decelerates by friction x g), until each comes to rest.
    Before t0 a point stays at p0. Without supports and z= it is plain free fall."""
    p = np.array(p0, dtype=np.float64, copy=True).reshape(-1, 3)
    v = np.array(np.broadcast_to(np.asarray(v0, dtype=np.float64), p.shape), copy=True)
    m = p.shape[0]
    g = _gravity(ctx, gravity)
    e = min(max(float(restitution), 0.0), 1.0)
    mu = max(float(friction), 0.0)
    rem = np.broadcast_to(np.maximum(float(t) - np.asarray(t0, dtype=np.float64), 0.0), (m,)).copy()
    size = float(np.max(np.asarray(ctx.extent, dtype=np.float64))) if m else 1.0
    rest_h = REST_FRACTION * max(size, 1e-6)
    tol = 1e-6 * max(size, 1.0)
    resting = np.zeros(m, dtype=bool)
    for _ in range(MAX_BOUNCES):
        active = (rem > 0.0) & ~resting
        if not active.any():
            break
        # the support under the highest point of this flight (a capture's base Gaussians poke a little
        # into what they stand on: thrown up, they land on its top; never rising above it, they stay)
        apex = p[:, 2] + np.maximum(v[:, 2], 0.0) ** 2 / (2.0 * g)
        ground = _ground(ctx, p, apex + tol, z)
        # below every support (inside the floor), or never rising above the one it starts in: it stays there
        ground = np.where(np.isfinite(ground) & (apex >= ground) | (z is not None) | ~_has_supports(ctx),
                          ground, p[:, 2])
        s = _fall_time(v[:, 2], p[:, 2] - ground, g)
        if z is None and np.isfinite(ground).any():
            for _ in range(3):  # land on the support under the landing point (beyond an edge: the one below)
                land = p[:, :2] + v[:, :2] * np.where(np.isfinite(s), s, 0.0)[:, None]
                there = np.minimum(_ground(ctx, land, apex + tol, None), apex)
                moved = np.isfinite(s) & np.isfinite(there) & (np.abs(there - ground) > tol)
                if not moved.any():
                    break
                ground = np.where(moved, there, ground)
                s = np.where(moved, _fall_time(v[:, 2], p[:, 2] - ground, g), s)
        hit = active & np.isfinite(s) & (s <= rem)
        fly = active & ~hit
        r = np.where(fly, rem, np.where(hit, s, 0.0))
        p += v * r[:, None]
        p[:, 2] -= 0.5 * g * r * r
        vz_in = v[:, 2] - g * r
        v[:, 2] = np.where(active, vz_in, v[:, 2])
        rem = np.where(fly, 0.0, rem - r)
        if not hit.any():
            break
        p[hit, 2] = ground[hit]
        vn = np.abs(vz_in[hit])
        vt = v[hit, :2]
        speed = np.linalg.norm(vt, axis=1)
        keep = np.maximum(speed - mu * (1.0 + e) * vn, 0.0) / np.maximum(speed, 1e-12)
        v[hit, :2] = vt * keep[:, None]
        v[hit, 2] = e * vn
        stops = np.zeros(m, dtype=bool)
        stops[hit] = (e * vn) ** 2 / (2.0 * g) < rest_h
        v[stops, 2] = 0.0
        resting |= stops
        # the next flight starts from the surface just hit
    resting |= rem > 0.0  # out of bounces: stays where it is, sliding
    if resting.any():
        idx = np.flatnonzero(resting & (rem > 0.0))
        vt = v[idx, :2]
        speed = np.linalg.norm(vt, axis=1)
        decel = max(mu * g, 1e-9)
        ts = np.minimum(rem[idx], speed / decel)
        dist = speed * ts - 0.5 * decel * ts * ts
        p[idx, :2] += vt / np.maximum(speed, 1e-12)[:, None] * dist[:, None]
        if z is None and _has_supports(ctx):  # it lies on the surface where it stopped (off an edge: the one below)
            rested = ground[idx] >= p[idx, 2] - tol  # on a support, not stuck below every one
            below = _ground(ctx, p[idx], p[idx, 2] + rest_h, None)
            p[idx, 2] = np.where(rested & np.isfinite(below), below, p[idx, 2])
    return p.astype(np.float32)


def curl_noise(p, t, scale=1.0, speed=1.0):
    """(M, 3) a smooth, divergence-free swirl field at points p (M, 3) and time t, components in about
    [-1, 1]; `scale` is the eddy size in scene units, `speed` how fast it changes. Displace smoke by
    amplitude x age x curl_noise(p, t, scale=...)."""
    q = np.asarray(p, dtype=np.float64).reshape(-1, 3) / max(float(scale), 1e-9)
    w = float(t) * float(speed)
    out = np.zeros_like(q)
    for k, (a, b, c) in ((1.0, (0.3, 1.7, 2.9)), (2.1, (4.1, 0.9, 5.3))):
        x, y, zz = q[:, 0] * k, q[:, 1] * k, q[:, 2] * k
        # curl of A = (sin(k y + a) + sin(k z + b'), sin(k z + b) + sin(k x + c'), sin(k x + c) + sin(k y + a'))
        out[:, 0] += (np.cos(y + a + w) - np.cos(zz + b - w)) / k
        out[:, 1] += (np.cos(zz + c + 0.7 * w) - np.cos(x + a - 0.7 * w)) / k
        out[:, 2] += (np.cos(x + b + 1.3 * w) - np.cos(y + c - 1.3 * w)) / k
    return (out / 3.0).astype(np.float32)


def color_ramp(x, colors):
    """(M, 3) colours along evenly spaced stops `colors` (a list of [r, g, b]) at x in [0, 1]."""
    stops = np.asarray(colors, dtype=np.float64)
    if stops.ndim != 2 or stops.shape[1] != 3 or stops.shape[0] < 1 or stops.dtype.kind not in "biuf":
        raise TypeError("color_ramp: colors must be a list of at least one [r, g, b]")
    x = np.clip(np.asarray(x, dtype=np.float64).reshape(-1), 0.0, 1.0)
    if stops.shape[0] == 1:
        return np.broadcast_to(stops[0], (x.shape[0], 3)).astype(np.float32)
    f = x * (stops.shape[0] - 1)
    i = np.minimum(np.floor(f).astype(np.int64), stops.shape[0] - 2)
    w = (f - i)[:, None]
    return np.clip(stops[i] * (1.0 - w) + stops[i + 1] * w, 0.0, 1.0).astype(np.float32)


FIRE = [[1.0, 1.0, 0.95], [1.0, 0.92, 0.35], [1.0, 0.55, 0.08], [0.85, 0.16, 0.04], [0.32, 0.3, 0.3]]


def fire_ramp(x):
    """(M, 3) fire colours over age x in [0, 1]: white, yellow, orange, red, then smoke grey."""
    return color_ramp(x, FIRE)


PARTICLE_HELPERS = {"pid_random": pid_random, "particle_life": particle_life, "ballistic": ballistic,
                    "support_height": support_height, "curl_noise": curl_noise, "color_ramp": color_ramp,
                    "fire_ramp": fire_ramp}

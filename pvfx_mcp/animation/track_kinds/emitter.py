"""The emitter track: new Gaussians (particles) from field code that declares ``PARTICLES = K``.

Its source (``ctx.xyz`` / ``ctx.rgb``) is the track's selection at rest (not driven: a selection track
may move the same Gaussians), or, without one, ``params["point"]`` ([x, y, z]) or ``params["box"]``
([[x0, y0, z0], [x1, y1, z1]]: SOURCE_BOX_POINTS points spread through it), coloured
``params["color"]`` (default white). Each frame's live particles become splats appended to the scene
(``animation.particles``: dead ones culled).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from pvfx_mcp.animation.particles import particle_cloud, particle_stats, scene_diagonal
from pvfx_mcp.errors import InvalidArgument

SOURCE_BOX_POINTS = 512


def _vec3(value, what: str) -> np.ndarray:
    try:
        v = np.asarray(value, np.float64).reshape(3)
    except (TypeError, ValueError):
        raise InvalidArgument(f"emitter params {what} must be [x, y, z] numbers") from None
    if not np.isfinite(v).all():
        raise InvalidArgument(f"emitter params {what} must be finite")
    return v


def source_points(cloud, source, params: dict, track_id: str) -> tuple[np.ndarray, np.ndarray]:
    """(xyz, rgb) float32 of the emitter's source: its selection, else params point / box."""
    if source is not None and len(source):
        idx = np.asarray(source, np.int64)
        return cloud.means[idx].astype(np.float32), cloud.base_rgb()[idx].astype(np.float32)
    color = np.clip(_vec3(params.get("color", [1.0, 1.0, 1.0]), "color"), 0.0, 1.0)
    if "point" in params:
        xyz = _vec3(params["point"], "point").reshape(1, 3)
    elif "box" in params:
        box = params["box"]
        if not isinstance(box, (list, tuple)) or len(box) != 2:
            raise InvalidArgument("emitter params box must be [[x0, y0, z0], [x1, y1, z1]]")
        lo, hi = _vec3(box[0], "box[0]"), _vec3(box[1], "box[1]")
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
        u = np.random.default_rng(0).random((SOURCE_BOX_POINTS, 3))  # fixed: the same source every call
        xyz = lo + (hi - lo) * u
    else:
        raise InvalidArgument(f"emitter track {track_id!r} has no source: give it a selection (selection_id), or "
                              "params point [x, y, z] or box [[x0, y0, z0], [x1, y1, z1]]")
    rgb = np.broadcast_to(color, xyz.shape)
    return xyz.astype(np.float32), np.ascontiguousarray(rgb, np.float32)


def check_emitter_program(program, track_id: str) -> None:
    if not program.is_emitter:
        raise InvalidArgument(f"track {track_id!r} is an emitter: its field code declares PARTICLES = K (the pool "
                              "size) and defines particle_centers(t, ctx), particle_colors(t, ctx), "
                              "particle_opacities(t, ctx); to move existing Gaussians use a selection track")
    if program.functions:
        raise InvalidArgument(f"track {track_id!r} is an emitter: it adds particles and moves nothing, so "
                              f"{', '.join(sorted(program.functions))}() do not belong here; put them on a selection "
                              "track of the same selection")


class EmitterTrack:
    kind = "emitter"

    def __init__(self, track_id: str, cloud, xyz: np.ndarray, rgb: np.ndarray, program, executor,
                 window: tuple[float, float], seed: int, ctx_extra: dict | None = None):
        self.track_id = track_id
        self.driven = np.zeros(0, np.int64)
        self.xyz, self.rgb = xyz, rgb
        for a in (self.xyz, self.rgb):
            a.setflags(write=False)
        self.program = program
        self.executor = executor
        self.window = (float(window[0]), float(window[1]))
        self.seed = int(seed)
        self.ctx_extra = dict(ctx_extra or {})
        self.sh_coeffs = int(cloud.sh.shape[1])
        self.diagonal = scene_diagonal(cloud)

    @classmethod
    def build(cls, env) -> "EmitterTrack":
        from pvfx_mcp.executor import compile_field

        if not env.code.strip():
            raise InvalidArgument(f"emitter track {env.track.id!r} has no field code yet: set_field with code that "
                                  "declares PARTICLES = K")
        program = compile_field(env.code)
        check_emitter_program(program, env.track.id)
        xyz, rgb = source_points(env.cloud, env.source, dict(env.track.params or {}), env.track.id)
        extra = dict(env.ctx_extra or {})
        studio = (env.extras or {}).get("studio")
        if studio is not None and "support_tops" not in extra and hasattr(studio, "support_ctx_extra"):
            extra.update(studio.support_ctx_extra(env.extras.get("scene_id"), env.code,
                                                  env.extras.get("owner", "local")))
        return cls(env.track.id, env.cloud, xyz, rgb, program, env.executor, env.window, env.seed, extra)

    @property
    def duration(self) -> float:
        return max(self.window[1] - self.window[0], 1e-6)

    def local(self, times: Sequence[float]) -> np.ndarray:
        start, end = self.window
        return np.round(np.clip(np.asarray(times, np.float64) - start, 0.0, max(end - start, 0.0)), 6)

    def particle_fields(self, times: Sequence[float]) -> list[dict]:
        """The particle arrays at each shared-clock time (distinct track times evaluated once)."""
        local = self.local(times)
        distinct = sorted(set(local.tolist()))
        if not distinct:
            return []
        out = self.executor.evaluate_particles(self.program, self.xyz, self.rgb, distinct, self.duration, self.seed,
                                               ctx_extra=self.ctx_extra)
        where = {t: f for t, f in zip(distinct, out)}
        return [where[t] for t in local.tolist()]

    def clouds(self, times: Sequence[float]) -> list:
        return [particle_cloud(f, self.sh_coeffs, self.diagonal) for f in self.particle_fields(times)]

    def frames(self, times: Sequence[float]):
        from pvfx_mcp.animation.timeline import TrackFrame

        return [TrackFrame(added=c) for c in self.clouds(times)]

    def stats(self, times: Sequence[float]) -> dict:
        """Particle diagnostics (alive count, opacity, mean height, spread) at ``times``."""
        return particle_stats(list(times), self.particle_fields(times))


def build(env) -> EmitterTrack:
    return EmitterTrack.build(env)

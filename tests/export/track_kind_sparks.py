"""A test track kind that adds Gaussians (more as time goes on): a timeline whose frames vary in count,
before the particle and generated kinds exist. ``register()`` installs it as the ``generated`` kind, in the
test process (undone by the fixture) and in each Ray worker (the local instance's worker setup hook)."""

from __future__ import annotations

import numpy as np

from pvfx_mcp.animation.timeline import TrackFrame, local_times, register_track_kind
from pvfx_mcp.scene.model import SH_C0, GaussianCloud

KIND = "generated"


class Sparks:
    kind = KIND

    def __init__(self, env):
        self.track_id = env.track.id
        self.driven = np.zeros(0, np.int64)
        self.window = env.window
        self.seed = env.seed
        self.cloud = env.cloud

    def count(self, t: float) -> int:
        return 40 + int(400 * t)

    def frames(self, times):
        lo, hi = self.cloud.bbox()
        centre, ext = (lo + hi) / 2, hi - lo
        k = self.cloud.sh.shape[1]
        out = []
        for t in local_times(times, self.window):
            n = self.count(float(t))
            rng = np.random.default_rng(self.seed * 1000 + n)
            means = centre + (rng.random((n, 3)) - 0.5) * ext * 0.5 + np.array([0.0, 0.0, 0.3 * ext[2] * t])
            sh = np.zeros((n, k, 3), np.float32)
            sh[:, 0, :] = (np.array([0.1, 0.45, 1.0]) - 0.5) / SH_C0
            added = GaussianCloud(means=means.astype(np.float32), quats=np.tile(np.float32([1, 0, 0, 0]), (n, 1)),
                                  scales=np.full((n, 3), 0.012 * float(ext.max()), np.float32),
                                  opacities=np.full(n, 0.9, np.float32), sh=sh)
            out.append(TrackFrame(added=added))
        return out


def build(env) -> Sparks:
    return Sparks(env)


def register() -> None:
    register_track_kind(KIND, build)

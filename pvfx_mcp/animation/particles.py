"""An emitter's particle fields as Gaussians, and what the diagnostics say about them.

``particle_cloud`` turns one frame's particle arrays (the executor's
particle_centers / colors / opacities / sizes) into a ``GaussianCloud`` of
isotropic splats that the timeline appends to the scene, so they are
depth-sorted with it by the renderer. Dead and unborn particles (opacity at or
under ``DEAD_OPACITY``) are **culled**, not kept transparent: a frame's count
is the scene's plus the live particles (PLY frames vary in length), and the
renderer never spends time on them.
"""

from __future__ import annotations

import numpy as np

from pvfx_mcp.scene.model import SH_C0, GaussianCloud

DEAD_OPACITY = 1.0 / 255.0
DEFAULT_SIZE_OF_DIAGONAL = 0.003  # particle_sizes default: 0.3% of the scene's diagonal (contract text)
MIN_SIZE_OF_DIAGONAL = 1e-5


def scene_diagonal(cloud: GaussianCloud) -> float:
    """The robust diagonal of a scene (stray Gaussians far away do not count)."""
    m = np.asarray(cloud.means, np.float64)
    m = m[np.isfinite(m).all(axis=1)]
    if len(m) < 2:
        return 1.0
    lo, hi = np.percentile(m, 1, axis=0), np.percentile(m, 99, axis=0)
    return max(float(np.linalg.norm(hi - lo)), 1e-6)


def particle_cloud(fields: dict, sh_coeffs: int, diagonal: float) -> GaussianCloud:
    """The live particles of one frame as splats: radius ``particle_sizes`` (default 0.3% of ``diagonal``),
    colour as the SH DC term (higher bands zero: the same from every side), ``sh_coeffs`` per channel."""
    centers = np.asarray(fields["particle_centers"], np.float32)
    opac = np.asarray(fields["particle_opacities"], np.float32)
    live = np.flatnonzero(opac > DEAD_OPACITY)
    k = len(live)
    sizes = fields.get("particle_sizes")
    if sizes is None:
        radius = np.full(k, DEFAULT_SIZE_OF_DIAGONAL * diagonal, np.float32)
    else:
        radius = np.maximum(np.asarray(sizes, np.float32)[live], MIN_SIZE_OF_DIAGONAL * diagonal)
    sh = np.zeros((k, max(int(sh_coeffs), 1), 3), np.float32)
    sh[:, 0, :] = (np.asarray(fields["particle_colors"], np.float32)[live] - 0.5) / SH_C0
    quats = np.zeros((k, 4), np.float32)
    quats[:, 0] = 1.0
    return GaussianCloud(means=centers[live].copy(), quats=quats, scales=np.repeat(radius[:, None], 3, axis=1),
                         opacities=opac[live].copy(), sh=sh)


def particle_stats(times, frames: list[dict]) -> dict:
    """Per sampled time: live count, mean opacity of the live ones, mean height and spread (RMS distance
    from their centroid) of the live centres; plus the pool size. JSON-ready."""
    rows = {"times": [], "alive": [], "alive_opacity": [], "mean_height": [], "spread": []}
    pool = 0
    for t, f in zip(times, frames):
        c = np.asarray(f["particle_centers"], np.float64)
        o = np.asarray(f["particle_opacities"], np.float64)
        pool = len(o)
        live = o > DEAD_OPACITY
        rows["times"].append(round(float(t), 3))
        rows["alive"].append(int(live.sum()))
        if live.any():
            p = c[live]
            rows["alive_opacity"].append(round(float(o[live].mean()), 4))
            rows["mean_height"].append(round(float(p[:, 2].mean()), 4))
            rows["spread"].append(round(float(np.sqrt(((p - p.mean(axis=0)) ** 2).sum(axis=1).mean())), 4))
        else:
            for key in ("alive_opacity", "mean_height", "spread"):
                rows[key].append(None)
    return {"pool": pool, **rows}


def stats_line(stats: dict) -> str:
    """One line for the diagnostics summary."""
    alive = stats["alive"]
    if not alive:
        return "particles: no samples"
    peak = int(np.argmax(alive))
    heights = [h for h in stats["mean_height"] if h is not None]
    line = (f"particles: pool {stats['pool']:,}; alive {alive[0]:,} at t={stats['times'][0]:g} s, peak {alive[peak]:,} "
            f"at t={stats['times'][peak]:g} s, {alive[-1]:,} at the end")
    if heights:
        line += f"; mean height {heights[0]:.3f} -> {heights[-1]:.3f} (max {max(heights):.3f})"
    spreads = [x for x in stats["spread"] if x is not None]
    if spreads:
        line += f"; spread up to {max(spreads):.3f}"
    return line

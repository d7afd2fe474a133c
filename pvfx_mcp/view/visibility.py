"""What each Gaussian of a large scene has been seen to add to a picture, over every full render of it.

A capture of millions of Gaussians hides most of them at preview sizes: inside
objects, behind the surface layer, or too faint to shift a pixel. Every full
render of the scene (the overview at load, static sheets, the static part of
every animation sheet) already composites each Gaussian's weight; summed over
the pixels, that is what it adds to that image. ``Seen`` keeps the largest such
figure per Gaussian over all those renders, in world units (pixels times the
pixel's world area at the Gaussian's depth), so a later camera at any distance
or resolution reads it back in its own pixels. Level of detail (``view.lod``)
leaves out what every view so far saw adding almost nothing, and checks the
result against full renders before using it.
"""

from __future__ import annotations

import threading

import numpy as np
import torch

from pvfx_mcp.renderer import Camera

MIN_GAUSSIANS = 400_000  # smaller scenes record nothing and are drawn in full (level of detail starts here)


def _depths(means: torch.Tensor, camera: Camera) -> torch.Tensor:
    v = torch.as_tensor(np.asarray(camera.viewmat, np.float32))
    return means @ v[2, :3] + v[2, 3]


class Seen:
    """Per scene Gaussian, the most it added to one image (world area); thread-safe."""

    def __init__(self, n: int):
        self.world = torch.zeros(n)
        self.renders = 0  # full renders recorded: what the figures cover (a plan refused earlier may pass now)
        self._lock = threading.Lock()

    def record(self, means: torch.Tensor, px: torch.Tensor, camera: Camera) -> None:
        """``px``: every Gaussian's pixel contribution through ``camera`` (``means``: their centres)."""
        z = _depths(means, camera).clamp_min(1e-6)
        self.record_world(px * (z / float(camera.fx)) ** 2)

    def record_drawn(self, drawn, camera: Camera) -> None:
        """What moved Gaussians added to one image: ``drawn`` holds ``(ids, px, depth)`` per part of it
        (``renderer.layers.render_over``'s ``added``: a band, a set), each splat at its depth where it was
        drawn. Ids past the scene's (added Gaussians) are not the scene's and are skipped."""
        world = torch.zeros_like(self.world)
        n = world.shape[0]
        for ids, px, depth in drawn:
            ids, px, depth = ids.cpu(), px.cpu(), depth.cpu()  # (the figures are kept on the CPU)
            keep = ids < n
            z = depth.clamp_min(1e-6)
            world.index_add_(0, ids[keep], (px * (z / float(camera.fx)) ** 2)[keep])
        self.record_world(world)

    def record_world(self, world: torch.Tensor) -> None:
        """(n,) each Gaussian's figure for one image, in world area."""
        with self._lock:
            torch.maximum(self.world, world, out=self.world)
            self.renders += 1

    def pixels(self, means: np.ndarray, cameras) -> np.ndarray:
        """(n,) the most each Gaussian would add to one image through any of ``cameras`` (from its rest
        position): its recorded world figure in those cameras' pixels."""
        m = torch.from_numpy(np.ascontiguousarray(means, np.float32))
        scale = torch.zeros(m.shape[0])
        for cam in cameras:
            z = _depths(m, cam).clamp_min(1e-6)
            torch.maximum(scale, (float(cam.fx) / z) ** 2, out=scale)
        with self._lock:
            return (self.world * scale).numpy()

"""The renderer on a GPU gives the CPU's images (issue 10: >= 50 dB); runs only where CUDA is present."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pvfx_mcp.renderer import NAMED_VIEWS, frame_bbox_camera, render

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(),
                                reason="no CUDA device here: the GPU path is unverified (README says so)")


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)


@pytest.mark.parametrize("name", ["plant.ply", "extra/playbot_lod2.ply"])
def test_cuda_render_matches_cpu(scenes_dir, name):
    from pvfx_mcp.scene import load_ply

    c = load_ply(scenes_dir / name)
    lo, hi = c.bbox()
    arrays = (c.means, c.quats, c.scales, c.opacities, c.sh)
    for view in ("front", "front-left", "top"):
        az, el = NAMED_VIEWS[view]
        cam = frame_bbox_camera(lo, hi, az, el, 384, 320, up=(0, -1, 0))
        cpu = render(*arrays, cam, background=(1.0, 1.0, 1.0), device="cpu")
        gpu = render(*arrays, cam, background=(1.0, 1.0, 1.0), device="cuda")
        assert gpu.rgb.device.type == "cuda"
        a, b = cpu.rgb.numpy(), gpu.rgb.cpu().numpy()
        assert a.std() > 0.05, "the CPU render is blank: the comparison would mean nothing"
        assert _psnr(a, b) >= 50.0, (name, view, _psnr(a, b))
        # the dominant-Gaussian map (picking) agrees almost everywhere too
        agree = float((cpu.top_id.numpy() == gpu.top_id.cpu().numpy()).mean())
        assert agree >= 0.99, (name, view, agree)

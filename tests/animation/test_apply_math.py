"""Covariance transport, Jacobian guards, SH recolouring and frame assembly on plain arrays."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from pvfx_mcp.animation.apply import (
    J_SINGULAR_MIN,
    apply_frame,
    recolour_sh,
    stabilise_jacobians,
    transform_covariances,
)
from pvfx_mcp.scene.model import SH_C0, GaussianCloud


def covariance(quats, scales):
    R = Rotation.from_quat(quats.astype(np.float64), scalar_first=True).as_matrix()
    M = R * scales[:, None, :].astype(np.float64)
    return M @ np.swapaxes(M, 1, 2)


def random_cloud(n=50, k=9, seed=0) -> GaussianCloud:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return GaussianCloud(
        means=rng.normal(size=(n, 3)).astype(np.float32),
        quats=q.astype(np.float32),
        scales=rng.uniform(0.01, 0.1, size=(n, 3)).astype(np.float32),
        opacities=rng.uniform(0.2, 1, size=n).astype(np.float32),
        sh=rng.normal(0, 0.3, size=(n, k, 3)).astype(np.float32),
    )


def test_covariance_follows_rotation_and_stretch():
    c = random_cloud()
    R = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    J = np.broadcast_to(R @ np.diag([2.0, 1.0, 0.5]), (c.n, 3, 3))
    q, s = transform_covariances(c.quats, c.scales, J)
    want = J @ covariance(c.quats, c.scales) @ np.swapaxes(J, 1, 2)
    np.testing.assert_allclose(covariance(q, s), want, rtol=1e-4, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)


def test_jacobian_guards():
    J = np.stack([np.full((3, 3), np.nan), np.zeros((3, 3)), np.diag([1.0, 1.0, 0.0]), np.diag([1e6, 1.0, 1.0])])
    out = stabilise_jacobians(J)
    np.testing.assert_allclose(out[0], np.eye(3))
    np.testing.assert_allclose(out[1], np.eye(3))
    assert np.isclose(np.linalg.svd(out[2], compute_uv=False).min(), J_SINGULAR_MIN)
    assert np.linalg.svd(out[3], compute_uv=False).max() <= 20.0 + 1e-9


def test_recolour_sets_dc_keeps_unchanged_and_damps_bands():
    c = random_cloud(k=9)
    rest_rgb = c.base_rgb()
    gold = np.array([1.0, 0.8, 0.1], np.float32)
    new = rest_rgb.copy()
    new[:25] = gold
    out = recolour_sh(c.sh, rest_rgb, new)
    np.testing.assert_array_equal(out[25:], c.sh[25:])  # untouched Gaussians keep every band bit for bit
    np.testing.assert_allclose(SH_C0 * out[:25, 0] + 0.5, np.broadcast_to(gold, (25, 3)), atol=1e-6)
    k = np.clip(1 - np.abs(gold - rest_rgb[:25]).mean(axis=1) / 0.25, 0, 1)
    np.testing.assert_allclose(out[:25, 1:], c.sh[:25, 1:] * k[:, None, None], rtol=1e-5, atol=1e-7)


def test_apply_frame_touches_only_the_selection():
    c = random_cloud()
    mask = np.zeros(c.n, bool)
    mask[10:20] = True
    fields = {"centers": c.means[mask] + 1.0, "opacities": np.zeros(10, np.float32)}
    f = apply_frame(c, mask, fields)
    np.testing.assert_array_equal(f.means[~mask], c.means[~mask])
    np.testing.assert_allclose(f.means[mask], c.means[mask] + 1.0)
    assert (f.opacities[mask] == 0).all() and (f.opacities[~mask] == c.opacities[~mask]).all()
    # unchanged attributes are shared, read-only, never copied back into the rest cloud
    assert np.shares_memory(f.sh, c.sh) and not f.sh.flags.writeable
    assert c.means.flags.writeable and not np.shares_memory(f.means, c.means)

"""The embedded tabletop: deterministic, labelled, separated objects, surfaces without holes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pvfx_mcp.errors import NotFoundError
from pvfx_mcp.scene import LABEL_NAMES, load_default_scene, load_scene, load_scene_file
from pvfx_mcp.scene.default_scene import TABLE_TOP_Z, generate_tabletop
from pvfx_mcp.scene.up_detect import thin_axes

ON_TABLE = ("vase", "bulldozer", "ball", "mug")


@pytest.fixture(scope="module")
def scene():
    return load_default_scene()


def _mask(scene, *names):
    return np.isin(scene.labels, [k for k, v in scene.label_names.items() if v in names])


def test_deterministic_and_seeded():
    a, b = generate_tabletop(0), generate_tabletop(0)
    assert np.array_equal(a.means, b.means) and np.array_equal(a.sh, b.sh)
    c = generate_tabletop(1)
    assert a.n != c.n or not np.array_equal(a.means, c.means)


def test_size_labels_and_frame(scene):
    assert 50_000 <= scene.cloud.n <= 150_000
    assert scene.frame.up_axis == "+z" and scene.source == "builtin:tabletop"
    assert set(scene.label_names.values()) >= {"floor", "table", "vase", "plant", "bulldozer", "ball"}
    counts = np.bincount(scene.labels, minlength=len(LABEL_NAMES))
    assert counts.min() > 1000, counts
    assert scene.labels.shape == (scene.cloud.n,) and scene.labels.dtype == np.int32
    # Loaded scenes are copies: mutating one does not change the next.
    scene2 = load_default_scene()
    scene2.cloud.means[:] = 0
    assert load_default_scene().cloud.means.any()
    with pytest.raises(NotFoundError, match="tabletop"):
        load_default_scene("castle")


def test_objects_stand_on_the_table_apart(scene):
    means = scene.cloud.means
    table = means[_mask(scene, "table")]
    assert abs(table[:, 2].max() - TABLE_TOP_Z) < 1e-3
    groups = {"vase+plant": _mask(scene, "vase", "plant"), **{n: _mask(scene, n) for n in ON_TABLE[1:]}}
    for name, m in groups.items():
        assert abs(means[m, 2].min() - TABLE_TOP_Z) < 0.01, name  # resting on the top, not sunk or floating
    names = list(groups)
    for i, a in enumerate(names):
        tree = cKDTree(means[groups[a]])
        for b in names[i + 1:]:
            gap = tree.query(means[groups[b]], k=1)[0].min()
            assert gap > 0.02, (a, b, gap)  # separable by position
    # The plant grows out of the vase, above its rim.
    plant, vase = means[_mask(scene, "plant")], means[_mask(scene, "vase")]
    assert plant[:, 2].min() > vase[:, 2].max() - 0.03


def test_surface_gaussians_are_flat_along_the_surface(scene):
    cloud = scene.cloud
    thin, ratio = thin_axes(cloud.quats, cloud.scales)
    assert np.quantile(ratio, 0.99) < 0.2
    floor = _mask(scene, "floor")
    assert np.abs(thin[floor, 2]).min() > 0.999  # floor: thin axis straight up
    ball = _mask(scene, "ball")
    centre = cloud.means[ball].mean(axis=0)
    radial = cloud.means[ball] - centre
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    assert np.abs((thin[ball] * radial).sum(1)).min() > 0.99  # ball: thin axis along the normal
    assert np.median(cloud.opacities) > 0.9


def test_colours_are_what_the_labels_say(scene):
    rgb = scene.cloud.base_rgb()

    def mean(name):
        return rgb[_mask(scene, name)].mean(axis=0)

    r, g, b = mean("ball")
    assert r > 2 * g and r > 2 * b  # red
    r, g, b = mean("plant")
    assert g > r and g > b  # green
    r, g, b = mean("bulldozer")
    assert r > b + 0.2 and g > b + 0.1  # yellow (with dark treads)


def test_table_top_renders_without_holes(scene):
    from pvfx_mcp.renderer import look_at, render

    table = scene.cloud.subset(_mask(scene, "table"))
    cam = look_at((0, 0, 2.5), (0, 0, TABLE_TOP_Z), up=(-1, 0, 0), width=96, height=96, fov_deg=30)
    out = render(table.means, table.quats, table.scales, table.opacities, table.sh, cam)
    alpha = out.alpha.numpy()
    # Pixels well inside the table top's footprint are fully covered.
    cx, cy = np.meshgrid(np.arange(96) + 0.5, np.arange(96) + 0.5)
    ray = np.stack([(cx - cam.cx) / cam.fx, (cy - cam.cy) / cam.fy, np.ones_like(cx)], -1) @ cam.viewmat[:3, :3]
    t = (TABLE_TOP_Z - cam.position[2]) / ray[..., 2]
    hit = cam.position + ray * t[..., None]
    inside = (np.abs(hit[..., 0]) < 0.33) & (np.abs(hit[..., 1]) < 0.53)
    assert inside.sum() > 1000
    assert alpha[inside].min() > 0.98


def test_ply_export_keeps_labels(scene, tmp_path):
    path = scene.save_ply(tmp_path / "tabletop.ply")
    back = load_scene_file(path)
    assert back.frame.up_axis == "+z" and back.frame.method == "detected"
    assert back.label_names == scene.label_names
    assert np.array_equal(back.labels, scene.labels)
    np.testing.assert_allclose(back.cloud.means, scene.cloud.means, atol=1e-7)
    assert load_scene("builtin:tabletop").cloud.n == scene.cloud.n

import numpy as np
from plyfile import PlyData

from pvfx_mcp.export import write_ply_frames
from pvfx_mcp.scene import load_ply
from pvfx_mcp.scene.frame import CanonicalFrame

INRIA = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
         "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]


def test_frames_round_trip_in_the_file_frame(small_plant, tmp_path):
    frame = CanonicalFrame.for_up("-y").centred_on(small_plant.means, "bottom")
    canonical = frame.to_canonical(small_plant)
    clouds = []
    for t in range(3):  # lift the whole thing along canonical +z, fade it
        c = canonical.copy()
        c.means[:, 2] += 0.1 * t
        c.opacities *= 1.0 - 0.3 * t
        clouds.append(c)
    seen = []
    paths = write_ply_frames(iter(clouds), tmp_path / "plys", to_file=frame.to_file, total=3,
                             progress=lambda d, t, m: seen.append(d))
    assert [p.name for p in paths] == ["frame_0000.ply", "frame_0001.ply", "frame_0002.ply"]
    assert seen == [1, 2, 3]
    assert sorted(p.name for p in (tmp_path / "plys").iterdir()) == [p.name for p in paths]

    back = load_ply(paths[2])
    expect = frame.to_file(clouds[2])
    np.testing.assert_allclose(back.means, expect.means, atol=1e-5)
    # PLY logits are clamped to +-9.21 (opacity 1e-4 .. 1 - 1e-4), as in the Inria converters
    np.testing.assert_allclose(back.opacities, np.clip(expect.opacities, 1e-4, 1 - 1e-4), atol=1e-5)
    np.testing.assert_allclose(np.abs((back.quats * expect.quats).sum(1)), 1.0, atol=1e-5)
    # canonical +z is the file's -y: the lift shows up as y decreasing
    first = load_ply(paths[0])
    np.testing.assert_allclose(first.means[:, 1] - back.means[:, 1], 0.2, atol=1e-5)
    # frame 0 is the scene at rest, in the file's own coordinates
    np.testing.assert_allclose(first.means, small_plant.means, atol=1e-5)

    names = [p.name for p in PlyData.read(str(paths[0]))["vertex"].properties]
    assert names == INRIA  # the layout splat viewers expect (degree-0 SH)

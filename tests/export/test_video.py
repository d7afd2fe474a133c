import imageio.v3 as iio
import numpy as np
import pytest

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.export import ExportCancelled, export_video, fixed, orbit, write_gif, write_mp4


def moving_square(i: int, h: int = 49, w: int = 65) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.stack([xx * 255 // w, yy * 255 // h, np.full_like(xx, 60)], axis=-1).astype(np.uint8)
    x0 = 4 + 5 * i
    img[10:30, x0 : x0 + 16] = (255, 255, 255)
    return img


def test_mp4_round_trip_odd_size_padded(tmp_path):
    frames = [moving_square(i) for i in range(10)]
    seen = []
    path = write_mp4(iter(frames), tmp_path / "clip.mp4", fps=12, total=10,
                     progress=lambda d, t, m: seen.append((d, t)))
    assert seen[-1] == (10, 10)
    back = iio.imread(path)
    assert back.shape == (10, 50, 66, 3)  # padded to even sizes
    for f, b in zip(frames, back):
        assert np.abs(b[:49, :65].astype(int) - f).mean() < 8
    # the moving square moved: frames differ where it went
    assert back[9, 20, 50].min() > 200 and back[0, 20, 50].min() < 200
    meta = iio.immeta(path)
    assert abs(meta["fps"] - 12) < 0.01 and meta["codec"] == "h264"
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]  # no temp left


def test_gif_round_trip(tmp_path):
    frames = [moving_square(i) for i in range(8)]
    path = write_gif(frames, tmp_path / "clip.gif", fps=10)
    back = iio.imread(path, index=None)
    assert back.shape[:3] == (8, 49, 65)
    for f, b in zip(frames, back):
        assert np.abs(b[..., :3].astype(int) - f).mean() < 10
    from PIL import Image

    with Image.open(path) as im:
        assert im.info["loop"] == 0 and im.info["duration"] == 100


def test_cancel_and_bad_input_leave_no_file(tmp_path):
    calls = []

    def should_cancel():
        calls.append(1)
        return len(calls) >= 3

    with pytest.raises(ExportCancelled):
        write_mp4((moving_square(i) for i in range(10)), tmp_path / "c.mp4", should_cancel=should_cancel)
    with pytest.raises(InvalidArgument):
        write_mp4([moving_square(0), moving_square(1, h=20)], tmp_path / "d.mp4")
    with pytest.raises(InvalidArgument):
        export_video(lambda i: moving_square(i), 3, tmp_path / "e.avi")
    assert list(tmp_path.iterdir()) == []


def test_export_video_from_render_callable(tmp_path):
    path = export_video(moving_square, 5, tmp_path / "r.gif", fps=5)
    assert iio.imread(path, index=None).shape[0] == 5


def test_camera_paths():
    from pvfx_mcp.renderer import orbit_camera

    cams = orbit((0, 0, 0), 2.0, 20.0, n_frames=8, turns=1.0, start_azimuth_deg=90, width=64, height=48)
    assert len(cams) == 8
    ref = orbit_camera((0, 0, 0), 90 + 45 * 3, 20.0, 2.0, (0, 0, 1), 64, 48, 40.0)
    np.testing.assert_allclose(cams[3].viewmat, ref.viewmat, atol=1e-9)
    eyes = [np.linalg.inv(np.asarray(c.viewmat))[:3, 3] for c in cams]
    assert all(abs(np.linalg.norm(e) - 2.0) < 1e-6 for e in eyes)
    assert np.linalg.norm(eyes[0] - eyes[4]) > 3.0  # opposite sides of the circle
    assert fixed(cams[0], 4) == [cams[0]] * 4

"""`pvfx-mcp info` and `pvfx-mcp render` through pvfx_mcp.cli.main."""

from __future__ import annotations

import json

import imageio.v3 as iio
import numpy as np
import pytest

from pvfx_mcp.cli import main
from pvfx_mcp.scene import load_scene_file


def test_info_text_for_a_capture(scenes_dir, capsys):
    assert main(["info", str(scenes_dir / "plant.ply")]) == 0
    out = capsys.readouterr().out
    assert "113,648" in out and "SH degree  0" in out
    assert "up axis    -y (detected" in out


def test_info_json_for_the_default_scene(capsys):
    assert main(["info", "tabletop", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["up"] == {"axis": "+z", "confidence": 1.0, "method": "builtin", "cue": "generated with +z up"}
    names = {x["name"] for x in info["labels"]}
    assert {"floor", "table", "vase", "plant", "bulldozer", "ball"} <= names
    assert sum(x["gaussians"] for x in info["labels"]) == info["gaussians"]


def test_info_with_stated_up(scenes_dir, capsys):
    assert main(["info", str(scenes_dir / "extra/playbot_lod2.ply"), "--up", "+z", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["up"]["method"] == "user" and info["up"]["axis"] == "+z" and info["sh_degree"] == 2
    assert info["bbox_file"] == info["bbox_canonical"]


def _image(path):
    img = iio.imread(path)
    assert img.ndim == 3 and img.shape[2] == 3
    return img.astype(np.float64) / 255


def test_render_named_view_and_orbit(tmp_path, capsys):
    out = tmp_path / "front.png"
    assert main(["render", "tabletop", "--view", "front", "--width", "64", "--height", "48",
                 "--background", "255,255,255", "--out", str(out)]) == 0
    img = _image(out)
    assert img.shape == (48, 64, 3)
    not_bg = (img < 0.97).any(axis=2)
    assert 0.05 < not_bg.mean() < 0.95 and img.std() > 0.05  # something drawn, not a blank frame
    out2 = tmp_path / "orbit.png"
    assert main(["render", "tabletop", "--azimuth", "200", "--elevation", "35", "--width", "48",
                 "--height", "48", "--out", str(out2)]) == 0
    assert _image(out2).std() > 0.05


def test_camera_json_is_in_the_file_frame(scenes_dir, tmp_path):
    """A file-frame camera sees what the matching canonical view sees, SH degree 2 included."""
    from pvfx_mcp.renderer import frame_bbox_camera

    path = scenes_dir / "extra/playbot_lod2.ply"
    scene = load_scene_file(path)
    lo, hi = scene.cloud.bbox()
    cam = frame_bbox_camera(lo, hi, 30.0, 20.0, 64, 64)
    to_canonical = np.eye(4)
    to_canonical[:3, :3], to_canonical[:3, 3] = scene.frame.rotation, scene.frame.offset
    data = cam.to_json()
    data["viewmat"] = (cam.viewmat @ to_canonical).tolist()  # world(file) -> canonical -> camera
    (tmp_path / "cam.json").write_text(json.dumps(data))
    assert main(["render", str(path), "--camera", str(tmp_path / "cam.json"), "--out", str(tmp_path / "a.png")]) == 0
    assert main(["render", str(path), "--azimuth", "30", "--elevation", "20", "--width", "64", "--height", "64",
                 "--out", str(tmp_path / "b.png")]) == 0
    a, b = _image(tmp_path / "a.png"), _image(tmp_path / "b.png")
    assert a.std() > 0.05
    assert np.abs(a - b).mean() < 2 / 255


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--view", "sideways"], "valid views: front, front-left"),
        (["--background", "red"], "three numbers R,G,B"),
        (["--background", "1,2"], "three numbers R,G,B"),
        (["--elevation", "90"], "strictly between -90 and 90"),
        (["--camera", "/nonexistent/cam.json"], "no such file"),
        (["--view", "front", "--azimuth", "10"], "not both"),
    ],
)
def test_render_bad_arguments(tmp_path, capsys, extra, message):
    assert main(["render", "tabletop", *extra, "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "x.png").exists()


def test_render_bad_output_and_scene(tmp_path, capsys):
    assert main(["render", "tabletop", "--out", str(tmp_path / "missing" / "x.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["render", "tabletop", "--out", str(tmp_path / "x.gif")]) == 2
    assert ".png or .jpg" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "none.ply"), "--out", str(tmp_path / "x.png")]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text('{"fx": 1}')
    assert main(["render", "tabletop", "--camera", str(bad), "--out", str(tmp_path / "x.png")]) == 2
    assert "missing" in capsys.readouterr().err
    assert main(["info", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_info_up_written_with_equals_sign(capsys):
    assert main(["info", "builtin:tabletop", "--up=-y", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["up"]["axis"] == "-y" and info["up"]["method"] == "user"
    # The generated z extent (0 .. 1.23 m) is now along canonical y.
    assert info["bbox_canonical"]["min"][1] == 0.0 and info["bbox_canonical"]["max"][1] > 1.2

"""Training cameras beside a scene file: the best up cue there is.

People hold cameras upright, so the cameras' mean up vector is the world's
up. Two layouts are read:

- ``cameras.json`` (the Inria 3DGS trainer's output): a list of
  ``{"position": [3], "rotation": [[3x3]], ...}`` where ``rotation`` is
  camera-to-world in OpenCV axes (x right, y down, z forward), so a camera's
  up is ``-rotation[:, 1]`` and it looks along ``rotation[:, 2]``. The
  trainer writes it in the run folder, two levels above
  ``point_cloud/iteration_N/point_cloud.ply``; both places are searched.
- ``transforms.json`` (nerfstudio, instant-ngp): ``{"frames": [{"transform_matrix":
  4x4}, ...]}``, camera-to-world in OpenGL axes (x right, y up, z back): up is
  column 1, the view direction minus column 2. nerfstudio records the
  transform it applied to COLMAP's poses (``applied_transform``) and, beside a
  trained model, the one its data parser applied (``dataparser_transforms.json``);
  each is tried, since a splat may live in either frame.

A rig is used only where its cameras look at the cloud (most sampled
Gaussians in front of most cameras): a sidecar from another frame (an edited,
re-centred or re-scaled export) is ignored, with the reason given.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pvfx_mcp.scene.frame import AXES, axis_vector
from pvfx_mcp.scene.orientation.cues import Cue
from pvfx_mcp.scene.orientation.sample import OrientationSample

W_CAMERAS = 10.0
SIDECAR_NAMES = ("cameras.json", "transforms.json")
MAX_SIDECAR_BYTES = 64 * 1024 * 1024
MAX_CAMERAS = 100_000
VIEW_HALF_ANGLE_COS = np.cos(np.radians(40.0))
MIN_IN_VIEW = 0.3  # median share of sampled Gaussians inside a camera's 40-degree cone
CHECK_CAMERAS = 64
CHECK_POINTS = 4000


class SidecarError(ValueError):
    """A sidecar that cannot be read as cameras (the message says why)."""


@dataclass(frozen=True)
class CameraRig:
    path: Path
    kind: str  # "Inria 3DGS cameras.json" | "nerfstudio/instant-ngp transforms.json"
    frame: str  # which frame hypothesis was used ("as stored", "data parser frame", ...)
    positions: np.ndarray  # (K, 3)
    ups: np.ndarray  # (K, 3) unit
    forwards: np.ndarray  # (K, 3) unit

    @property
    def count(self) -> int:
        return int(len(self.positions))

    def mean_up(self) -> tuple[np.ndarray, float]:
        """Unit mean up vector and its consistency (length of the mean of unit ups, 0..1)."""
        m = self.ups.mean(axis=0)
        k = float(np.linalg.norm(m))
        return (m / k if k > 0 else np.array([0.0, 0.0, 1.0])), k


def find_sidecars(source_path: str | Path | None) -> list[Path]:
    """Sidecar files beside the scene file (and in an Inria run folder), nearest first."""
    if source_path is None:
        return []
    p = Path(source_path)
    folders = [p.parent]
    if p.parent.name.startswith("iteration_") and p.parent.parent.name == "point_cloud":
        folders.append(p.parent.parent.parent)
    out = []
    for folder in folders:
        for name in SIDECAR_NAMES:
            candidate = folder / name
            if candidate.is_file():
                out.append(candidate)
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _read_json(path: Path):
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise SidecarError(f"cannot read {path.name}: {exc.strerror or exc}") from None
    if size > MAX_SIDECAR_BYTES:
        raise SidecarError(f"{path.name} is {size / 2**20:.0f} MiB, over the {MAX_SIDECAR_BYTES // 2**20} MiB limit")
    try:
        return json.loads(path.read_bytes())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise SidecarError(f"{path.name} is not valid JSON ({type(exc).__name__})") from None


def _matrix(value, shape: tuple[int, int], what: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise SidecarError(f"{what} is not a {shape[0]}x{shape[1]} matrix of numbers") from None
    if m.shape != shape or not np.all(np.isfinite(m)):
        raise SidecarError(f"{what} is not a finite {shape[0]}x{shape[1]} matrix")
    return m


def _pose(value, what: str) -> np.ndarray:
    """The top 3x4 of a 4x4 (or a 3x4) camera-to-world matrix."""
    rows = len(value) if isinstance(value, list) else 0
    return _matrix(value, (4, 4) if rows == 4 else (3, 4), what)[:3]


def _inria_rig(path: Path, data) -> list[CameraRig]:
    cams = data.get("cameras") if isinstance(data, dict) else data
    if not isinstance(cams, list) or not cams:
        raise SidecarError(f"{path.name} holds no list of cameras")
    if len(cams) > MAX_CAMERAS:
        raise SidecarError(f"{path.name} lists {len(cams)} cameras, over the {MAX_CAMERAS} limit")
    pos, rot = [], []
    for i, cam in enumerate(cams):
        if not isinstance(cam, dict) or "position" not in cam or "rotation" not in cam:
            raise SidecarError(f"{path.name}: camera {i} has no position/rotation")
        pos.append(_matrix([cam["position"]], (1, 3), f"{path.name}: camera {i} position")[0])
        rot.append(_matrix(cam["rotation"], (3, 3), f"{path.name}: camera {i} rotation"))
    r = np.stack(rot)
    return [CameraRig(path, "Inria 3DGS cameras.json", "as stored", np.stack(pos),
                      _unit(-r[:, :, 1]), _unit(r[:, :, 2]))]


def _nerf_rigs(path: Path, data) -> list[CameraRig]:
    frames = data.get("frames") if isinstance(data, dict) else None
    if not isinstance(frames, list) or not frames:
        raise SidecarError(f"{path.name} holds no 'frames' list")
    if len(frames) > MAX_CAMERAS:
        raise SidecarError(f"{path.name} lists {len(frames)} frames, over the {MAX_CAMERAS} limit")
    mats = []
    for i, fr in enumerate(frames):
        if not isinstance(fr, dict) or "transform_matrix" not in fr:
            raise SidecarError(f"{path.name}: frame {i} has no transform_matrix")
        mats.append(_pose(fr["transform_matrix"], f"{path.name}: frame {i} transform_matrix"))
    c2w = np.stack(mats)  # (K, 3, 4), OpenGL camera axes
    kind = "nerfstudio/instant-ngp transforms.json"
    frames_to_try = [("as stored", np.eye(3), np.zeros(3), 1.0)]
    applied = data.get("applied_transform")
    if applied is not None:
        a = _matrix(applied, (3, 4), f"{path.name}: applied_transform")
        inv = np.linalg.inv(a[:, :3])
        frames_to_try.append(("COLMAP frame (applied_transform undone)", inv, -inv @ a[:, 3], 1.0))
    parser = path.parent / "dataparser_transforms.json"
    if parser.is_file():
        d = _read_json(parser)
        if isinstance(d, dict) and "transform" in d:
            t = _matrix(d["transform"], (3, 4), "dataparser_transforms.json: transform")
            scale = float(d.get("scale", 1.0)) if isinstance(d.get("scale", 1.0), (int, float)) else 1.0
            frames_to_try.append(("nerfstudio data parser frame", t[:, :3], t[:, 3], scale))
    rigs = []
    for name, rot, shift, scale in frames_to_try:
        positions = scale * (c2w[:, :, 3] @ rot.T + shift)
        rigs.append(CameraRig(path, kind, name, positions, _unit(c2w[:, :, 1] @ rot.T),
                              _unit(-c2w[:, :, 2] @ rot.T)))
    return rigs


def read_camera_rigs(path: str | Path) -> list[CameraRig]:
    """Every frame hypothesis for the cameras in ``path``; raises SidecarError."""
    path = Path(path)
    data = _read_json(path)
    if path.name == "transforms.json":
        return _nerf_rigs(path, data)
    return _inria_rig(path, data)


def in_view_share(rig: CameraRig, sample: OrientationSample) -> float:
    """Median over cameras of the share of sampled Gaussians inside the camera's 40-degree cone."""
    rng = np.random.default_rng(3)
    pts = sample.means
    if len(pts) > CHECK_POINTS:
        pts = pts[rng.choice(len(pts), CHECK_POINTS, replace=False)]
    cams = np.arange(rig.count)
    if len(cams) > CHECK_CAMERAS:
        cams = np.sort(rng.choice(rig.count, CHECK_CAMERAS, replace=False))
    shares = []
    for i in cams:
        d = pts - rig.positions[i]
        dist = np.linalg.norm(d, axis=1)
        cos = (d @ rig.forwards[i]) / np.maximum(dist, 1e-12)
        shares.append(float((cos > VIEW_HALF_ANGLE_COS).mean()))
    return float(np.median(shares)) if shares else 0.0


def nearest_axis(v: np.ndarray) -> tuple[str, float]:
    """The file axis nearest to unit vector ``v`` and the angle to it in degrees."""
    cos = np.array([axis_vector(a) @ v for a in AXES])
    i = int(np.argmax(cos))
    return AXES[i], float(np.degrees(np.arccos(np.clip(cos[i], -1.0, 1.0))))


def camera_cue(source_path: str | Path | None, sample: OrientationSample) -> tuple[Cue | None, list[str]]:
    """The cameras' up as a cue (None when there is no usable sidecar) and notes on what was ignored."""
    notes: list[str] = []
    for path in find_sidecars(source_path):
        try:
            rigs = read_camera_rigs(path)
        except SidecarError as exc:
            notes.append(f"{path.name} beside the file was ignored: {exc}")
            continue
        scored = [(in_view_share(rig, sample), rig) for rig in rigs]
        share, rig = max(scored, key=lambda t: t[0])
        if share < MIN_IN_VIEW:
            notes.append(f"{path.name} beside the file was ignored: its {rig.count} cameras do not look at this "
                         f"scene (a median {share:.0%} of it in view), so it is from another frame or another scene")
            continue
        up, consistency = rig.mean_up()
        axis, tilt = nearest_axis(up)
        scores = np.array([W_CAMERAS * consistency * float(axis_vector(a) @ up) for a in AXES])
        where = "beside the file" if path.parent == Path(source_path).parent else "in the training run folder"
        reason = (f"{path.name} {where} ({rig.count} cameras, {rig.kind}"
                  + (f", {rig.frame}" if rig.frame != "as stored" else "")
                  + f"): the cameras' up is {tilt:.0f} deg from {axis}")
        if tilt > 30:
            notes.append(f"the capture is tilted {tilt:.0f} deg from {axis}; pvfx stands scenes on a file axis, so "
                         "it will lean by that much")
        return Cue("cameras", scores, reason), notes
    return None, notes

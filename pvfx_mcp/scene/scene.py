"""``Scene``: a cloud in the canonical frame, its frame, its source and labels."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene.frame import CanonicalFrame, normalize_axis_name
from pvfx_mcp.scene.model import GaussianCloud
from pvfx_mcp.scene.ply_io import read_ply, save_ply
from pvfx_mcp.scene.splat_io import load_splat
from pvfx_mcp.scene.up_detect import detect_up
from pvfx_mcp.scene.validate import SUPPORTED_EXTENSIONS, check_readable_file

LABEL_PROPERTY = "label"


@dataclass
class Scene:
    cloud: GaussianCloud  # canonical frame (+z up, +x forward, +y left)
    frame: CanonicalFrame  # file -> canonical
    source: str  # file path, or "builtin:tabletop"
    format: str  # "ply" | "splat" | "builtin" | "memory"
    labels: np.ndarray | None = None  # (N,) int32 object label per Gaussian
    label_names: dict[int, str] = field(default_factory=dict)
    name: str = ""

    def file_cloud(self) -> GaussianCloud:
        """The cloud back in the file's own coordinates (what exports write)."""
        return self.frame.to_file(self.cloud)

    def save_ply(self, path: str | Path, frame: str = "file") -> Path:
        """Write as a 3DGS PLY in the file's frame (or ``frame="canonical"``), labels kept."""
        cloud = self.file_cloud() if frame == "file" else self.cloud
        comments = [f"pvfx scene {self.name} from {self.source}"]
        if frame != "file":
            comments.append("pvfx canonical frame: +z up, +x forward, +y left")
        return save_ply(cloud, path, label_names=self.label_names, comments=comments)

    def label_mask(self, name_or_id: str | int) -> np.ndarray:
        """Boolean mask of the Gaussians carrying that label (by id or name)."""
        if self.labels is None:
            raise SceneFormatError(f"scene {self.name!r} has no per-Gaussian labels")
        if isinstance(name_or_id, str):
            ids = [k for k, v in self.label_names.items() if v == name_or_id]
            if not ids:
                known = ", ".join(sorted(self.label_names.values())) or "none"
                raise SceneFormatError(f"scene {self.name!r} has no label {name_or_id!r} (labels: {known})")
            name_or_id = ids[0]
        return self.labels == int(name_or_id)


def scene_from_cloud(
    cloud: GaussianCloud,
    up: str | None = None,
    center: str | bool = False,
    source: str = "memory",
    format: str = "memory",
    label_names: dict[int, str] | None = None,
    name: str | None = None,
    frame: CanonicalFrame | None = None,
    forward: str | None = None,
    source_path: str | Path | None = None,
) -> Scene:
    """Wrap a file-frame cloud: pick the frame (given, stated ``up`` or detected), centre, rotate.

    ``forward`` (a file axis perpendicular to up) is the way the object faces; ``source_path`` (the file
    the cloud came from) lets detection read the cameras beside it and the trainer's convention."""
    if frame is None:
        if up is not None:
            frame = CanonicalFrame.for_up(normalize_axis_name(up), forward=forward)
        else:
            found = detect_up(cloud, source_path)
            frame = replace(CanonicalFrame.for_up(found.axis, found.confidence, "detected", found.cue,
                                                  forward=forward), detection=found)
    frame = frame.centred_on(cloud.means, center)
    canonical = frame.to_canonical(cloud)
    labels = None
    if LABEL_PROPERTY in cloud.extra:
        labels = np.asarray(cloud.extra[LABEL_PROPERTY]).astype(np.int32)
    return Scene(
        cloud=canonical,
        frame=frame,
        source=source,
        format=format,
        labels=labels,
        label_names=dict(label_names or {}),
        name=name or Path(source).stem,
    )


def load_scene_file(path: str | Path, up: str | None = None, center: str | bool = False,
                    forward: str | None = None) -> Scene:
    """Load a .ply or .splat into a Scene; ``up`` is the file's up axis (detected when None)."""
    path = Path(path)
    check_readable_file(path)
    ext = path.suffix.lower()
    if ext == ".ply":
        cloud, label_names = read_ply(path)
    elif ext == ".splat":
        cloud, label_names = load_splat(path), {}
    else:
        raise SceneFormatError(
            f"{path}: unknown scene extension {ext or '(none)'!r}; supported: {', '.join(SUPPORTED_EXTENSIONS)}"
        )
    return scene_from_cloud(
        cloud, up=up, center=center, source=str(path), format=ext[1:], label_names=label_names,
        name=path.stem, forward=forward, source_path=path,
    )


def load_scene(spec: str | Path, up: str | None = None, center: str | bool = False) -> Scene:
    """A path, or a built-in scene name (``tabletop`` / ``builtin:tabletop``)."""
    from pvfx_mcp.scene.default_scene import DEFAULT_SCENE_NAMES, load_default_scene

    text = str(spec)
    name = text[len("builtin:"):] if text.startswith("builtin:") else text
    if text.startswith("builtin:") or (name in DEFAULT_SCENE_NAMES and not Path(text).exists()):
        scene = load_default_scene(name)
        if up is not None or center:
            scene = scene_from_cloud(
                scene.file_cloud(), up=up or "+z", center=center, source=scene.source,
                format=scene.format, label_names=scene.label_names, name=scene.name,
            )
        return scene
    if not Path(text).exists():
        raise SceneFormatError(
            f"{text}: no such file (built-in scenes: {', '.join(DEFAULT_SCENE_NAMES)}, "
            "also as builtin:NAME)"
        )
    return load_scene_file(text, up=up, center=center)

"""``Scene``: a cloud in the canonical frame, its frame, its source and labels."""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene.formats import ReadLimits, check_path_text, read_scene, readable_text, write_scene
from pvfx_mcp.scene.frame import CanonicalFrame, normalize_axis_name
from pvfx_mcp.scene.model import GaussianCloud
from pvfx_mcp.scene.up_detect import detect_up

LABEL_PROPERTY = "label"


@dataclass
class Scene:
    cloud: GaussianCloud  # canonical frame (+z up, +x forward, +y left)
    frame: CanonicalFrame  # file -> canonical
    source: str  # file path, or "builtin:tabletop"
    format: str  # a registry name ("ply", "spz", "sog", ...) | "builtin" | "memory"
    labels: np.ndarray | None = None  # (N,) int32 object label per Gaussian
    label_names: dict[int, str] = field(default_factory=dict)
    name: str = ""
    # What loading found and did, in words for the model: format and version, Gaussians dropped
    # or clamped as dirty data, a content that overrode the file name.
    load_notes: list[str] = field(default_factory=list)

    def file_cloud(self) -> GaussianCloud:
        """The cloud back in the file's own coordinates (what exports write)."""
        return self.frame.to_file(self.cloud)

    def save(self, path: str | Path, frame: str = "file") -> Path:
        """Write in the format the name says, in the file's frame (or ``frame="canonical"``), labels kept."""
        cloud = self.file_cloud() if frame == "file" else self.cloud
        comments = [f"pvfx scene {self.name} from {self.source}"]
        if frame != "file":
            comments.append("pvfx canonical frame: +z up, +x forward, +y left")
        return write_scene(cloud, path, label_names=self.label_names, comments=comments)

    save_ply = save  # the older name; the file name picks the format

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
    source_path: Path | None = None,
) -> Scene:
    """Wrap a file-frame cloud: pick the frame (given, stated ``up`` or detected), centre, rotate.

    ``source_path``: the file the cloud came from, for up detection's cues beside it
    (a ``cameras.json`` / ``transforms.json``), where ``detect_up`` takes it.
    """
    if frame is None:
        if up is not None:
            frame = CanonicalFrame.for_up(normalize_axis_name(up))
        else:
            found = _detect_up(cloud, source_path)
            frame = CanonicalFrame.for_up(found.axis, found.confidence, "detected", found.cue)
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


def _detect_up(cloud: GaussianCloud, source_path: Path | None):
    """detect_up with the file's path where its signature takes one (the up-detection work adds it)."""
    if source_path is not None and "source_path" in inspect.signature(detect_up).parameters:
        return detect_up(cloud, source_path=source_path)
    return detect_up(cloud)


def scene_name(path: Path) -> str:
    """'plant' for plant.ply, plant.compressed.ply and an unbundled SOG folder plant/ (or plant/meta.json)."""
    name = path.name
    if name.lower() == "meta.json" or path.is_dir():
        name = (path.parent if name.lower() == "meta.json" else path).name
    for suffix in (".compressed.ply",):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return Path(name).stem if not path.is_dir() else name


def load_scene_file(path: str | Path, up: str | None = None, center: str | bool = False,
                    limits: ReadLimits | None = None) -> Scene:
    """Load a scene file of any registered format; ``up`` is the file's up axis (detected when None).

    ``scene.load_notes`` says what was read (format, version) and what dirty data was dropped or clamped.
    """
    check_path_text(path)
    path = Path(path)
    loaded = read_scene(path, limits)
    scene = scene_from_cloud(
        loaded.cloud, up=up, center=center, source=str(path), format=loaded.format.name,
        label_names=loaded.label_names, name=scene_name(path), source_path=path,
    )
    scene.load_notes = list(loaded.notes)
    return scene


def load_scene(spec: str | Path, up: str | None = None, center: str | bool = False) -> Scene:
    """A path, or a built-in scene name (``tabletop`` / ``builtin:tabletop``)."""
    from pvfx_mcp.scene.default_scene import DEFAULT_SCENE_NAMES, load_default_scene

    text = str(spec)
    check_path_text(text)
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
            f"{text}: no such file (pvfx reads {readable_text()}; built-in scenes: "
            f"{', '.join(DEFAULT_SCENE_NAMES)}, also as builtin:NAME)"
        )
    return load_scene_file(text, up=up, center=center)

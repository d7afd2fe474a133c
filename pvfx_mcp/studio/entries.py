"""What a Studio holds per scene and per selection (animations are pydantic models)."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from pvfx_mcp.scene import Scene

LOCAL_OWNER = "local"

Progress = Callable[[float, float, str], None]


def nop_progress(done: float, total: float, message: str) -> None:
    return None


@dataclass
class ImageOut:
    """An image for a client: encoded bytes plus what it shows."""

    caption: str
    data: bytes
    mime: str
    width: int
    height: int
    sheet_map: Any = None  # view.SheetMap: each cell's camera and place, to map a pixel of this image back


class LoadedScene:
    """The scene's data, loaded on first use and shared by every copy of its entry. The registry may
    ``drop`` it to stay within its memory budget; the next use loads it again from the source."""

    def __init__(self, scene: Scene | None = None):
        self._lock = threading.Lock()
        self._scene = scene

    def get(self, load: Callable[[], Scene]) -> Scene:
        with self._lock:
            if self._scene is None:
                self._scene = load()
            return self._scene

    def drop(self) -> None:
        with self._lock:
            self._scene = None  # callers still holding the Scene keep it alive until they finish

    @property
    def nbytes(self) -> int:
        scene = self._scene
        if scene is None:
            return 0
        c = scene.cloud
        arrays = [c.means, c.quats, c.scales, c.opacities, c.sh, *c.extra.values()]
        if scene.labels is not None:
            arrays.append(scene.labels)
        return int(sum(getattr(a, "nbytes", 0) for a in arrays))


@dataclass
class SceneEntry:
    id: str
    name: str
    owner: str
    source: str  # a resolved path, or "builtin:<name>"
    up: str | None  # what the user asked for (None = detected)
    center: bool
    shared: bool = False
    forward: str | None = None  # the file axis the object faces, when stated
    unit_m: float | None = None  # metres per scene unit, when stated
    scale_note: str = ""  # how the scale was stated, in words
    # Candidate objects from the last find_objects call (id -> indices).
    candidates: dict[int, np.ndarray] = field(default_factory=dict)
    data: LoadedScene = field(default_factory=LoadedScene, repr=False, compare=False)

    def record(self) -> dict[str, Any]:
        """What persistence stores: enough to load the scene again, never its data."""
        return {"id": self.id, "name": self.name, "owner": self.owner, "source": self.source,
                "up": self.up, "center": self.center, "shared": self.shared, "forward": self.forward,
                "unit_m": self.unit_m, "scale_note": self.scale_note}


def units_for(entry: SceneEntry) -> dict[str, float | None]:
    """The scene's real scale for field code's ``ctx``: ``{"unit_m": metres per scene unit, or None}``.

    None means nobody stated the scale (lengths are in scene units only); see ``load_scene(height_m=,
    unit_m=)``. Multiply a length in scene units by ``unit_m`` to get metres."""
    return {"unit_m": entry.unit_m}


@dataclass
class SelectionEntry:
    id: str
    scene_id: str
    name: str
    owner: str
    indices: np.ndarray  # sorted int64 Gaussian ids into the scene
    recipe: str  # how it was made, in words (shown to the model)
    forward: tuple[float, float, float] | None = None  # the object's front, canonical frame (model-stated)
    created: float = field(default_factory=time.time)  # orders selections sharing a name (the latest wins)

    def mask(self, n: int) -> np.ndarray:
        m = np.zeros(n, dtype=bool)
        m[self.indices] = True
        return m

    def record(self) -> dict[str, Any]:
        return {"id": self.id, "scene_id": self.scene_id, "name": self.name, "owner": self.owner,
                "recipe": self.recipe, "forward": list(self.forward) if self.forward is not None else None,
                "created": self.created}


def vec3_or_none(value) -> tuple[float, float, float] | None:
    """A stored [x, y, z] back as a tuple; None when absent or not three numbers."""
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        return None
    return v if len(v) == 3 else None

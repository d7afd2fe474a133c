"""What a Studio holds per scene and per selection (animations are pydantic models)."""

from __future__ import annotations

import threading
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


@dataclass
class SceneEntry:
    id: str
    name: str
    owner: str
    source: str  # a resolved path, or "builtin:<name>"
    up: str | None  # what the user asked for (None = detected)
    center: bool
    shared: bool = False
    _scene: Scene | None = None
    # Candidate objects from the last find_objects call (id -> indices).
    candidates: dict[int, np.ndarray] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def record(self) -> dict[str, Any]:
        """What persistence stores: enough to load the scene again, never its data."""
        return {"id": self.id, "name": self.name, "owner": self.owner, "source": self.source,
                "up": self.up, "center": self.center, "shared": self.shared}


@dataclass
class SelectionEntry:
    id: str
    scene_id: str
    name: str
    owner: str
    indices: np.ndarray  # sorted int64 Gaussian ids into the scene
    recipe: str  # how it was made, in words (shown to the model)

    def mask(self, n: int) -> np.ndarray:
        m = np.zeros(n, dtype=bool)
        m[self.indices] = True
        return m

    def record(self) -> dict[str, Any]:
        return {"id": self.id, "scene_id": self.scene_id, "name": self.name, "owner": self.owner,
                "recipe": self.recipe}

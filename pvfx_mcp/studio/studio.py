"""The core API a session drives: scenes, selections, animations, renders, scores.

No MCP here: the server's tools, the CLI demo and the tests call these
methods. Every method validates its arguments before it changes anything, so
a call that raises (a ``PvfxError`` with an actionable message) leaves the
state as it was. Each acknowledged change is written to the workspace.

Ownership: every object has an ``owner`` (a connection's namespace). A caller
sees and uses only its own objects, or ones shared on purpose.
"""

from __future__ import annotations

import logging
from typing import Callable, TypeVar

from pvfx_mcp.animation import Animation
from pvfx_mcp.errors import NotFoundError
from pvfx_mcp.executor import FieldExecutor
from pvfx_mcp.scene import Scene
from pvfx_mcp.studio.animation_ops import AnimationOps
from pvfx_mcp.studio.entries import LOCAL_OWNER, ImageOut, SceneEntry, SelectionEntry
from pvfx_mcp.studio.export_ops import ExportOps
from pvfx_mcp.studio.layout_ops import LayoutOps
from pvfx_mcp.studio.registry import Registry
from pvfx_mcp.studio.scene_ops import SceneOps
from pvfx_mcp.studio.selection_ops import SelectionOps
from pvfx_mcp.studio.track_ops import TrackOps
from pvfx_mcp.workspace import AllowedRoots, Workspace

log = logging.getLogger(__name__)
T = TypeVar("T")


class Studio(SceneOps, SelectionOps, AnimationOps, TrackOps, ExportOps, LayoutOps):
    """Lookups over the registry; the operations live in the *Ops mixins (one module each).

    Every change goes through ``self.registry`` (``update_animation(id, fn)`` and friends): a
    read-modify-write of the current object under one lock, saved before it is published.
    """

    def __init__(self, workspace: Workspace, policy: AllowedRoots | None = None,
                 executor: FieldExecutor | None = None, field_timeout_s: float = 2.0, ray_frames=None,
                 close_ray_frames: bool = True):
        self.workspace = workspace
        # Where export_animation renders MP4/GIF frames: None in-process, else an export.ray_frames.RayFrames.
        self.ray_frames = ray_frames
        self._close_ray_frames = close_ray_frames  # False: the caller's Ray connection outlives this Studio
        self.policy = policy or AllowedRoots.configure(workspace=workspace.root)
        self.executor = executor or FieldExecutor(timeout_s=field_timeout_s)
        self.registry = Registry(workspace)
        self.registry.restore()
        from pvfx_mcp.studio.sheets import SheetBook

        self.sheets = SheetBook()  # the images callers were shown, for pick_pixel
        from pvfx_mcp.export.jobs import JobRunner

        # Job records live in the workspace: after a restart job_status still knows them.
        self.jobs = JobRunner(persist=workspace.save_job)
        self.jobs.restore(workspace.load_jobs(), list_written=self._finished_outputs)

    # Read-only views (changes go through the registry).
    @property
    def scenes(self):
        return self.registry.scenes

    @property
    def selections(self):
        return self.registry.selections

    @property
    def animations(self):
        return self.registry.animations

    def update_animation(self, animation_id: str, fn: Callable[[Animation], T], owner: str = LOCAL_OWNER) -> T:
        """Check that ``owner`` may use the animation, then ``registry.update_animation(id, fn)``."""
        self.animation(animation_id, owner)
        return self.registry.update_animation(animation_id, fn)

    # ------------------------------------------------------------------ renders
    def _save_render(self, object_id: str, image: "ImageOut") -> None:
        self.workspace.save_render(f"{object_id}.jpg", image.data)

    def shown(self, info: dict, image: "ImageOut", scene_id: str, owner: str) -> dict:
        """``info`` with the image's ``sheet_id`` (pick_pixel maps a pixel of it back to a camera)."""
        sid = self.sheets.remember(owner, scene_id, image.sheet_map)
        if sid is not None:
            info["sheet_id"] = sid
        return info

    def latest_render(self, object_id: str, owner: str = LOCAL_OWNER) -> bytes | None:
        """The latest contact sheet of a scene or animation the caller may see (None: none yet)."""
        if object_id in self.registry.animations:
            self.animation(object_id, owner)
        else:
            self.scene_entry(object_id, owner)  # raises NotFoundError for ids the caller may not see
        path = self.workspace.render_dir() / f"{object_id}.jpg"
        return path.read_bytes() if path.exists() else None

    # ------------------------------------------------------------------ lookups
    @staticmethod
    def _visible(obj_owner: str, owner: str, shared: bool = False) -> bool:
        return obj_owner == owner or shared

    def scene_entry(self, scene_id: str, owner: str = LOCAL_OWNER) -> SceneEntry:
        entry = self.registry.scenes.get(scene_id) if isinstance(scene_id, str) else None
        if entry is None or not self._visible(entry.owner, owner, entry.shared):
            known = ", ".join(e.id for e in self.registry.scene_list() if self._visible(e.owner, owner, e.shared))
            raise NotFoundError(f"unknown scene_id {scene_id!r}; loaded scenes: {known or 'none (call load_scene first)'}")
        return entry

    def scene(self, scene_id: str, owner: str = LOCAL_OWNER) -> Scene:
        entry = self.scene_entry(scene_id, owner)
        return self.registry.loaded_scene(entry, lambda: self._load(entry.source, entry.up, entry.center, entry.forward))

    def selection(self, selection_id: str, owner: str = LOCAL_OWNER) -> SelectionEntry:
        sel = self.registry.selections.get(selection_id) if isinstance(selection_id, str) else None
        if sel is None or not self._visible(sel.owner, owner, self._scene_shared(sel.scene_id)):
            known = ", ".join(s.id for s in self.registry.selection_list() if s.owner == owner)
            raise NotFoundError(f"unknown selection_id {selection_id!r}; known: {known or 'none'}")
        return sel

    def _scene_shared(self, scene_id: str) -> bool:
        e = self.registry.scenes.get(scene_id)
        return bool(e and e.shared)

    def animation(self, animation_id: str, owner: str = LOCAL_OWNER) -> Animation:
        anim = self.registry.animations.get(animation_id) if isinstance(animation_id, str) else None
        if anim is None or not self._visible(self.registry.animation_owner(animation_id) or "", owner,
                                             self._scene_shared(anim.scene_id)):
            known = ", ".join(a.id for a, o in self.registry.animation_list() if o == owner)
            raise NotFoundError(f"unknown animation_id {animation_id!r}; known: {known or 'none (call propose_phases first)'}")
        return anim

    def close(self) -> None:
        self.jobs.shutdown()
        self.executor.close()
        if self.ray_frames is not None and self._close_ray_frames:
            self.ray_frames.shutdown()


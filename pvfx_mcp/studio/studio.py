"""The core API a session drives: scenes, selections, animations, renders, scores.

No MCP here: the server's tools, the CLI demo and the tests call these
methods. Every method validates its arguments before it changes anything, so
a call that raises (a ``PvfxError`` with an actionable message) leaves the
state as it was. Each acknowledged change is written to the workspace.

Ownership: every object has an ``owner`` (a connection's namespace). A caller
sees and uses only its own objects, or ones shared on purpose.
"""

from __future__ import annotations

import json
import logging
import threading

import numpy as np

from pvfx_mcp.animation import Animation
from pvfx_mcp.errors import NotFoundError
from pvfx_mcp.executor import FieldExecutor
from pvfx_mcp.scene import Scene
from pvfx_mcp.studio.animation_ops import AnimationOps
from pvfx_mcp.studio.entries import LOCAL_OWNER, ImageOut, SceneEntry, SelectionEntry
from pvfx_mcp.studio.export_ops import ExportOps
from pvfx_mcp.studio.layout_ops import LayoutOps
from pvfx_mcp.studio.scene_ops import SceneOps
from pvfx_mcp.studio.selection_ops import SelectionOps
from pvfx_mcp.workspace import AllowedRoots, Workspace

log = logging.getLogger(__name__)


class Studio(SceneOps, SelectionOps, AnimationOps, ExportOps, LayoutOps):
    """State, persistence and lookups; the operations live in the *Ops mixins (one module each)."""

    def __init__(self, workspace: Workspace, policy: AllowedRoots | None = None,
                 executor: FieldExecutor | None = None, field_timeout_s: float = 2.0):
        self.workspace = workspace
        self.policy = policy or AllowedRoots.configure(workspace=workspace.root)
        self.executor = executor or FieldExecutor(timeout_s=field_timeout_s)
        self._lock = threading.RLock()
        self.scenes: dict[str, SceneEntry] = {}
        self.selections: dict[str, SelectionEntry] = {}
        self.animations: dict[str, Animation] = {}
        self.animation_owner: dict[str, str] = {}
        from pvfx_mcp.export.jobs import JobRunner

        self.jobs = JobRunner()
        self.job_owner: dict[str, str] = {}
        self._restore()

    # ------------------------------------------------------------------ persistence
    def _restore(self) -> None:
        """Bring back everything a previous process acknowledged (scenes load lazily)."""
        state = self.workspace.load_all()
        for scene_id, rec in state.scenes.items():
            self.scenes[scene_id] = SceneEntry(
                id=scene_id, name=rec.get("name", scene_id), owner=rec.get("owner", LOCAL_OWNER),
                source=rec["source"], up=rec.get("up"), center=bool(rec.get("center", False)),
                shared=bool(rec.get("shared", False)))
        for (scene_id, sel_id), sel in state.selections.items():
            meta = sel.meta
            self.selections[sel_id] = SelectionEntry(
                id=sel_id, scene_id=scene_id, name=meta.get("name", sel_id), owner=meta.get("owner", LOCAL_OWNER),
                indices=np.asarray(sel.indices, dtype=np.int64), recipe=meta.get("recipe", ""),
                forward=_vec3_or_none(meta.get("forward")), created=float(meta.get("created") or 0.0))
        for anim_id, text in state.animations.items():
            try:
                envelope = json.loads(text)
                anim = Animation.model_validate(envelope["animation"])
            except Exception as exc:  # a record from an incompatible version: keep going
                log.warning("skipping unreadable animation %s: %s", anim_id, exc)
                continue
            self.animations[anim.id] = anim
            self.animation_owner[anim.id] = envelope.get("owner", LOCAL_OWNER)
        if self.scenes:
            log.info("restored %d scenes, %d selections, %d animations", len(self.scenes),
                     len(self.selections), len(self.animations))

    def _save_animation(self, anim: Animation) -> None:
        # The owner travels beside the model (bundles exported later carry no owner).
        envelope = {"owner": self.animation_owner[anim.id], "animation": anim.model_dump(mode="json")}
        self.workspace.save_animation(anim.id, json.dumps(envelope))

    def _save_render(self, object_id: str, image: "ImageOut") -> None:
        self.workspace.save_render(f"{object_id}.jpg", image.data)

    def latest_render(self, object_id: str) -> bytes | None:
        path = self.workspace.render_dir() / f"{object_id}.jpg"
        return path.read_bytes() if path.exists() else None

    # ------------------------------------------------------------------ lookups
    @staticmethod
    def _visible(obj_owner: str, owner: str, shared: bool = False) -> bool:
        return obj_owner == owner or shared

    def scene_entry(self, scene_id: str, owner: str = LOCAL_OWNER) -> SceneEntry:
        entry = self.scenes.get(scene_id)
        if entry is None or not self._visible(entry.owner, owner, entry.shared):
            known = ", ".join(e.id for e in self.scenes.values() if self._visible(e.owner, owner, e.shared))
            raise NotFoundError(f"unknown scene_id {scene_id!r}; loaded scenes: {known or 'none (call load_scene first)'}")
        return entry

    def scene(self, scene_id: str, owner: str = LOCAL_OWNER) -> Scene:
        entry = self.scene_entry(scene_id, owner)
        with entry._lock:
            if entry._scene is None:
                entry._scene = self._load(entry.source, entry.up, entry.center)
        return entry._scene

    def selection(self, selection_id: str, owner: str = LOCAL_OWNER) -> SelectionEntry:
        sel = self.selections.get(selection_id)
        if sel is None or not self._visible(sel.owner, owner, self._scene_shared(sel.scene_id)):
            known = ", ".join(s.id for s in self.selections.values() if s.owner == owner)
            raise NotFoundError(f"unknown selection_id {selection_id!r}; known: {known or 'none'}")
        return sel

    def _scene_shared(self, scene_id: str) -> bool:
        e = self.scenes.get(scene_id)
        return bool(e and e.shared)

    def animation(self, animation_id: str, owner: str = LOCAL_OWNER) -> Animation:
        anim = self.animations.get(animation_id)
        if anim is None or not self._visible(self.animation_owner.get(animation_id, ""), owner,
                                             self._scene_shared(anim.scene_id)):
            known = ", ".join(a for a, o in self.animation_owner.items() if o == owner)
            raise NotFoundError(f"unknown animation_id {animation_id!r}; known: {known or 'none (call propose_phases first)'}")
        return anim
    def close(self) -> None:
        self.jobs.shutdown()
        self.executor.close()


def _vec3_or_none(value):
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        return None
    return v if len(v) == 3 else None

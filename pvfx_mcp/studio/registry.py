"""The studio's state: every scene, selection and animation with its owner, and the one way to change them.

Reads return the current object. Objects are never changed in place once
published: a change is a read-modify-write under one lock
(``update_animation(id, fn)``, ``update_scene(id, fn)``): ``fn`` gets a fresh
copy of the *current* object, the copy is written to the workspace, and only
then does it replace the old one. So

* no acknowledged change can be lost to a concurrent one (every writer starts
  from the latest state, not from what it read before it waited),
* a reader keeps a consistent snapshot while writers work,
* a change whose save fails (a full disk) leaves memory and disk as they were.

Loaded scene data is a cache (scenes are stored by reference): past
``scene_memory_bytes`` (``$PVFX_SCENE_MEMORY_MB``, default 2048) the least
recently used scenes' data is dropped and loaded again from the source on
next use, so a long-running server that loads many scenes stays bounded.

Keep ``fn`` short (model edits only): slow work (field evaluation, renders)
runs before the update, outside the lock.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import threading
from collections import OrderedDict
from types import MappingProxyType
from typing import Callable, Mapping, TypeVar

import numpy as np

from pvfx_mcp.animation import Animation
from pvfx_mcp.scene import Scene
from pvfx_mcp.errors import NotFoundError
from pvfx_mcp.studio.entries import LOCAL_OWNER, LoadedScene, SceneEntry, SelectionEntry, vec3_or_none
from pvfx_mcp.workspace import Workspace

log = logging.getLogger(__name__)

T = TypeVar("T")
ENV_SCENE_MEMORY = "PVFX_SCENE_MEMORY_MB"


def scene_memory_budget() -> int:
    try:
        return max(1, int(os.environ.get(ENV_SCENE_MEMORY, "2048"))) * 2**20
    except ValueError:
        return 2048 * 2**20


class Registry:
    def __init__(self, workspace: Workspace, scene_memory_bytes: int | None = None):
        self.workspace = workspace
        self.scene_memory_bytes = scene_memory_bytes or scene_memory_budget()
        self._loaded: OrderedDict[str, LoadedScene] = OrderedDict()  # least recently used first
        self._cache_lock = threading.Lock()
        self.lock = threading.RLock()
        self._scenes: dict[str, SceneEntry] = {}
        self._selections: dict[str, SelectionEntry] = {}
        self._animations: dict[str, Animation] = {}
        self._animation_owner: dict[str, str] = {}

    # ------------------------------------------------------------------ read-only views
    @property
    def scenes(self) -> Mapping[str, SceneEntry]:
        return MappingProxyType(self._scenes)

    @property
    def selections(self) -> Mapping[str, SelectionEntry]:
        return MappingProxyType(self._selections)

    @property
    def animations(self) -> Mapping[str, Animation]:
        return MappingProxyType(self._animations)

    def animation_owner(self, animation_id: str) -> str | None:
        return self._animation_owner.get(animation_id)

    def scene_list(self) -> list[SceneEntry]:
        with self.lock:
            return list(self._scenes.values())

    def selection_list(self) -> list[SelectionEntry]:
        with self.lock:
            return list(self._selections.values())

    def animation_list(self) -> list[tuple[Animation, str]]:
        """(animation, owner) pairs, in creation order."""
        with self.lock:
            return [(a, self._animation_owner.get(a.id, "")) for a in self._animations.values()]

    # ------------------------------------------------------------------ scenes
    def add_scene(self, entry: SceneEntry) -> SceneEntry:
        with self.lock:
            current = self._scenes.get(entry.id)
            if current is not None:  # a reload: it keeps the sharing as it is now, not as it was read
                entry.shared = current.shared  # before the lock (a share_scene in between would be lost)
            self.workspace.save_scene_record(entry.id, entry.record())
            self._scenes[entry.id] = entry
        self._used(entry.id, entry.data)
        return entry

    def drop_scene_objects(self, scene_id: str) -> tuple[int, int]:
        """Forget a scene's selections and animations (they no longer fit its file); (selections, animations)."""
        with self.lock:
            sels = [k for k, s in self._selections.items() if s.scene_id == scene_id]
            anims = [k for k, a in self._animations.items() if a.scene_id == scene_id]
            for k in sels:
                self.workspace.delete_selection(scene_id, k)
                del self._selections[k]
            for k in anims:
                self.workspace.delete_animation(k)
                del self._animations[k]
                self._animation_owner.pop(k, None)
        return len(sels), len(anims)

    def loaded_scene(self, entry: SceneEntry, load: Callable[[], Scene]) -> Scene:
        """The entry's scene data (loaded now if it is not in memory), marked as just used."""
        scene = entry.data.get(load)
        self._used(entry.id, entry.data)
        return scene

    def _used(self, scene_id: str, data: LoadedScene) -> None:
        with self._cache_lock:
            self._loaded.pop(scene_id, None)
            self._loaded[scene_id] = data
            total = sum(d.nbytes for d in self._loaded.values())
            for old_id in list(self._loaded):
                if total <= self.scene_memory_bytes or old_id == scene_id:
                    break
                old = self._loaded.pop(old_id)
                total -= old.nbytes
                old.drop()
                log.info("dropped scene %s's data from memory (over %d MiB); it reloads on next use",
                         old_id, self.scene_memory_bytes >> 20)

    def update_scene(self, scene_id: str, fn: Callable[[SceneEntry], T]) -> T:
        """``fn(copy)`` changes a copy of the current entry; the copy is saved, then published."""
        with self.lock:
            current = self._scenes.get(scene_id)
            if current is None:
                raise NotFoundError(f"unknown scene_id {scene_id!r}")
            # A shallow copy: the loaded Scene and its load lock are shared, the small fields are the copy's.
            updated = dataclasses.replace(current, candidates=dict(current.candidates))
            result = fn(updated)
            if updated.record() != current.record():
                self.workspace.save_scene_record(scene_id, updated.record())
            self._scenes[scene_id] = updated
            return result

    # ------------------------------------------------------------------ selections (immutable once made)
    def add_selection(self, sel: SelectionEntry, n_total: int) -> SelectionEntry:
        with self.lock:
            self.workspace.save_selection(sel.scene_id, sel.id, sel.indices, sel.record(), n_total=n_total)
            self._selections[sel.id] = sel
        return sel

    # ------------------------------------------------------------------ animations
    def add_animation(self, anim: Animation, owner: str) -> Animation:
        """Publish a new animation (an id not used before) owned by ``owner``."""
        with self.lock:
            if anim.id in self._animations:
                raise ValueError(f"animation {anim.id} exists already")  # a bug: ids come from new_id
            self._save_animation(anim, owner)
            self._animations[anim.id] = anim
            self._animation_owner[anim.id] = owner
        return anim

    def update_animation(self, animation_id: str, fn: Callable[[Animation], T]) -> T:
        """The one way to change an animation: ``fn(copy)`` edits a deep copy of the current version
        (raising leaves everything as it was); the copy is saved, then published. Returns what ``fn`` returns."""
        with self.lock:
            current = self._animations.get(animation_id)
            if current is None:
                raise NotFoundError(f"unknown animation_id {animation_id!r}")
            updated = current.model_copy(deep=True)
            result = fn(updated)
            self._save_animation(updated, self._animation_owner[animation_id])
            self._animations[animation_id] = updated
            return result

    def _save_animation(self, anim: Animation, owner: str) -> None:
        # The owner travels beside the model (bundles exported later carry no owner).
        envelope = {"owner": owner, "animation": anim.model_dump(mode="json")}
        self.workspace.save_animation(anim.id, json.dumps(envelope))

    # ------------------------------------------------------------------ restart
    def restore(self) -> None:
        """Bring back everything a previous process acknowledged (scenes load lazily)."""
        state = self.workspace.load_all()
        with self.lock:
            for scene_id, rec in state.scenes.items():
                try:
                    self._scenes[scene_id] = SceneEntry(
                        id=scene_id, name=str(rec.get("name", scene_id)), owner=str(rec.get("owner", LOCAL_OWNER)),
                        source=str(rec["source"]), up=rec.get("up"), center=bool(rec.get("center", False)),
                        shared=bool(rec.get("shared", False)), forward=rec.get("forward"),
                        unit_m=_positive_or_none(rec.get("unit_m")), scale_note=str(rec.get("scale_note") or ""))
                except (KeyError, TypeError, AttributeError) as exc:
                    log.warning("skipping unreadable scene record %s: %s", scene_id, exc)
            for (scene_id, sel_id), sel in state.selections.items():
                meta = sel.meta if isinstance(sel.meta, dict) else {}
                self._selections[sel_id] = SelectionEntry(
                    id=sel_id, scene_id=scene_id, name=str(meta.get("name", sel_id)),
                    owner=str(meta.get("owner", LOCAL_OWNER)), indices=np.asarray(sel.indices, dtype=np.int64),
                    recipe=str(meta.get("recipe", "")), forward=vec3_or_none(meta.get("forward")),
                    created=float(meta.get("created") or 0.0))
            for anim_id, text in state.animations.items():
                try:
                    envelope = json.loads(text)
                    anim = Animation.model_validate(envelope["animation"])
                    owner = str(envelope.get("owner", LOCAL_OWNER))
                except Exception as exc:  # a record from an incompatible version: keep going
                    log.warning("skipping unreadable animation %s: %s", anim_id, exc)
                    continue
                self._animations[anim.id] = anim
                self._animation_owner[anim.id] = owner
        if self._scenes:
            log.info("restored %d scenes, %d selections, %d animations", len(self._scenes),
                     len(self._selections), len(self._animations))


def _positive_or_none(value) -> float | None:
    """A stored scale, or None where a record has none (or an unreadable one)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if 0 < v < float("inf") else None

"""Studio operations on scenes: load (with the path policy), list, describe, share."""

from __future__ import annotations

from pathlib import Path

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene import DEFAULT_SCENE_NAMES, Scene, load_default_scene, load_scene_file
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import LOCAL_OWNER, ImageOut, SceneEntry
from pvfx_mcp.studio.facts import scene_facts


class SceneOps:
    """Mixed into Studio: uses its state (scenes, selections, animations, workspace, executor, _lock)."""

    @staticmethod
    def _is_builtin(path: str) -> str | None:
        name = path.removeprefix("builtin:")
        return name if name in DEFAULT_SCENE_NAMES or path in ("default", "builtin:default") else None

    def _load(self, source: str, up: str | None, center: bool) -> Scene:
        builtin = self._is_builtin(source)
        if builtin is not None:
            name = DEFAULT_SCENE_NAMES[0] if builtin in ("default",) else builtin
            return load_default_scene(name)
        return load_scene_file(source, up=up, center=center)

    def load_scene(self, path: str, up: str | None = None, name: str | None = None, center: bool = False,
                   owner: str = LOCAL_OWNER, overview: bool = True, size: int = 320) -> tuple[dict, list[ImageOut]]:
        if not isinstance(path, str) or not path.strip():
            raise InvalidArgument("path is empty: give a .ply or .splat path, or 'tabletop' for the built-in scene")
        builtin = self._is_builtin(path.strip())
        if builtin is not None:
            source = f"builtin:{DEFAULT_SCENE_NAMES[0] if builtin == 'default' else builtin}"
        else:
            source = str(self.policy.check_read(path.strip()))
        scene = self._load(source, up, center)
        with self._lock:
            scene_id = self.workspace.new_id("scn")
            entry = SceneEntry(id=scene_id, name=(name or scene.name or Path(source).stem)[:80], owner=owner,
                               source=source, up=up, center=center, _scene=scene)
            self.workspace.save_scene_record(scene_id, entry.record())
            self.scenes[scene_id] = entry
        info = {"scene_id": scene_id, "name": entry.name, "source": source, **scene_facts(scene)}
        images = [snapshots.scene_overview(scene, size=size)] if overview else []
        return info, images

    def list_scenes(self, owner: str = LOCAL_OWNER) -> list[dict]:
        out = []
        for e in self.scenes.values():
            if self._visible(e.owner, owner, e.shared):
                out.append({"scene_id": e.id, "name": e.name, "source": e.source,
                            "selections": [s.id for s in self.selections.values() if s.scene_id == e.id],
                            "animations": [a.id for a in self.animations.values() if a.scene_id == e.id]})
        return out

    def describe_scene(self, scene_id: str, owner: str = LOCAL_OWNER, layout: bool = False) -> dict:
        entry = self.scene_entry(scene_id, owner)
        scene = self.scene(scene_id, owner)
        extra = {"layout": self.layout_facts(scene_id, owner)} if layout else {}
        return {"scene_id": scene_id, "name": entry.name, "source": entry.source, **scene_facts(scene), **extra,
                "selections": [self._selection_summary(s, scene) for s in self.selections.values()
                               if s.scene_id == scene_id],
                "animations": [{"animation_id": a.id, "description": a.description}
                               for a in self.animations.values() if a.scene_id == scene_id]}

    def share_scene(self, scene_id: str, shared: bool, owner: str = LOCAL_OWNER) -> dict:
        entry = self.scene_entry(scene_id, owner)
        if entry.owner != owner:
            raise InvalidArgument(f"scene {scene_id} belongs to another client; only its owner can share it")
        with self._lock:
            entry.shared = bool(shared)
            self.workspace.save_scene_record(scene_id, entry.record())
        return {"scene_id": scene_id, "shared": entry.shared}


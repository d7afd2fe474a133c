"""Studio operations on scenes: load (with the path policy), list, describe, share."""

from __future__ import annotations

from pathlib import Path

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene import DEFAULT_SCENE_NAMES, Scene, load_default_scene, load_scene_file, scene_from_cloud
from pvfx_mcp.scene.frame import normalize_axis_name
from pvfx_mcp.scene.units import format_metres, unit_from
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import LOCAL_OWNER, ImageOut, SceneEntry
from pvfx_mcp.studio.facts import orientation_guidance, robust_height, scene_facts
from pvfx_mcp.studio.orientation_views import candidate_up_sheet


class SceneOps:
    """Mixed into Studio: uses its state (scenes, selections, animations, workspace, executor, _lock)."""

    @staticmethod
    def _is_builtin(path: str) -> str | None:
        name = path.removeprefix("builtin:")
        return name if name in DEFAULT_SCENE_NAMES or path in ("default", "builtin:default") else None

    def _load(self, source: str, up: str | None, center: bool, forward: str | None = None) -> Scene:
        builtin = self._is_builtin(source)
        if builtin is not None:
            name = DEFAULT_SCENE_NAMES[0] if builtin in ("default",) else builtin
            scene = load_default_scene(name)
            if (up is not None and normalize_axis_name(up) != scene.frame.up_axis) or forward is not None:
                scene = scene_from_cloud(scene.file_cloud(), up=up or scene.frame.up_axis, forward=forward,
                                         source=scene.source, format=scene.format, label_names=scene.label_names,
                                         name=scene.name)
            return scene
        return load_scene_file(source, up=up, center=center, forward=forward)

    def load_scene(self, path: str, up: str | None = None, name: str | None = None, center: bool = False,
                   owner: str = LOCAL_OWNER, overview: bool = True, size: int = 320, forward: str | None = None,
                   height_m: float | None = None, unit_m: float | None = None) -> tuple[dict, list[ImageOut]]:
        """Load a scene; ``up``/``forward`` are file axes (detected / default when omitted), ``height_m`` (the
        scene's height in metres) or ``unit_m`` (metres per scene unit) state its real size."""
        if not isinstance(path, str) or not path.strip():
            raise InvalidArgument("path is empty: give a .ply or .splat path, or 'tabletop' for the built-in scene")
        up = normalize_axis_name(up) if up is not None else None
        forward = normalize_axis_name(forward, "forward") if forward is not None else None
        unit_from(1.0, height_m, unit_m)  # argument errors before any work
        builtin = self._is_builtin(path.strip())
        if builtin is not None:
            source = f"builtin:{DEFAULT_SCENE_NAMES[0] if builtin == 'default' else builtin}"
        else:
            source = str(self.policy.check_read(path.strip()))
        scene = self._load(source, up, center, forward)
        unit, note = self._stated_scale(scene, height_m, unit_m)
        with self._lock:
            scene_id = self.workspace.new_id("scn")
            entry = SceneEntry(id=scene_id, name=(name or scene.name or Path(source).stem)[:80], owner=owner,
                               source=source, up=up, center=center, forward=forward, unit_m=unit, scale_note=note,
                               _scene=scene)
            self.workspace.save_scene_record(scene_id, entry.record())
            self.scenes[scene_id] = entry
        guidance = orientation_guidance(scene)
        warning = {"warning": guidance.pop("warning")} if "warning" in guidance else {}
        info = {"scene_id": scene_id, "name": entry.name, "source": source, **warning,
                **scene_facts(scene, unit, note), **guidance}
        images = [snapshots.scene_overview(scene, size=size)] if overview else []
        if warning and overview:
            images.append(candidate_up_sheet(scene, scene.frame.detection, size=min(size, 256)))
        return info, images

    @staticmethod
    def _stated_scale(scene: Scene, height_m: float | None, unit_m: float | None) -> tuple[float | None, str]:
        height = robust_height(scene)
        unit = unit_from(height, height_m, unit_m)
        if unit is None:
            return None, ""
        if height_m is not None:
            return unit, f"the scene is {format_metres(height_m)} tall ({height:.4g} units)"
        return unit, f"1 scene unit = {format_metres(unit)}"

    def list_scenes(self, owner: str = LOCAL_OWNER) -> list[dict]:
        out = []
        for e in self.scenes.values():
            if self._visible(e.owner, owner, e.shared):
                out.append({"scene_id": e.id, "name": e.name, "source": e.source,
                            "selections": [s.id for s in self.selections.values() if s.scene_id == e.id],
                            "animations": [a.id for a in self.animations.values() if a.scene_id == e.id]})
        return out

    def describe_scene(self, scene_id: str, owner: str = LOCAL_OWNER) -> dict:
        entry = self.scene_entry(scene_id, owner)
        scene = self.scene(scene_id, owner)
        return {"scene_id": scene_id, "name": entry.name, "source": entry.source,
                **scene_facts(scene, entry.unit_m, entry.scale_note),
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


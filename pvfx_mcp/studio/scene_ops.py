"""Studio operations on scenes: load (with the path policy), list, describe, share."""

from __future__ import annotations

from pathlib import Path

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene import DEFAULT_SCENE_NAMES, Scene, load_scene, readable_text
from pvfx_mcp.scene.frame import normalize_axis_name
from pvfx_mcp.scene.units import format_metres, unit_from
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import LOCAL_OWNER, ImageOut, LoadedScene, SceneEntry
from pvfx_mcp.studio.facts import orientation_guidance, robust_height, scene_facts
from pvfx_mcp.studio.orientation_views import candidate_up_sheet


class SceneOps:
    """Mixed into Studio: uses its registry, workspace, policy and lookups."""

    @staticmethod
    def _builtin_source(path: str) -> str | None:
        """``builtin:NAME`` for a built-in scene's name (also ``default``), else None (a file path)."""
        name = path.removeprefix("builtin:")
        if name == "default":
            name = DEFAULT_SCENE_NAMES[0]
        if name in DEFAULT_SCENE_NAMES:
            return f"builtin:{name}"
        if path.startswith("builtin:"):
            raise InvalidArgument(f"no built-in scene {name!r}; built-in scenes: {', '.join(DEFAULT_SCENE_NAMES)}")
        return None

    def _load(self, source: str, up: str | None, center: bool, forward: str | None = None) -> Scene:
        # The one entry point for files and built-in scenes (it applies up, center and forward to both).
        return load_scene(source, up=up, center=center, forward=forward)

    def open_scene(self, path: str, up: str | None = None, center: bool = False,
                   forward: str | None = None) -> tuple[str, Scene]:
        """(source, Scene) for a path below the allowed roots or a built-in name; registers nothing."""
        if not isinstance(path, str) or not path.strip():
            raise InvalidArgument(f"path is empty: give a scene file ({readable_text()}), or 'tabletop' for the built-in scene")
        source = self._builtin_source(path.strip()) or str(self.policy.check_read(path.strip()))
        return source, self._load(source, up, center, forward)

    def register_scene(self, source: str, scene: Scene, up: str | None, center: bool, name: str | None,
                       owner: str, forward: str | None = None, unit_m: float | None = None,
                       scale_note: str = "") -> SceneEntry:
        earlier = self._earlier_load(source, owner, up, center, forward)
        entry = SceneEntry(id=earlier.id if earlier else self.workspace.new_id("scn"),
                           name=(name or (earlier.name if earlier else None) or scene.name or Path(source).stem)[:80],
                           owner=owner, source=source, up=up, center=center, forward=forward, unit_m=unit_m,
                           scale_note=scale_note, shared=earlier.shared if earlier else False,
                           data=LoadedScene(scene))
        return self.registry.add_scene(entry)

    def _earlier_load(self, source: str, owner: str, up: str | None, center: bool,
                      forward: str | None = None) -> SceneEntry | None:
        """The caller's earlier entry for the same file read the same way (a reload replaces it, keeping its
        id); another up, centring or forward is another scene."""
        same = [e for e in self.registry.scene_list() if e.source == source and e.owner == owner
                and (e.up, bool(e.center), e.forward) == (up, bool(center), forward)]
        return same[-1] if same else None

    def _reload_note(self, scene_id: str, n: int) -> dict:
        """What a reload kept: the selections and animations still fit the file (else they are dropped)."""
        sels = [s for s in self.registry.selection_list() if s.scene_id == scene_id]
        anims = [a for a, _ in self.registry.animation_list() if a.scene_id == scene_id]
        if all(not len(s.indices) or int(s.indices.max()) < n for s in sels):
            return {"reloaded": f"replaces the earlier load of this file (same scene_id); its {len(sels)} "
                                f"selections and {len(anims)} animations are kept"}
        dropped = self.registry.drop_scene_objects(scene_id)
        return {"reloaded": f"replaces the earlier load of this file (same scene_id); the file changed "
                            f"({n} Gaussians now), so its {dropped[0]} selections and {dropped[1]} animations "
                            "were dropped"}

    def load_scene(self, path: str, up: str | None = None, name: str | None = None, center: bool = False,
                   owner: str = LOCAL_OWNER, overview: bool = True, size: int = 320, forward: str | None = None,
                   height_m: float | None = None, unit_m: float | None = None) -> tuple[dict, list[ImageOut]]:
        """Load a scene; ``up``/``forward`` are file axes (detected / default when omitted), ``height_m`` (the
        scene's height in metres) or ``unit_m`` (metres per scene unit) state its real size."""
        up = normalize_axis_name(up) if up is not None else None
        forward = normalize_axis_name(forward, "forward") if forward is not None else None
        unit_from(1.0, height_m, unit_m)  # argument errors before any work
        source, scene = self.open_scene(path, up, center, forward)
        unit, note = self._stated_scale(scene, height_m, unit_m)
        earlier = self._earlier_load(source, owner, up, center, forward)
        if unit is None and earlier is not None and earlier.unit_m is not None:
            # A reload that states no size keeps the size stated before (state another to change it).
            unit, note = earlier.unit_m, earlier.scale_note
        entry = self.register_scene(source, scene, up, center, name, owner, forward=forward, unit_m=unit,
                                    scale_note=note)
        reloaded = self._reload_note(entry.id, scene.cloud.n) if earlier else {}
        guidance = orientation_guidance(scene)
        warning = {"warning": guidance.pop("warning")} if "warning" in guidance else {}
        info = {"scene_id": entry.id, "name": entry.name, "source": source, **warning, **reloaded,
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
        selections, animations = self.registry.selection_list(), self.registry.animation_list()
        return [{"scene_id": e.id, "name": e.name, "source": e.source, "shared": e.shared,
                 "selections": [s.id for s in selections if s.scene_id == e.id],
                 "animations": [a.id for a, _ in animations if a.scene_id == e.id]}
                for e in self.registry.scene_list() if self._visible(e.owner, owner, e.shared)]

    def describe_scene(self, scene_id: str, owner: str = LOCAL_OWNER, layout: bool = False) -> dict:
        entry = self.scene_entry(scene_id, owner)
        scene = self.scene(scene_id, owner)
        extra = {"layout": self.layout_facts(scene_id, owner)} if layout else {}
        return {"scene_id": scene_id, "name": entry.name, "source": entry.source, "shared": entry.shared,
                **scene_facts(scene, entry.unit_m, entry.scale_note), **extra,
                "selections": [self._selection_summary(s, scene) for s in self.registry.selection_list()
                               if s.scene_id == scene_id],
                "animations": [{"animation_id": a.id, "description": a.description}
                               for a, _ in self.registry.animation_list() if a.scene_id == scene_id]}

    def share_scene(self, scene_id: str, shared: bool, owner: str = LOCAL_OWNER) -> dict:
        entry = self.scene_entry(scene_id, owner)
        if entry.owner != owner:
            raise InvalidArgument(f"scene {scene_id} belongs to another client; only its owner can share it")

        def share(e: SceneEntry) -> bool:
            e.shared = bool(shared)
            return e.shared

        return {"scene_id": scene_id, "shared": self.registry.update_scene(scene_id, share)}

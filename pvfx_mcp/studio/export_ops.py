"""Studio operations on exports: background jobs and bundles."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pvfx_mcp.errors import InvalidArgument, NotFoundError
from pvfx_mcp.export.clip import parts_of
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import LOCAL_OWNER

MAX_JOB_WAIT_S = 50.0  # below the ~60 s after which clients give up on a tool call
JOB_POLL_S = 0.1


class ExportOps:
    """Mixed into Studio: uses its registry, jobs, workspace and lookups."""

    def export(self, animation_id: str, format: str = "mp4", hypothesis: str | None = None, fps: int = 24,
               width: int = 512, height: int = 512, camera: str = "fixed", view: str = "front",
               owner: str = LOCAL_OWNER) -> dict:
        from pvfx_mcp.studio import exports

        anim = self.animation(animation_id, owner)
        hypothesis = hypothesis or self._best_or_first(anim)
        snapshots.check_view(view)
        hyp, ver = self._version_of(anim, hypothesis, None)
        envs: dict = {}
        timeline = self.timeline(anim, ver, owner, envs=envs)  # compiles every track's code: a bad one fails here
        scene = self.scene(anim.scene_id, owner)
        # each track's selection, as timeline() resolved it
        selections = {t.id: envs[t.id].source for t in anim.tracks if envs[t.id].source is not None}
        out_dir = self.workspace.export_dir() / f"{animation_id}_{hyp.name}_v{ver.number}"
        job = exports.make_job(self, anim, hyp.name, ver.number, timeline, scene, format=format, fps=fps,
                               width=width, height=height, camera=camera, view=view, out_dir=out_dir,
                               selections=selections, tracks=parts_of(envs[t.id] for t in anim.tracks))
        output = exports.output_path(out_dir, animation_id, hyp.name, ver.number, format)
        job_id = self.jobs.submit(f"export {format}", job, meta={"owner": owner, "output": str(output),
                                                                 "animation_id": animation_id, "format": format})
        return {"job_id": job_id, "format": format, "hypothesis": hyp.name, "version": ver.number,
                "output_dir": str(out_dir), "next": f"job_status(job_id='{job_id}') until state is 'done'"}

    def job_status(self, job_id: str, owner: str = LOCAL_OWNER, wait_s: float = 0.0, cancel: bool = False,
                   progress=None, should_stop=None) -> dict:
        """The job's status; ``cancel`` asks it to stop first; ``wait_s`` waits up to that long for it to
        finish, reporting ``progress(done, total, message)`` as frames complete (MCP progress notifications)."""
        import time

        from pvfx_mcp.export.jobs import FINISHED

        meta = self.jobs.meta(job_id) if isinstance(job_id, str) else None
        if meta is None or meta.get("owner") != owner:
            raise NotFoundError(f"unknown job_id {job_id!r}: give a job_id that export_animation returned")
        if not (0.0 <= float(wait_s) <= MAX_JOB_WAIT_S):
            raise InvalidArgument(f"wait_s must be from 0 to {MAX_JOB_WAIT_S:g} s, got {wait_s}")
        if cancel:
            self.jobs.cancel(job_id)
        deadline = time.monotonic() + float(wait_s)
        last = None
        while True:
            st = self.jobs.status(job_id)
            seen = (st["done"], st["total"])
            if progress is not None and seen != last and st["total"]:
                progress(st["done"], st["total"], st["message"])
                last = seen
            if st["state"] in FINISHED or time.monotonic() >= deadline or (should_stop and should_stop()):
                return st
            time.sleep(JOB_POLL_S)

    def _finished_outputs(self, record: dict) -> list[str]:
        """Complete files an interrupted export left: its output file, or the finished frames in its
        folder (temp files of unfinished writes are never listed)."""
        from pvfx_mcp.workspace.atomic import is_temp_name

        output = (record.get("meta") or {}).get("output")
        if not output:
            return []
        path = Path(str(output))
        if not path.resolve().is_relative_to(self.workspace.export_dir().resolve()):
            return []
        since = float(record.get("started") or record.get("created") or 0)  # not an earlier run's files
        files = [path] if path.is_file() else sorted(path.glob("*")) if path.is_dir() else []
        return [str(p) for p in files if p.is_file() and not is_temp_name(p.name) and p.stat().st_mtime >= since]

    def import_bundle(self, path: str, owner: str = LOCAL_OWNER) -> dict:
        from pvfx_mcp.export.bundle import load_bundle
        from pvfx_mcp.studio.animation_ops import MAX_HYPOTHESES

        if not isinstance(path, str) or not path.strip():
            raise InvalidArgument("path is empty: give the path of a .pvfx.zip bundle (export_animation format='bundle')")
        resolved = self.policy.check_read(path.strip())
        bundle = load_bundle(resolved)
        anim = bundle.animation
        if len(anim.hypotheses) > MAX_HYPOTHESES:
            raise InvalidArgument(f"{path}: the bundle has {len(anim.hypotheses)} hypotheses; at most "
                                  f"{MAX_HYPOTHESES} per animation")
        scene_ref = bundle.scene
        up, center = scene_ref.get("up"), bool(scene_ref.get("center"))
        source, scene = self.open_scene(scene_ref["source"], up, center)
        n = scene.cloud.n
        # Each track's selection: its own file (bundles with tracks), else the one selection (older bundles:
        # the first track's), else the whole scene.
        per_track = dict(bundle.track_selections)
        first = next((t for t in anim.tracks if t.kind == "selection"), None)
        if first is not None and first.id not in per_track:
            per_track[first.id] = bundle.selection if bundle.selection is not None else np.arange(n, dtype=np.int64)
        for t in anim.tracks:
            if t.selection_id is not None and t.id not in per_track:
                raise InvalidArgument(f"{path}: the bundle has no selection for track {t.id!r}; export it again")
        masks = {}
        for tid, idx in per_track.items():
            if len(idx) and (idx.min() < 0 or idx.max() >= n):
                raise InvalidArgument(f"{path}: track {tid!r}'s selection does not fit scene {scene_ref['source']} "
                                      f"({n} Gaussians; indices {int(idx.min())}..{int(idx.max())})")
            masks[tid] = np.zeros(n, dtype=bool)
            masks[tid][idx] = True
        driven = [masks[t.id] for t in anim.tracks if t.kind == "selection" and t.id in masks]
        if driven and int(np.sum(driven, axis=0).max()) > 1:
            raise InvalidArgument(f"{path}: two of the bundle's selection tracks drive the same Gaussians")
        # Everything is checked: only now does anything become state.
        earlier = self._earlier_load(source, owner, up, center)
        scene_id = self.register_scene(source, scene, up, center, scene_ref.get("name"), owner).id
        if earlier is not None:
            self._reload_note(scene_id, n)  # the earlier load's selections that no longer fit are dropped
        anim = anim.model_copy(deep=True)
        anim.id = self.workspace.new_id("anim")
        anim.scene_id = scene_id
        for i, t in enumerate(anim.tracks):
            if t.id in masks and t.selection_id is not None:
                sel = self.add_selection(scene_id, masks[t.id], "imported from bundle",
                                         name=None if len(anim.tracks) == 1 else t.id, owner=owner)
                anim.tracks[i] = t.model_copy(update={"selection_id": sel.id,
                                                      "selection_count": int(masks[t.id].sum())})
        self.registry.add_animation(anim, owner)
        return self.describe_animation(anim.id, owner)

"""Studio operations on an animation's tracks: adding/editing one (overlap refused), and the Timeline
every render and export composes its frames from."""

from __future__ import annotations

import numpy as np

from pvfx_mcp.animation import Animation
from pvfx_mcp.animation.model import TRACK_KINDS, Track, Version, evaluation_order
from pvfx_mcp.animation.timeline import Timeline, TrackEnv, build_source, cross_track_ctx, kind_available
from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.studio.entries import LOCAL_OWNER


def check_kind(kind: str) -> None:
    if kind not in TRACK_KINDS:
        raise InvalidArgument(f"track kind {kind!r}: use selection, emitter or generated")
    if not kind_available(kind):
        raise InvalidArgument(f"{kind} tracks are not available in this pvfx yet; use a selection track")


def new_track(**fields) -> Track:
    """A ``Track`` from its fields; what pydantic refuses is an InvalidArgument."""
    try:
        return Track(**fields)
    except ValueError as e:  # pydantic's ValidationError is a ValueError
        raise InvalidArgument(f"invalid track: {e}") from None


class TrackOps:
    """Mixed into Studio: uses its registry (changes through ``update_animation``), executor and lookups."""

    def track_index(self, anim: Animation, track: Track, owner: str = LOCAL_OWNER) -> np.ndarray | None:
        """int64 scene indices of a track's selection (None for a track without one)."""
        if track.selection_id is None:
            return None
        return np.flatnonzero(self.resolve_selection(anim.scene_id, track.selection_id, owner)).astype(np.int64)

    def driven_indices(self, anim: Animation, owner: str = LOCAL_OWNER) -> dict[str, np.ndarray]:
        """The Gaussians each selection track drives."""
        return {t.id: self.track_index(anim, t, owner) for t in anim.tracks if t.kind == "selection"}

    def check_track_overlap(self, anim: Animation, track: Track, index: np.ndarray, owner: str) -> None:
        """Refuse a selection track that would drive Gaussians another selection track drives."""
        if track.kind != "selection":
            return
        for other_id, other in self.driven_indices(anim, owner).items():
            if other_id == track.id:
                continue
            shared = int(np.intersect1d(index, other, assume_unique=True).size)
            if shared:
                raise InvalidArgument(
                    f"track {track.id!r}'s selection shares {shared} of its {index.size} Gaussians with track "
                    f"{other_id!r}; no Gaussian may be driven twice. Subtract one from the other first "
                    f"(select_gaussians op='subtract', base=<this selection>, then the other's id) and give the "
                    f"result")

    def put_track(self, animation_id: str, track_id: str, selection_id: str | None = None,
                  kind: str = "selection", start: float | None = None, after: str | None = None,
                  duration: float | None = None, params: dict | None = None, reads: list[str] | None = None,
                  owner: str = LOCAL_OWNER) -> Track:
        """Add a track, or edit one (selection, timing); refused (nothing changed) on an overlap, unknown
        selection, bad timing."""
        anim = self.animation(animation_id, owner)
        existing = next((t for t in anim.tracks if t.id == track_id), None)
        check_kind(kind)
        if existing is not None and existing.kind != kind:
            raise InvalidArgument(f"track {track_id!r} is a {existing.kind} track; give a new id for a {kind} track")
        sel_id = selection_id if selection_id is not None else (existing.selection_id if existing else None)
        count, index = 0, None
        if sel_id is not None:
            sel = self.selection_ref(sel_id, owner, scene_id=anim.scene_id)
            if sel.scene_id != anim.scene_id:
                raise InvalidArgument(f"selection {sel.id} belongs to scene {sel.scene_id}, not the animation's "
                                      f"scene {anim.scene_id}")
            sel_id, index = sel.id, np.asarray(sel.indices, np.int64)
            count = int(index.size)
            if kind == "selection" and count == 0:
                raise InvalidArgument(f"selection {sel.id} is empty: a selection track needs Gaussians to move")
        fields = dict(id=track_id, kind=kind, selection_id=sel_id, selection_count=count,
                      start=existing.start if existing and start is None else (start or 0.0),
                      after=after if after is not None else (existing.after if existing else None),
                      duration=duration if duration is not None else (existing.duration if existing else None),
                      reads=list(reads) if reads is not None else (list(existing.reads) if existing else []),
                      params=params if params is not None else (existing.params if existing else {}))
        if fields["after"] == "":
            fields["after"] = None
        track = new_track(**fields)
        if index is not None:
            self.check_track_overlap(anim, track, index, owner)

        def store(current: Animation) -> Track:
            if index is not None:  # another call may have added an overlapping track meanwhile
                self.check_track_overlap(current, track, index, owner)
            return current.add_track(track)

        return self.update_animation(animation_id, store, owner)

    def track_info(self, anim: Animation, track_id: str) -> dict:
        """A track as results show it: kind, selection, timing on the shared clock."""
        t = anim.track(track_id)
        start, end = anim.windows()[t.id]
        out = {"track": t.id, "kind": t.kind, "selection_id": t.selection_id, "count": t.selection_count,
               "window": [round(start, 3), round(end, 3)]}
        if t.after:
            out["after"] = t.after
        if t.reads:
            out["reads"] = list(t.reads)
        return out

    def track_sources(self, anim: Animation, version: Version | None, owner: str = LOCAL_OWNER,
                      faithful: bool = True, only: str | None = None, rests: dict | None = None,
                      envs: dict | None = None) -> dict:
        """``{track_id: TrackSource}`` of ``version`` (None: at rest), built so that each track's ctx
        holds the tracks it reads (``ctx.track_*``: evaluated first); ``only``: that track and what it reads."""
        scene = self.scene(anim.scene_id, owner)
        windows = anim.windows()
        order = evaluation_order(anim.tracks)
        if only is not None:
            need, todo = set(), [anim.track(only).id]
            while todo:
                tid = todo.pop()
                if tid not in need:
                    need.add(tid)
                    todo += anim.track(tid).reads
            order = [t for t in order if t.id in need]
        units = self.field_ctx_extra(anim.scene_id, owner)
        built: dict = {}
        for t in order:
            ctx = dict(units)
            code = anim.code_of(version, t.id) if version is not None else ""
            if t.reads and code.strip():  # the paths it reads cost field time: only for code that runs
                ctx.update(cross_track_ctx([built[r] for r in t.reads], anim.duration, windows[t.id][0]))
            ctx.update(self.support_ctx_extra(anim.scene_id, code, owner))  # code that lands on supports
            source = self.track_index(anim, t, owner)
            if t.kind == "selection" and source is not None and not len(source):
                raise InvalidArgument(f"track {t.id!r}'s selection {t.selection_id} is empty: nothing to animate. "
                                      "Select the object again (select_gaussians) and give the track that "
                                      "selection (propose_phases(animation_id=..., track=..., selection_id=...))")
            env = TrackEnv(track=t, code=code, cloud=scene.cloud, source=source,
                           executor=self.executor, window=windows[t.id], seed=anim.seed, faithful=faithful,
                           ctx_extra=ctx, extras={"studio": self, "owner": owner, "scene_id": anim.scene_id,
                                                  "rests": rests if rests is not None else {},
                                                  # the built sources of the tracks it reads (generated tracks)
                                                  "read_sources": {r: built[r] for r in t.reads}})
            built[t.id] = build_source(env)
            if envs is not None:  # what each track was built from (an export on Ray rebuilds them from it)
                envs[t.id] = env
        return built

    def timeline(self, anim: Animation, version: Version | None, owner: str = LOCAL_OWNER,
                 faithful: bool = True, rests: dict | None = None, envs: dict | None = None) -> Timeline:
        """The tracks of ``version`` (None: every track at rest) as frame sources over the scene.
        ``rests``: a dict the caller keeps to share each track's rest pose between versions; ``envs``: a
        dict filled with each track's ``TrackEnv``."""
        built = self.track_sources(anim, version, owner, faithful, rests=rests, envs=envs)
        return Timeline(self.scene(anim.scene_id, owner).cloud, [built[t.id] for t in anim.tracks])

    def track_ctx_extra(self, anim: Animation, version: Version, track_id: str, owner: str = LOCAL_OWNER) -> dict:
        """The ctx extra fields one track's field code sees in ``version`` (scale, the tracks it reads)."""
        if not anim.track(track_id).reads:
            return self.field_ctx_extra(anim.scene_id, owner)
        return dict(self.track_sources(anim, version, owner, only=track_id)[track_id].ctx_extra)

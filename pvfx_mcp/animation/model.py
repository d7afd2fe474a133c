"""The animation record: plans (timed phases), constraints, hypotheses, versions, scores.

Everything here is a pydantic v2 model that round-trips through JSON
(``Animation.model_dump_json()`` / ``Animation.model_validate_json()``); the
workspace persists it. The methods only mutate the in-memory record (no IO), so
the Studio decides when to save.

Numbering: version numbers are 1-based and per hypothesis; plan revisions are
1-based (revision r is ``plans[r - 1]``) and 0 means "no plan yet".
"""

from __future__ import annotations

import ast
import difflib
import re
from datetime import datetime, timezone
from typing import Annotated, Literal, Union, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from pvfx_mcp.errors import InvalidArgument, NotFoundError

MAX_DURATION_S = 60.0
FIELD_NAMES = ("centers", "colors", "opacities")
HYPOTHESIS_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,31}$")
# Two phases may touch (end == next start) up to this rounding slack.
_TIME_EPS = 1e-6


def _now() -> datetime:
    return datetime.now(timezone.utc)


def _fmt_s(x: float) -> str:
    return f"{x:g}"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=False)


# --------------------------------------------------------------------------- plan


class Phase(_Model):
    """One timed step of the design, with the intended behaviour per attribute."""

    start: float = Field(description="seconds since the clip started")
    end: float = Field(description="seconds; must be > start")
    title: str = Field(min_length=1, max_length=200)
    centers: str = Field("unchanged", max_length=2000)
    colors: str = Field("unchanged", max_length=2000)
    opacities: str = Field("unchanged", max_length=2000)

    def contains(self, t: float) -> bool:
        return self.start - _TIME_EPS <= t <= self.end + _TIME_EPS

    def label(self) -> str:
        return f"{_fmt_s(self.start)}-{_fmt_s(self.end)} s {self.title}"


class _ConstraintBase(_Model):
    # Optional time window; None = the whole clip (or the clip's end for end-only checks).
    start: float | None = Field(None, description="window start in seconds (default: 0)")
    end: float | None = Field(None, description="window end in seconds (default: the duration)")

    def window(self, duration: float) -> tuple[float, float]:
        return (0.0 if self.start is None else self.start, duration if self.end is None else self.end)

    def _window_text(self) -> str:
        if self.start is None and self.end is None:
            return ""
        a = "0" if self.start is None else _fmt_s(self.start)
        b = "end" if self.end is None else _fmt_s(self.end)
        return f" (during {a}-{b} s)"


class FloorConstraint(_ConstraintBase):
    """No centre goes below the support under it (the table top, the floor: the scene's supports, where it
    has them), else below the selection's lowest rest z; ``height``: one fixed floor z instead."""

    kind: Literal["floor"] = "floor"
    height: float | None = Field(None, description="one floor z for every point; default: the support under each "
                                                   "point (the selection's lowest rest z without supports)")
    tolerance: float | None = Field(None, ge=0, description="scene units; default 1% of the selection's largest extent")
    max_share: float = Field(0.0, ge=0, le=1, description="share of Gaussians allowed below")

    def describe(self) -> str:
        where = "the support under them (or the lowest original z)" if self.height is None else f"z = {self.height:g}"
        return f"centres never go below {where}{self._window_text()}"


class StayWithinConstraint(_ConstraintBase):
    """Centres stay inside a box (or its xy footprint), e.g. the table top or the rest bounding box."""

    kind: Literal["stay_within"] = "stay_within"
    box: Literal["rest_bbox"] | tuple[tuple[float, float, float], tuple[float, float, float]] = Field(
        "rest_bbox", description='"rest_bbox" or [[xmin, ymin, zmin], [xmax, ymax, zmax]]'
    )
    axes: Literal["xy", "xyz"] = "xy"
    margin: float = Field(0.0, ge=0, description="scene units added on every side")
    max_share: float = Field(0.0, ge=0, le=1, description="share of Gaussians allowed outside")

    @field_validator("box")
    @classmethod
    def _box_ordered(cls, v):
        if isinstance(v, tuple):
            lo, hi = v
            bad = [ax for ax, a, b in zip("xyz", lo, hi) if a > b]
            if bad:
                raise ValueError(f"box min must be <= max on every axis; swap the {'/'.join(bad)} bounds")
        return v

    def describe(self) -> str:
        box = "the rest bounding box" if self.box == "rest_bbox" else f"the box {list(map(list, self.box))}"
        foot = " (xy footprint)" if self.axes == "xy" else ""
        m = f" + {self.margin:g} margin" if self.margin else ""
        return f"centres stay within {box}{foot}{m}{self._window_text()}"


class ReturnToRestConstraint(_ConstraintBase):
    """At the end (or at ``end``) the attributes are back to their rest values."""

    kind: Literal["return_to_rest"] = "return_to_rest"
    attributes: list[Literal["centers", "colors", "opacities"]] = Field(default_factory=lambda: list(FIELD_NAMES))
    tolerance: float | None = Field(
        None, ge=0, description="mean deviation allowed: centres 1% of the extent, colours/opacities 0.03 by default"
    )

    @field_validator("attributes")
    @classmethod
    def _non_empty(cls, v):
        if not v:
            raise ValueError("name at least one of centers, colors, opacities")
        return list(dict.fromkeys(v))

    def describe(self) -> str:
        at = "the end" if self.end is None else f"t = {self.end:g} s"
        return f"{', '.join(self.attributes)} return to their original values at {at}"


class StationaryConstraint(_ConstraintBase):
    """Centres do not move (e.g. "shift through the colours of the rainbow")."""

    kind: Literal["stationary"] = "stationary"
    tolerance: float | None = Field(None, ge=0, description="max displacement; default 0.5% of the largest extent")

    def describe(self) -> str:
        return f"the object stays in place (centres do not move){self._window_text()}"


class MaxSpeedConstraint(_ConstraintBase):
    """The selection's centroid moves no faster than ``speed`` scene units per second."""

    kind: Literal["max_speed"] = "max_speed"
    speed: float = Field(gt=0, description="scene units per second")

    def describe(self) -> str:
        return f"the centroid moves at most {self.speed:g} units/s{self._window_text()}"


class VisibleAtEndConstraint(_ConstraintBase):
    """At the end, at least ``min_share`` of the Gaussians are visible (opacity >= 0.05)."""

    kind: Literal["visible_at_end"] = "visible_at_end"
    min_share: float = Field(0.9, ge=0, le=1)

    def describe(self) -> str:
        return f"at least {self.min_share:.0%} of the object is visible at the end"


class HiddenAtEndConstraint(_ConstraintBase):
    """At the end, at most ``max_share`` of the Gaussians are visible (fade out, dissolve)."""

    kind: Literal["hidden_at_end"] = "hidden_at_end"
    max_share: float = Field(0.05, ge=0, le=1)

    def describe(self) -> str:
        return f"at most {self.max_share:.0%} of the object is still visible at the end"


# ---- placement: where the object ends and what it touches (checked against the scene's layout)

SceneName = Annotated[str, Field(min_length=1, max_length=80)]


class EndsAtConstraint(_ConstraintBase):
    """At the end (or at ``end``) the selection's centroid (or bottom centre) is at ``position``."""

    kind: Literal["ends_at"] = "ends_at"
    position: tuple[float, float, float] = Field(description="[x, y, z], canonical frame, scene units "
                                                             "(place_object returns it)")
    point: Literal["centroid", "bottom_center"] = Field(
        "centroid", description="centroid: the mean of its Gaussians; bottom_center: its box's centre at its lowest z")
    tolerance: float | None = Field(None, ge=0, description="distance allowed; default 2% of the selection's largest extent")

    def describe(self) -> str:
        at = "the end" if self.end is None else f"t = {self.end:g} s"
        where = ", ".join(f"{v:g}" for v in self.position)
        return f"its {self.point.replace('_', ' ')} is at ({where}) at {at}"


class StaysOnConstraint(_ConstraintBase):
    """The selection rests on ``support`` (a named support or object) throughout the window: its
    lowest point neither floats above nor sinks into it, and it does not hang off its edge."""

    kind: Literal["stays_on"] = "stays_on"
    support: SceneName = Field(description="what it rests on: a name ('table'), a selection id, or 'support N'")
    tolerance: float | None = Field(None, ge=0, description="height allowed above or into the surface; default "
                                                            "1.5 layout cells (about 1% of the scene's width)")
    max_share: float = Field(0.0, ge=0, le=1, description="share of Gaussians allowed beyond its edge")

    def describe(self) -> str:
        return f"rests on {self.support}{self._window_text()}"


class NoOverlapConstraint(_ConstraintBase):
    """No Gaussian of the selection goes inside another object or support during the window."""

    kind: Literal["no_overlap"] = "no_overlap"
    others: list[SceneName] | None = Field(None, max_length=32, description="names to check against; "
                                                                           "default: everything else in the scene")
    ignore: list[SceneName] = Field(default_factory=list, max_length=32,
                                    description="names left out (a container it is put into)")
    max_share: float = Field(0.005, ge=0, le=1, description="share of Gaussians allowed inside others (default "
                                                            "0.5%: a capture's base pokes a little into its support)")

    def describe(self) -> str:
        what = ", ".join(self.others) if self.others else "anything else"
        but = f" (except {', '.join(self.ignore)})" if self.ignore else ""
        return f"never goes inside {what}{but}{self._window_text()}"


Constraint = Annotated[
    Union[
        FloorConstraint,
        StayWithinConstraint,
        ReturnToRestConstraint,
        StationaryConstraint,
        MaxSpeedConstraint,
        VisibleAtEndConstraint,
        HiddenAtEndConstraint,
        EndsAtConstraint,
        StaysOnConstraint,
        NoOverlapConstraint,
    ],
    Field(discriminator="kind"),
]
CONSTRAINT_KINDS = (
    "floor",
    "stay_within",
    "return_to_rest",
    "stationary",
    "max_speed",
    "visible_at_end",
    "hidden_at_end",
    "ends_at",
    "stays_on",
    "no_overlap",
)
# Kinds checked against the scene (names of supports and objects), not the selection alone.
SCENE_CONSTRAINT_KINDS = ("stays_on", "no_overlap")


class Plan(_Model):
    """The design stage's output: timed phases with per-attribute behaviour, plus checkable constraints."""

    description: str = Field(min_length=1, max_length=4000)
    duration: float
    phases: list[Phase] = Field(min_length=1, max_length=32)
    constraints: list[Constraint] = Field(default_factory=list, max_length=16)
    notes: str = Field("", max_length=4000)

    @model_validator(mode="after")
    def _check_timing(self) -> "Plan":
        problems = plan_timing_problems(self.duration, self.phases)
        for i, c in enumerate(self.constraints, 1):
            a, b = c.window(self.duration)
            if not (0 - _TIME_EPS <= a <= b <= self.duration + _TIME_EPS):
                problems.append(
                    f"constraint {i} ({c.kind}) window {_fmt_s(a)}-{_fmt_s(b)} s must satisfy 0 <= start <= end <= duration ({_fmt_s(self.duration)} s)"
                )
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def phase_at(self, t: float) -> int | None:
        """0-based index of the phase containing t (the later one on a shared boundary), or None in a gap."""
        found = None
        for i, p in enumerate(self.phases):
            if p.contains(t):
                found = i
        return found


def plan_timing_problems(duration: float, phases: list[Phase]) -> list[str]:
    """Every timing problem of a plan, each phrased as what to fix (phases numbered from 1)."""
    problems: list[str] = []
    if not (duration > 0):
        problems.append(f"duration must be > 0 s (got {_fmt_s(duration)})")
    elif duration > MAX_DURATION_S:
        problems.append(f"duration {_fmt_s(duration)} s is over the {MAX_DURATION_S:g} s limit; shorten it")
    for i, p in enumerate(phases, 1):
        span = f"phase {i} ({_fmt_s(p.start)}-{_fmt_s(p.end)} s)"
        if p.end <= p.start:
            problems.append(f"{span} ends before it starts; make end > start")
        if p.start < -_TIME_EPS:
            problems.append(f"{span} starts before 0 s")
        if duration > 0 and p.end > duration + _TIME_EPS:
            problems.append(f"{span} ends after the duration ({_fmt_s(duration)} s); end it by {_fmt_s(duration)} s or lengthen the duration")
    for i in range(1, len(phases)):
        a, b = phases[i - 1], phases[i]
        if b.start < a.start - _TIME_EPS:
            problems.append(f"phase {i + 1} starts at {_fmt_s(b.start)} s, before phase {i} ({_fmt_s(a.start)} s); list phases in time order")
        elif b.start < a.end - _TIME_EPS:
            problems.append(
                f"phase {i + 1} ({_fmt_s(b.start)}-{_fmt_s(b.end)} s) overlaps phase {i} ({_fmt_s(a.start)}-{_fmt_s(a.end)} s); start it at {_fmt_s(a.end)} s or later"
            )
    return problems


# ------------------------------------------------------------------- versions


Origin = Literal["initial", "auto_refine", "feedback", "revert"]


class Version(_Model):
    """One snapshot of every track's field code. ``code`` is the first track's (as before tracks:
    single-track animations use nothing else); ``track_code`` holds each further track's by track id.
    An empty code means that track's Gaussians stay at rest in this version."""

    number: int = Field(ge=1)
    parent: int | None = None
    code: str
    track_code: dict[str, str] = Field(default_factory=dict)
    track_functions: dict[str, list[str]] = Field(default_factory=dict)
    plan_revision: int = Field(0, ge=0, description="1-based plan revision the code was written for; 0 = no plan")
    origin: Origin
    feedback: str | None = None
    created_at: datetime = Field(default_factory=_now)
    diagnostics: dict | None = None
    functions: list[str] = Field(default_factory=list)


class Score(_Model):
    score: int = Field(ge=0, le=100)
    critique: str = Field("", max_length=8000)
    by: Literal["model", "user"] = "model"
    version: int = Field(ge=1)
    created_at: datetime = Field(default_factory=_now)


class Hypothesis(_Model):
    name: str
    versions: list[Version] = Field(default_factory=list)
    scores: list[Score] = Field(default_factory=list)
    current: int = Field(0, ge=0, description="current version number; 0 = none yet")

    @field_validator("name")
    @classmethod
    def _name_ok(cls, v: str) -> str:
        if not HYPOTHESIS_NAME.match(v):
            raise ValueError(
                f"hypothesis name {v!r} must be 1-32 characters of letters, digits, '_' or '-', starting with a letter or digit"
            )
        return v

    def version(self, number: int) -> Version:
        for v in self.versions:
            if v.number == number:
                return v
        have = ", ".join(str(v.number) for v in self.versions) or "none"
        raise NotFoundError(f"hypothesis {self.name!r} has no version {number} (versions: {have})")

    def current_version(self) -> Version | None:
        return self.version(self.current) if self.current else None

    def latest_score(self, version: int | None = None) -> Score | None:
        """The most recent score of ``version`` (default: the current version)."""
        number = self.current if version is None else version
        for s in reversed(self.scores):
            if s.version == number:
                return s
        return None


def defined_functions(code: str) -> list[str]:
    """Which of centers/colors/opacities a source defines at top level (empty if it does not parse)."""
    try:
        tree = ast.parse(code)
    except (SyntaxError, ValueError):
        return []
    names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    return [f for f in FIELD_NAMES if f in names]


TrackKind = Literal["selection", "emitter", "generated"]
TRACK_KINDS: tuple[str, ...] = get_args(TrackKind)
MAX_TRACKS = 8
FIRST_TRACK = "main"  # the id of the one track an animation made before tracks (or without a name) has


class Track(_Model):
    """One part of the timeline. ``selection``: existing Gaussians moved by field code (they are driven:
    no other track may drive them). ``emitter``: new Gaussians from field code (its selection, if any, is
    the source the code reads, not driven). ``generated``: new Gaussians the server makes (``params`` say
    how). Timing on the shared clock: the track runs from ``start`` seconds (after track ``after`` ends,
    when given) for ``duration`` seconds (default: until the clip ends); before it holds its t = 0 state,
    after it its last one. Its field code sees t from 0 and ``ctx.duration`` = its own length."""

    id: str
    kind: TrackKind = "selection"
    selection_id: str | None = None
    selection_count: int = Field(0, ge=0)
    start: float = Field(0.0, ge=0, le=MAX_DURATION_S, description="seconds (after `after` ends, when given)")
    after: str | None = Field(None, description="another track's id: this one starts when it ends")
    duration: float | None = Field(None, gt=0, le=MAX_DURATION_S, description="seconds; default: to the end")
    reads: list[str] = Field(default_factory=list, max_length=4,
                             description="other selection tracks its field code reads (ctx.track_*), in order")
    params: dict = Field(default_factory=dict, description="kind-specific settings (JSON)")

    @field_validator("id")
    @classmethod
    def _id_ok(cls, v: str) -> str:
        if not HYPOTHESIS_NAME.match(v):
            raise ValueError(f"track id {v!r} must be 1-32 characters of letters, digits, '_' or '-', "
                             "starting with a letter or digit (e.g. 'ball', 'mug')")
        return v

    @model_validator(mode="after")
    def _kind_ok(self) -> "Track":
        if self.kind == "selection" and not self.selection_id:
            raise ValueError(f"track {self.id!r} is a selection track: give its selection_id")
        if self.after == self.id:
            raise ValueError(f"track {self.id!r} cannot start after itself")
        if self.id in self.reads or len(set(self.reads)) != len(self.reads):
            raise ValueError(f"track {self.id!r}: `reads` names other tracks, each once")
        return self


def evaluation_order(tracks: list[Track]) -> list[Track]:
    """Tracks so that every track comes after the tracks it reads; raises InvalidArgument on an unknown
    track or a cycle of reads."""
    by_id = {t.id: t for t in tracks}
    done: dict[str, Track] = {}

    def visit(t: Track, chain: tuple[str, ...]) -> None:
        if t.id in done:
            return
        if t.id in chain:
            raise InvalidArgument(f"tracks {' -> '.join(chain + (t.id,))} read each other in a cycle; "
                                  "a track can only read tracks that do not read it")
        for r in t.reads:
            if r not in by_id:
                raise InvalidArgument(f"track {t.id!r} reads {r!r}, which is not a track of this animation "
                                      f"(tracks: {', '.join(by_id)})")
            visit(by_id[r], chain + (t.id,))
        done[t.id] = t

    for t in tracks:
        visit(t, ())
    return list(done.values())


def track_windows(tracks: list[Track], duration: float) -> dict[str, tuple[float, float]]:
    """Each track's (start, end) seconds on the shared clock, resolving ``after`` chains; raises
    InvalidArgument for an unknown track, a cycle, or a track that would start after the clip ends."""
    by_id = {t.id: t for t in tracks}
    out: dict[str, tuple[float, float]] = {}

    def resolve(t: Track, chain: tuple[str, ...]) -> tuple[float, float]:
        if t.id in out:
            return out[t.id]
        if t.id in chain:
            raise InvalidArgument(f"tracks {' -> '.join(chain + (t.id,))} start after each other in a cycle; "
                                  "remove one `after`")
        base = 0.0
        if t.after is not None:
            if t.after not in by_id:
                raise InvalidArgument(f"track {t.id!r} starts after {t.after!r}, which is not a track of this "
                                      f"animation (tracks: {', '.join(by_id)})")
            base = resolve(by_id[t.after], chain + (t.id,))[1]
        start = base + t.start
        if start >= duration - _TIME_EPS:
            raise InvalidArgument(f"track {t.id!r} would start at {_fmt_s(start)} s, at or after the clip's end "
                                  f"({_fmt_s(duration)} s): give the track it follows a duration, lower its "
                                  "start, or lengthen the clip")
        end = duration if t.duration is None else min(duration, start + t.duration)
        out[t.id] = (start, end)
        return out[t.id]

    for t in tracks:
        resolve(t, ())
    return out


class Animation(_Model):
    id: str
    scene_id: str
    tracks: list[Track] = Field(min_length=1, max_length=MAX_TRACKS)
    description: str
    duration: float
    seed: int = 0
    plans: list[Plan] = Field(default_factory=list)
    hypotheses: dict[str, Hypothesis] = Field(default_factory=dict)
    created_at: datetime = Field(default_factory=_now)

    @field_validator("duration")
    @classmethod
    def _duration_ok(cls, v: float) -> float:
        if not (0 < v <= MAX_DURATION_S):
            raise ValueError(f"duration must be in (0, {MAX_DURATION_S:g}] s (got {v:g})")
        return v

    @model_validator(mode="before")
    @classmethod
    def _one_track_before_tracks(cls, data):
        """Records written before tracks (and callers that still pass them) name one selection:
        it becomes the one track, ``main``."""
        if isinstance(data, dict) and "tracks" not in data and "selection_id" in data:
            data = dict(data)
            data["tracks"] = [{"id": FIRST_TRACK, "kind": "selection", "selection_id": data.pop("selection_id"),
                               "selection_count": data.pop("selection_count", 0)}]
        return data

    @model_validator(mode="after")
    def _tracks_ok(self) -> "Animation":
        ids = [t.id for t in self.tracks]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"track ids must be unique (repeated: {', '.join(dup)})")
        for t in self.tracks:
            if t.after is not None and t.after not in ids:
                raise ValueError(f"track {t.id!r} starts after {t.after!r}, which is not a track "
                                 f"(tracks: {', '.join(ids)})")
            missing = [r for r in t.reads if r not in ids]
            if missing:
                raise ValueError(f"track {t.id!r} reads {', '.join(missing)}, not tracks (tracks: {', '.join(ids)})")
        return self

    # ---- tracks
    @property
    def selection_id(self) -> str | None:
        """The first selection track's selection (what single-object animations animate)."""
        return next((t.selection_id for t in self.tracks if t.kind == "selection"), None)

    @property
    def selection_count(self) -> int:
        return next((t.selection_count for t in self.tracks if t.kind == "selection"), 0)

    def track(self, track_id: str | None) -> Track:
        """A track by id; None = the first."""
        if track_id is None:
            return self.tracks[0]
        for t in self.tracks:
            if t.id == track_id:
                return t
        raise NotFoundError(f"animation {self.id!r} has no track {track_id!r} (tracks: "
                            f"{', '.join(t.id for t in self.tracks)})")

    def windows(self) -> dict[str, tuple[float, float]]:
        """Each track's (start, end) on the shared clock."""
        return track_windows(self.tracks, self.duration)

    def add_track(self, track: Track) -> Track:
        """Append a track (or replace the one with the same id, keeping its place); checks the timing."""
        if any(t.id == track.id for t in self.tracks):
            tracks = [track if t.id == track.id else t for t in self.tracks]
        else:
            if len(self.tracks) >= MAX_TRACKS:
                raise InvalidArgument(f"at most {MAX_TRACKS} tracks per animation")
            tracks = [*self.tracks, track]
        if tracks[0].id == track.id and self.tracks[0].kind != track.kind:
            raise InvalidArgument(f"track {track.id!r} is the first track: its kind stays {self.tracks[0].kind}")
        track_windows(tracks, self.duration)  # raises on unknown ids, cycles, late starts
        evaluation_order(tracks)  # and on reads of unknown tracks or in a cycle
        self.tracks = tracks
        return track

    def code_of(self, version: "Version", track_id: str | None = None) -> str:
        """The field code ``version`` holds for a track ('' = at rest)."""
        tid = self.track(track_id).id
        return version.code if tid == self.tracks[0].id else version.track_code.get(tid, "")

    # ---- plans
    @property
    def current_plan(self) -> Plan | None:
        return self.plans[-1] if self.plans else None

    @property
    def plan_revision(self) -> int:
        return len(self.plans)

    def add_plan(self, plan: Plan) -> int:
        """Append a plan revision (its duration becomes the animation's); returns the 1-based revision."""
        self.plans.append(plan)
        self.duration = plan.duration
        return len(self.plans)

    # ---- hypotheses and versions
    def hypothesis(self, name: str) -> Hypothesis:
        try:
            return self.hypotheses[name]
        except KeyError:
            have = ", ".join(sorted(self.hypotheses)) or "none yet"
            raise NotFoundError(f"animation {self.id!r} has no hypothesis {name!r} (hypotheses: {have})") from None

    def add_version(
        self,
        hypothesis: str,
        code: str,
        origin: Origin,
        parent: int | None = None,
        feedback: str | None = None,
        functions: list[str] | None = None,
        track: str | None = None,
    ) -> Version:
        """Add a version to ``hypothesis`` (created if new) and make it current.

        ``code`` is ``track``'s (default: the first track); the other tracks keep the parent version's code.
        ``parent`` defaults to the hypothesis's current version (None for its first).
        """
        tid = self.track(track).id
        hyp = self.hypotheses.get(hypothesis)
        if hyp is None:
            if not HYPOTHESIS_NAME.match(str(hypothesis)):
                raise InvalidArgument(
                    f"hypothesis name {hypothesis!r} must be 1-32 characters of letters, digits, '_' or '-', starting with a letter or digit"
                )
            hyp = Hypothesis(name=hypothesis)
            self.hypotheses[hypothesis] = hyp
        if parent is None and hyp.current:
            parent = hyp.current
        if parent is not None:
            hyp.version(parent)  # raises NotFoundError with the list of versions
        number = max((v.number for v in hyp.versions), default=0) + 1
        base = hyp.version(parent) if parent is not None else None
        fns = list(functions) if functions is not None else defined_functions(code)
        first = self.tracks[0].id
        main_code = code if tid == first else (base.code if base else "")
        track_code = {t.id: base.track_code[t.id] for t in self.tracks[1:] if base and t.id in base.track_code}
        track_fns = {k: list(base.track_functions.get(k, [])) for k in track_code} if base else {}
        if tid != first:
            track_code[tid], track_fns[tid] = code, fns
        version = Version(
            number=number,
            parent=parent,
            code=main_code,
            track_code=track_code,
            track_functions=track_fns,
            plan_revision=self.plan_revision,
            origin=origin,
            feedback=feedback,
            functions=fns if tid == first else (list(base.functions) if base else []),
        )
        hyp.versions.append(version)
        hyp.current = number
        return version

    def revert(self, hypothesis: str, number: int) -> Version:
        """A new current version copying version ``number``'s code (history is never rewritten)."""
        old = self.hypothesis(hypothesis).version(number)
        new = self.add_version(hypothesis, old.code, "revert", parent=number, functions=old.functions)
        new.track_code = dict(old.track_code)
        new.track_functions = {k: list(v) for k, v in old.track_functions.items()}
        return new

    def set_diagnostics(self, hypothesis: str, number: int, diagnostics: dict) -> None:
        self.hypothesis(hypothesis).version(number).diagnostics = diagnostics

    def record_score(
        self, hypothesis: str, score: int, critique: str = "", by: Literal["model", "user"] = "model", version: int | None = None
    ) -> Score:
        hyp = self.hypothesis(hypothesis)
        number = hyp.current if version is None else version
        if not number:
            raise InvalidArgument(f"hypothesis {hypothesis!r} has no version to score yet; set its field code first")
        hyp.version(number)
        if not (isinstance(score, int) and 0 <= score <= 100):
            raise InvalidArgument(f"score must be an integer from 0 to 100 (got {score!r})")
        s = Score(score=score, critique=critique, by=by, version=number)
        hyp.scores.append(s)
        return s

    def ranking(self) -> list[Hypothesis]:
        """Hypotheses by the latest score of their current version, best first; unscored last (by name)."""
        def key(h: Hypothesis):
            s = h.latest_score()
            return (0, -s.score, h.name) if s is not None else (1, 0, h.name)

        return sorted(self.hypotheses.values(), key=key)

    def best(self) -> Hypothesis | None:
        """The top-ranked hypothesis whose current version is scored, or None if none is."""
        ranked = self.ranking()
        if ranked and ranked[0].latest_score() is not None:
            return ranked[0]
        return None


# ------------------------------------------------------------------- helpers


def version_diff(a_code: str, b_code: str, a_label: str = "a", b_label: str = "b") -> str:
    """Unified diff of two field sources ('' when identical)."""
    return "".join(
        difflib.unified_diff(
            a_code.splitlines(keepends=True), b_code.splitlines(keepends=True), fromfile=a_label, tofile=b_label
        )
    )


def format_validation_error(e: ValidationError, root: str = "") -> str:
    """One line per problem, naming where it is ("phases[2].end: ...") and what to fix."""
    lines = []
    for err in e.errors(include_url=False):
        loc = ""
        for part in err.get("loc", ()):
            if isinstance(part, int):
                loc += f"[{part}]"
            elif part in CONSTRAINT_KINDS:
                continue  # the discriminator tag pydantic adds inside a union: noise for the reader
            else:
                loc += f".{part}" if loc else str(part)
        if root:
            loc = f"{root}.{loc}" if loc else root
        msg = err.get("msg", "invalid")
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        if err.get("type") == "union_tag_invalid":
            msg = f"unknown constraint kind; use one of {', '.join(CONSTRAINT_KINDS)}"
        elif err.get("type") == "union_tag_not_found":
            msg = f"each constraint needs a 'kind': one of {', '.join(CONSTRAINT_KINDS)}"
        lines.append(f"{loc}: {msg}" if loc else msg)
    return "\n".join(lines)


def parse_plan(data: dict | str) -> Plan:
    """A Plan from a dict or JSON text; raises InvalidArgument with what to fix."""
    try:
        if isinstance(data, str):
            return Plan.model_validate_json(data)
        return Plan.model_validate(data)
    except ValidationError as e:
        raise InvalidArgument("invalid plan:\n" + format_validation_error(e)) from None

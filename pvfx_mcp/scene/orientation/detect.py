"""Which file axis points up: every cue summed, the six candidates ranked.

Each cue (``shape``, ``sidecar``, ``convention``) adds log-odds to the six
candidate axes; the softmax of the sum gives each candidate a probability and
the winner's probability is the confidence. The cues, strongest first:
cameras beside the file, pvfx's own header note, a support plane, the
trainer's camera convention (files as trained only), then the object's own
shape and shading. Below ``LOW_CONFIDENCE`` the result says so and names the
likely alternatives, so a caller can show them side by side.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pvfx_mcp.scene.frame import AXES, normalize_axis_name
from pvfx_mcp.scene.model import GaussianCloud
from pvfx_mcp.scene.orientation.convention import TRAINER_UP, convention_cue, header_note_cue
from pvfx_mcp.scene.orientation.cues import Cue
from pvfx_mcp.scene.orientation.sample import sample_cloud
from pvfx_mcp.scene.orientation.shape import shape_cues
from pvfx_mcp.scene.orientation.sidecar import camera_cue

LOW_CONFIDENCE = 0.6  # below this the caller should show the alternatives and let the user pick
SHOW_MIN_PROBABILITY = 0.05  # alternatives less likely than this are not worth a picture
MAX_SHOWN = 4
MIN_GAUSSIANS = 10  # fewer finite ones than this: no shape to read


@dataclass(frozen=True)
class UpCandidate:
    axis: str
    probability: float


@dataclass(frozen=True)
class UpDetection:
    axis: str  # "+x" ... "-z": the file axis that points up
    confidence: float  # 0..1: the winner's probability
    cue: str  # why, in words
    candidates: tuple[UpCandidate, ...]  # all six, most likely first
    cues: tuple[Cue, ...] = field(default=(), repr=False)  # every reading that went in
    notes: tuple[str, ...] = ()  # sidecars that were ignored, a tilted capture

    @property
    def low_confidence(self) -> bool:
        return self.confidence < LOW_CONFIDENCE

    def likely(self, limit: int = MAX_SHOWN) -> list[UpCandidate]:
        """The candidates worth showing a user: the winner and the alternatives that are not negligible."""
        shown = [c for c in self.candidates if c.probability >= SHOW_MIN_PROBABILITY][:limit]
        return shown or list(self.candidates[:1])

    def probability(self, axis: str) -> float:
        axis = normalize_axis_name(axis)
        return next(c.probability for c in self.candidates if c.axis == axis)


def _convention_axis(convention: str | None, source_path) -> str | None:
    if convention == "auto":
        return TRAINER_UP if source_path is not None else None
    return normalize_axis_name(convention) if convention is not None else None


def detect_up(cloud: GaussianCloud, source_path: str | Path | None = None, *,
              convention: str | None = "auto") -> UpDetection:
    """Detect the up axis of a file-frame cloud.

    ``source_path`` (the file the cloud came from) enables the cues that need
    it: training cameras beside the file, pvfx's header note and, with
    ``convention="auto"``, the trainer's camera convention (up = -y) for a
    file as trained. ``convention=None`` reads the geometry alone (what a
    rotated copy should be judged by); an axis name sets another prior.
    """
    sample = sample_cloud(cloud)
    cues: list[Cue] = []
    notes: list[str] = []
    if source_path is not None:
        cameras, notes = camera_cue(source_path, sample)
        note = header_note_cue(source_path)
        cues += [c for c in (cameras, note) if c is not None]
    prior = _convention_axis(convention, source_path)
    if prior is not None:
        cues.append(convention_cue(prior))
    if sample.means.shape[0] >= MIN_GAUSSIANS:
        cues += shape_cues(sample)
    total = np.sum([c.scores for c in cues], axis=0) if cues else np.zeros(6)
    p = np.exp(total - total.max())
    p /= p.sum()
    order = np.argsort(-p, kind="stable")
    candidates = tuple(UpCandidate(AXES[i], round(float(p[i]), 3)) for i in order)
    best, runner_up = AXES[order[0]], AXES[order[1]]
    return UpDetection(
        axis=best,
        confidence=round(float(p[order[0]]), 3),
        cue=explain(cues, best, runner_up) if cues else f"too few Gaussians to read ({cloud.n})",
        candidates=candidates,
        cues=tuple(cues),
        notes=tuple(notes),
    )


def explain(cues: list[Cue], best: str, runner_up: str) -> str:
    """The cues that put ``best`` ahead of ``runner_up`` (strongest first), and the strongest one against."""
    ranked = sorted(cues, key=lambda c: -c.margin(best, runner_up))
    pro = [c for c in ranked if c.margin(best, runner_up) > 0.05][:3]
    con = [c for c in ranked[::-1] if c.margin(best, runner_up) < -0.3][:1]
    text = "; ".join(c.why(best, runner_up) for c in pro) or f"nothing tells {best} from {runner_up} apart"
    if con:
        text += f"; against it: {con[0].why(runner_up, best)}"
    return f"{best} rather than {runner_up}: {text}"

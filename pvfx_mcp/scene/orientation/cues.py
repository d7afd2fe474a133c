"""One reading of one cue: how much it favours each of the six candidate up axes, and why.

Scores are log-odds (nats) added per candidate in ``AXES`` order
(+x, -x, +y, -y, +z, -z); a constant added to all six changes nothing. The
detector sums the cues and turns the total into probabilities (softmax).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from pvfx_mcp.scene.frame import AXES


@dataclass(frozen=True)
class Cue:
    name: str  # short id: "cameras", "support", "long axis", ...
    scores: np.ndarray  # (6,) log-odds per candidate, AXES order
    reason: str  # what was seen, in words (its strongest reading)
    # (a, b) -> why this cue puts candidate a ahead of b, in words; None: ``reason`` says it all.
    describe: Callable[[str, str], str] | None = field(default=None, repr=False, compare=False)

    def favours(self) -> str:
        return AXES[int(np.argmax(self.scores))]

    def why(self, a: str, b: str) -> str:
        """Why this cue prefers up = ``a`` over up = ``b``."""
        return self.describe(a, b) if self.describe is not None else self.reason

    def margin(self, a: str, b: str) -> float:
        """How many nats this cue puts on ``a`` over ``b``."""
        return float(self.scores[AXES.index(a)] - self.scores[AXES.index(b)])


def axis_and_sign(axis_votes: np.ndarray, sign_votes: np.ndarray) -> np.ndarray:
    """(6,) scores from per-axis votes (both ends alike) and sign votes (> 0: the '+' end is up)."""
    out = np.empty(6)
    for a in range(3):
        out[2 * a] = axis_votes[a] + sign_votes[a] / 2
        out[2 * a + 1] = axis_votes[a] - sign_votes[a] / 2
    return out


def toward(axis: str, weight: float) -> np.ndarray:
    """All the weight on one candidate."""
    out = np.zeros(6)
    out[AXES.index(axis)] = weight
    return out


def axis_index(axis: str) -> int:
    return "xyz".index(axis[1])


def axis_name(a: int, positive: bool) -> str:
    return ("+" if positive else "-") + "xyz"[a]


def opposite(axis: str) -> str:
    return ("-" if axis[0] == "+" else "+") + axis[1]

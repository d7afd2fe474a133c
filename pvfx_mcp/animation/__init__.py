"""Animation core: the plan/hypothesis/version record, applying field results to Gaussians, diagnostics.

No IO and no MCP here: the Studio persists ``Animation.model_dump_json()`` and
drives the executor and renderer through these functions.
"""

from pvfx_mcp.animation.apply import animate_frames, apply_frame, iter_frames
from pvfx_mcp.animation.constraints import ConstraintResult, check_constraints
from pvfx_mcp.animation.diagnostics import Diagnostics, compute_diagnostics, summarise_samples
from pvfx_mcp.animation.flicker import AttributeFlicker, measure_flicker
from pvfx_mcp.animation.model import (
    CONSTRAINT_KINDS,
    MAX_DURATION_S,
    Animation,
    Constraint,
    Hypothesis,
    Phase,
    Plan,
    Score,
    Version,
    defined_functions,
    format_validation_error,
    parse_plan,
    version_diff,
)
from pvfx_mcp.animation.sampling import FieldSamples, evaluate_samples, sample_times

__all__ = [
    "CONSTRAINT_KINDS", "MAX_DURATION_S", "Animation", "AttributeFlicker", "Constraint", "ConstraintResult",
    "Diagnostics", "FieldSamples", "Hypothesis", "Phase", "Plan", "Score", "Version", "animate_frames",
    "apply_frame", "check_constraints", "compute_diagnostics", "defined_functions", "evaluate_samples",
    "format_validation_error", "iter_frames", "measure_flicker", "parse_plan", "sample_times",
    "summarise_samples", "version_diff",
]

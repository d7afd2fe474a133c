"""Selections (boolean masks over a canonical cloud), candidate objects, set-of-marks images.

    from pvfx_mcp.selection import masks, refine
    from pvfx_mcp.selection import find_candidates, set_of_marks, preview_images
"""

from pvfx_mcp.selection.candidates import Candidate, CandidateParams, CandidateSet, SupportSurface, find_candidates
from pvfx_mcp.selection.masks import (
    MaskSummary,
    combine,
    indices_to_mask,
    intersect,
    iou,
    mask_to_indices,
    mask_to_packed,
    packed_to_mask,
    select_all,
    select_box,
    select_ids,
    select_label,
    select_sphere,
    subtract,
    summarize,
    union,
)


def __getattr__(name):  # rendering helpers import the renderer lazily
    if name in ("set_of_marks", "preview_images", "MarkedView", "side_by_side"):
        from pvfx_mcp.selection import marks

        return getattr(marks, name)
    raise AttributeError(name)


__all__ = [
    "Candidate", "CandidateParams", "CandidateSet", "SupportSurface", "find_candidates",
    "MaskSummary", "combine", "indices_to_mask", "intersect", "iou", "mask_to_indices", "mask_to_packed",
    "packed_to_mask", "select_all", "select_box", "select_ids", "select_label", "select_sphere", "subtract",
    "summarize", "union", "set_of_marks", "preview_images", "MarkedView", "side_by_side",
]

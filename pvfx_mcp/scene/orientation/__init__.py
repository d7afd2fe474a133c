"""Orientation: which file axis is up, from cameras beside the file, the file's origin and the geometry.

    found = detect_up(cloud, source_path=None)   # UpDetection: axis, confidence, cue, candidates
    found.low_confidence                          # show found.likely() side by side and let the user pick

Modules: ``sample`` (the subsample the cues read), ``shape`` (cues from the
Gaussians), ``sidecar`` (cameras.json / transforms.json), ``convention``
(the trainer's axes, pvfx's header note), ``detect`` (summing and ranking).
"""

from pvfx_mcp.scene.orientation.detect import LOW_CONFIDENCE, UpCandidate, UpDetection, detect_up
from pvfx_mcp.scene.orientation.sample import thin_axes
from pvfx_mcp.scene.orientation.sidecar import CameraRig, SidecarError, find_sidecars, read_camera_rigs

__all__ = ["LOW_CONFIDENCE", "CameraRig", "SidecarError", "UpCandidate", "UpDetection", "detect_up",
           "find_sidecars", "read_camera_rigs", "thin_axes"]

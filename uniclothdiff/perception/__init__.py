"""Simulated perception: segmented multi-view depth of a cloth state, fused into an augmented point cloud.

Names are exported lazily (uniclothdiff.lazy): importing perception.fusion for the serving path does not
import the ray caster."""
from ..lazy import lazy_exports

_EXPORTS = {
    **dict.fromkeys(["Intrinsics", "camera_from_world", "look_at", "perturb_extrinsics", "pixel_directions",
                     "pose_error", "preset", "sample_camera_poses"], "cameras"),
    **dict.fromkeys(["augment_points", "backproject", "fuse_views", "voxel_down_sample"], "fusion"),
    "arm_occluder": "occluders",
    **dict.fromkeys(["Frame", "SceneGeometry", "shape_triangles"], "raycast"),
    "SensorModel": "sensor",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

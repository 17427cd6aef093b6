"""Simulated perception: segmented multi-view depth of a cloth state, fused into an augmented point cloud."""
from .cameras import (Intrinsics, camera_from_world, look_at, perturb_extrinsics, pixel_directions, pose_error,
                      preset, sample_camera_poses)
from .fusion import augment_points, backproject, fuse_views, voxel_down_sample
from .occluders import arm_occluder
from .raycast import Frame, SceneGeometry, shape_triangles
from .sensor import SensorModel

__all__ = [
    "Frame", "Intrinsics", "SceneGeometry", "SensorModel", "arm_occluder", "augment_points",
    "backproject", "camera_from_world", "fuse_views", "look_at", "perturb_extrinsics",
    "pixel_directions", "pose_error", "preset", "sample_camera_poses", "shape_triangles", "voxel_down_sample",
]

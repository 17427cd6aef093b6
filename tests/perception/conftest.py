"""Shared scenes for the perception tests: a flat square cloth over a table, seen from above."""
import numpy as np
import pytest

from uniclothdiff.perception.cameras import look_at, perturb_extrinsics, preset, sample_camera_poses
from uniclothdiff.perception.fusion import augment_points, fuse_views
from uniclothdiff.perception.occluders import arm_occluder
from uniclothdiff.perception.raycast import SceneGeometry
from uniclothdiff.perception.sensor import SensorModel

CLOTH_Z = 0.001
CAMERA_HEIGHT = 0.8  # above the cloth


def grid_cloth(n=20, side_m=0.3, z=CLOTH_Z):
    """An n x n vertex square mesh centred at the origin, at height z."""
    s = np.linspace(-side_m / 2, side_m / 2, n)
    gx, gy = np.meshgrid(s, s, indexing="ij")
    v = np.stack([gx.ravel(), gy.ravel(), np.full(n * n, z)], axis=1)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    f = np.concatenate([np.stack([a, a + n, a + 1], 1), np.stack([a + 1, a + n, a + n + 1], 1)])
    return v, f


def table_rows():
    """The table (top face at z = 0) followed by a NaN padding row."""
    table = np.r_[0.0, 0.0, 0.0, -0.02, 1.0, 0.0, 0.0, 0.0, 0.6, 0.4, 0.02]
    return np.stack([table, np.full(11, np.nan)])


def observe(rng, vertices, faces, rigid, n_views=4, scale=0.25, occlude=True, cloth_window=True):
    """A full observation as the fuse stage makes one: rig, arm, render, sensor, fusion, augmentation."""
    K = preset("d435", scale)
    centre = vertices.mean(axis=0)
    poses = sample_camera_poses(rng, n_views, centre)
    arm = arm_occluder(rng, poses[0, :3, 3], centre) if occlude else np.zeros((0, 11))
    scene = SceneGeometry(vertices, faces, rigid, arm)
    frames = [scene.render(K, T, cloth_window=cloth_window) for T in poses]
    sensor = SensorModel()
    depths = [sensor.apply(rng, fr) for fr in frames]
    believed = [perturb_extrinsics(rng, T) for T in poses]
    fused = fuse_views(rng, depths, [fr.is_cloth for fr in frames], K, believed)
    return augment_points(rng, fused)


@pytest.fixture
def flat_cloth():
    return grid_cloth()


@pytest.fixture
def top_pose():
    return look_at((0.0, 0.0, CLOTH_Z + CAMERA_HEIGHT), (0.0, 0.0, CLOTH_Z))

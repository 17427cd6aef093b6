"""Depth-sensor noise and dropout, multi-view fusion and point-cloud augmentation."""
import numpy as np
import pytest
from conftest import CAMERA_HEIGHT, CLOTH_Z, grid_cloth, observe, table_rows

from uniclothdiff.perception.cameras import preset, sample_camera_poses
from uniclothdiff.perception.fusion import augment_points, backproject, fuse_views
from uniclothdiff.perception.raycast import SceneGeometry
from uniclothdiff.perception.sensor import SensorModel


@pytest.fixture
def top_frame(flat_cloth, top_pose):
    v, f = flat_cloth
    return SceneGeometry(v, f, table_rows()).render(preset("d435"), top_pose)


def test_depth_noise_matches_sigma(top_frame, top_pose):
    """Point heights scatter about the plane with std sigma(0.8) (within 20%), none beyond 5 sigma.

    About 53k cloth pixels: a gaussian sample exceeds 5 sigma with probability ~6e-7, so the
    5-sigma bound holds with ~97% probability per seed; the seed is fixed.
    """
    sensor = SensorModel(edge_dropout=0.0, grazing_deg=90.0)
    depth = sensor.apply(np.random.default_rng(0), top_frame)
    p = backproject(depth, top_frame.is_cloth, preset("d435"), top_pose)
    assert len(p) == top_frame.is_cloth.sum()  # nothing dropped with edge / grazing dropout off
    dev = p[:, 2] - CLOTH_Z
    sigma = sensor.sigma(CAMERA_HEIGHT)
    assert sigma == pytest.approx(0.001 + 0.0025 * 0.64)
    assert abs(dev.std() / sigma - 1) < 0.2
    assert np.abs(dev).max() <= 5 * sigma


def test_dropout_quantisation_and_edges(flat_cloth, top_pose):
    v, f = flat_cloth
    v = v + [0.0, 0.0, 0.05]  # a 5 cm step to the table makes the cloth border a depth edge
    K = preset("d435", 0.5)
    frame = SceneGeometry(v, f, table_rows()).render(K, top_pose)
    rng = np.random.default_rng(0)
    quiet = SensorModel(noise_base_m=0.0, noise_quad_per_m=0.0, edge_dropout=0.0)
    np.testing.assert_array_equal(quiet.apply(rng, frame), frame.depth)
    q = SensorModel(quantisation_m=0.001).apply(rng, frame)
    np.testing.assert_allclose(q[q > 0] * 1000, np.round(q[q > 0] * 1000), atol=2e-3)
    half = SensorModel(edge_dropout=0.0, pixel_dropout=0.5).apply(rng, frame)
    assert abs((half > 0).sum() / (frame.depth > 0).sum() - 0.5) < 0.02
    edges = SensorModel(edge_dropout=1.0).apply(rng, frame)
    border = frame.is_cloth & ~np.pad(frame.is_cloth, 1)[1:-1, 2:] & (frame.depth > 0)
    assert border.any() and not edges[border].any()  # the cloth's +u silhouette is all dropped
    interior = frame.is_cloth & (edges > 0)
    assert interior.sum() > 0.9 * frame.is_cloth.sum()
    # Facing the camera, the incidence angle is the ray's angle from the optical axis: a cone survives.
    cone = SensorModel(edge_dropout=0.0, grazing_deg=10.0).apply(rng, frame)
    expected = (frame.depth > 0) & (frame.cos_incidence >= np.cos(np.radians(10.0)))
    assert 0 < expected.sum() < 0.5 * (frame.depth > 0).sum()
    np.testing.assert_array_equal(cone > 0, expected)


def test_dropout_ratio_stays_in_range():
    rng = np.random.default_rng(0)
    pts = rng.random((5000, 3))
    ratios = []
    for _ in range(200):
        _, info = augment_points(rng, pts, voxel_m=0.0, n_points=64)
        ratios.append(info["dropout"])
        assert abs(info["n_after_dropout"] / 5000 - (1 - info["dropout"])) < 0.04
    ratios = np.array(ratios)
    assert ratios.min() >= 0.1 and ratios.max() <= 0.2
    assert ratios.max() - ratios.min() > 0.08


@pytest.mark.parametrize("n_in", [1, 300, 20000])
def test_augment_returns_exactly_n_points(n_in):
    rng = np.random.default_rng(n_in)
    pts = rng.random((n_in, 3)) * 0.3
    out, info = augment_points(rng, pts, n_points=2048)
    assert out.shape == (2048, 3) and out.dtype == np.float32
    assert info["n_unique"] == min(info["n_after_dropout"], 2048)
    assert len(np.unique(out, axis=0)) == info["n_unique"]


def test_empty_cloud_raises_one_line_message():
    with pytest.raises(ValueError, match="^no cloth points visible$") as e:
        augment_points(np.random.default_rng(0), np.zeros((0, 3)))
    assert "\n" not in str(e.value)


def test_fusion_of_miscalibrated_views_stays_near_the_cloth():
    v, f = grid_cloth()
    K = preset("d435", 0.5)
    rng = np.random.default_rng(4)
    poses = sample_camera_poses(rng, 3, v.mean(axis=0))
    scene = SceneGeometry(v, f, table_rows())
    frames = [scene.render(K, T) for T in poses]
    pts = fuse_views(rng, [fr.depth for fr in frames], [fr.is_cloth for fr in frames], K, poses)
    assert len(pts) == sum(fr.is_cloth.sum() for fr in frames)
    np.testing.assert_allclose(pts[:, 2], CLOTH_Z, atol=1e-5)
    with pytest.raises(ValueError):
        fuse_views(rng, [frames[0].depth], [], K, poses[:1])


def test_same_seed_same_observation():
    v, f = grid_cloth(25)
    a, ia = observe(np.random.default_rng(7), v, f, table_rows())
    b, ib = observe(np.random.default_rng(7), v, f, table_rows())
    c, _ = observe(np.random.default_rng(8), v, f, table_rows())
    np.testing.assert_array_equal(a, b)
    assert ia == ib
    assert a.shape == (2048, 3) and not np.array_equal(a, c)
    # Calibration error of <= 1.5 deg at <= 1 m and jitter keep the fused cloud within a few cm of the cloth.
    assert np.abs(a[:, 2] - CLOTH_Z).max() < 0.04


def test_dropout_removes_compact_holes_not_scattered_points():
    from scipy.spatial import cKDTree

    from uniclothdiff.perception.fusion import drop_holes

    g = np.arange(100) * 1e-3
    pts = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    pts = np.c_[pts, np.zeros(len(pts))]
    keep = drop_holes(np.random.default_rng(0), pts, 0.12)
    removed = pts[~keep]
    assert abs(len(removed) / len(pts) - 0.12) < 0.005
    # Inside a hole most removed points have their 4 grid neighbours removed too.
    neighbours = cKDTree(removed).query_ball_point(removed, 1.01e-3, return_length=True) - 1
    assert np.mean(neighbours >= 3) > 0.8

"""Camera intrinsics, look-at poses, randomised rigs and calibration error."""
import numpy as np
import pytest

from uniclothdiff.perception.cameras import (Intrinsics, look_at, perturb_extrinsics, pose_error, preset,
                                            sample_camera_poses)


def _check_rotation(R):
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("eye,target", [
    ((0.8, 0.3, 0.6), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.8), (0.0, 0.0, 0.0)),  # looking straight down: up is parallel to the view
    ((0.0, 0.0, -0.5), (0.0, 0.0, 0.2)),  # straight up
    ((-0.4, 0.9, 0.1), (0.1, -0.2, 0.05)),
])
def test_look_at_points_camera_z_at_target(eye, target):
    T = look_at(eye, target)
    _check_rotation(T[:3, :3])
    d = np.subtract(target, eye)
    np.testing.assert_allclose(T[:3, 2], d / np.linalg.norm(d), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], eye)


def test_look_at_is_opencv_image_down_is_world_down():
    T = look_at((1.0, 0.0, 0.5), (0.0, 0.0, 0.0))
    assert T[2, 1] < 0  # camera +y (image down) has a downward world component
    assert T[1, 0] > 0  # looking along -x with z up, image right is world +y


def test_presets_scale_and_round_trip():
    k = preset("d435")
    assert (k.width, k.height, k.fx, k.cx, k.cy) == (640, 480, 615.0, 320.0, 240.0)
    h = preset("L515", 0.5)
    assert (h.width, h.height, h.fx, h.cx) == (512, 384, 367.5, 256.0)
    assert Intrinsics.from_array(h.as_array()) == h
    assert h.as_array().dtype == np.float64
    with pytest.raises(ValueError, match="d435"):
        preset("kinect")


def test_sampled_rig_surrounds_and_aims_at_target():
    rng = np.random.default_rng(3)
    target = np.array([0.05, -0.02, 0.01])
    for n in (1, 2, 4):
        poses = sample_camera_poses(rng, n, target)
        assert poses.shape == (n, 4, 4)
        rel = poses[:, :3, 3] - target
        dist = np.linalg.norm(rel, axis=1)
        assert np.all((dist > 0.6 - 0.021) & (dist < 1.0 + 0.021))
        el = np.degrees(np.arcsin(rel[:, 2] / dist))
        assert np.all((el > 33) & (el < 82))
        az = np.degrees(np.arctan2(rel[:, 1], rel[:, 0])) % 360
        assert sorted(np.floor(az / (360 / n)).astype(int)) == list(range(n))  # one camera per sector
        for T in poses:
            _check_rotation(T[:3, :3])
            # The optical axis passes within the 2 cm aim jitter of the target.
            r = target - T[:3, 3]
            assert np.linalg.norm(r - (r @ T[:3, 2]) * T[:3, 2]) <= 0.02 + 1e-9


def test_perturbation_stays_inside_and_uses_its_range():
    rng = np.random.default_rng(0)
    T = look_at((0.5, 0.4, 0.7), (0.0, 0.0, 0.0))
    rot, trans = [], []
    for _ in range(1000):
        P = perturb_extrinsics(rng, T)
        _check_rotation(P[:3, :3])
        rot.append(pose_error(T, P)[0])
        trans.append(P[:3, 3] - T[:3, 3])
    rot, trans = np.array(rot), np.abs(np.array(trans))
    assert rot.max() <= 1.5 + 1e-9 and rot.max() > 1.2
    assert trans.max() <= 0.005 + 1e-12 and trans.max() > 0.004
    assert pose_error(T, T) == (0.0, 0.0)

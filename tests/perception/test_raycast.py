"""Ray-cast rendering of cloth and rigid scene, and per-vertex visibility."""
import numpy as np
from conftest import CAMERA_HEIGHT, CLOTH_Z, table_rows

from uniclothdiff.perception.cameras import look_at, pixel_directions, preset
from uniclothdiff.perception.fusion import backproject
from uniclothdiff.perception.occluders import arm_occluder
from uniclothdiff.perception.raycast import SceneGeometry


def test_flat_cloth_renders_on_its_plane(flat_cloth, top_pose):
    v, f = flat_cloth
    scene = SceneGeometry(v, f, table_rows())
    K = preset("d435")
    frame = scene.render(K, top_pose)
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    assert frame.is_cloth.any()
    # About (0.3 m * fx / 0.8 m)^2 cloth pixels.
    assert abs(frame.is_cloth.sum() / (0.3 * 615 / 0.8) ** 2 - 1) < 0.03
    np.testing.assert_allclose(frame.depth[frame.is_cloth], CAMERA_HEIGHT, atol=1e-5)
    assert np.all(frame.depth[~frame.is_cloth & (frame.depth > 0)] > CAMERA_HEIGHT)  # the table is behind
    # The plane faces the camera, so the incidence cosine is that of the ray with the optical axis.
    d = pixel_directions(K)
    np.testing.assert_allclose(frame.cos_incidence[frame.is_cloth],
                               (1 / np.linalg.norm(d, axis=-1))[frame.is_cloth], atol=1e-5)
    p = backproject(frame.depth, frame.is_cloth, K, top_pose)
    assert len(p) == frame.is_cloth.sum()
    np.testing.assert_allclose(p[:, 2], CLOTH_Z, atol=1e-5)
    assert np.all(np.abs(p[:, :2]) <= 0.15 + 1e-6)


def test_padding_rows_are_skipped_and_spheres_render(flat_cloth, top_pose):
    v, f = flat_cloth
    ball = np.r_[1.0, 0.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0, 0.05, 0.0, 0.0]
    frame = SceneGeometry(v, f, np.vstack([table_rows(), ball])).render(preset("d435", 0.5), top_pose)
    centre = frame.depth[120, 160]
    assert not frame.is_cloth[120, 160]
    assert abs(centre - (CAMERA_HEIGHT + CLOTH_Z - 0.35)) < 2e-3  # the sphere's top (faceted)


def test_all_vertices_visible_from_above_none_from_behind(flat_cloth, top_pose):
    v, f = flat_cloth
    scene = SceneGeometry(v, f, table_rows())
    K = preset("d435", 0.5)
    assert scene.visible_vertices([top_pose], K).all()
    away = look_at((0.0, 0.0, 0.8), (0.0, 0.0, 2.0))
    assert not scene.visible_vertices([away], K).any()
    under = look_at((0.0, 0.0, -0.6), (0.0, 0.0, 0.0))  # the table hides the cloth from below
    assert not scene.visible_vertices([under], K).any()


def test_arm_occluder_hides_part_of_the_cloth(flat_cloth):
    v, f = flat_cloth
    K = preset("d435", 0.5)
    pose = look_at((0.45, 0.2, 0.6), (0.0, 0.0, CLOTH_Z))
    free = SceneGeometry(v, f, table_rows())
    rng = np.random.default_rng(1)
    for _ in range(5):
        arm = arm_occluder(rng, pose[:3, 3], v.mean(axis=0))
        assert arm.shape == (2, 11)
        assert np.all(arm[:, 3] > 0.05)  # above the table
        occluded = SceneGeometry(v, f, table_rows(), occluders=arm)
        assert occluded.visible_vertices([pose], K).mean() < free.visible_vertices([pose], K).mean()
        assert occluded.render(K, pose).is_cloth.sum() < free.render(K, pose).is_cloth.sum()


def test_cloth_window_render_keeps_the_cloth_and_its_neighbours(flat_cloth):
    v, f = flat_cloth
    v = v + [0.0, 0.0, 0.03]
    K = preset("d435", 0.5)
    pose = look_at((0.5, -0.3, 0.5), (0.02, 0.0, 0.0))
    arm = arm_occluder(np.random.default_rng(2), pose[:3, 3], v.mean(axis=0))
    scene = SceneGeometry(v, f, table_rows(), occluders=arm)
    full, win = scene.render(K, pose), scene.render(K, pose, cloth_window=True)
    np.testing.assert_array_equal(win.is_cloth, full.is_cloth)
    near = full.is_cloth.copy()  # the cloth and its 4-neighbours, which the edge test reads
    near[1:] |= full.is_cloth[:-1]
    near[:-1] |= full.is_cloth[1:]
    near[:, 1:] |= full.is_cloth[:, :-1]
    near[:, :-1] |= full.is_cloth[:, 1:]
    np.testing.assert_array_equal(win.depth[near], full.depth[near])
    np.testing.assert_array_equal(win.cos_incidence[near], full.cos_incidence[near])
    assert (win.depth > 0).sum() < (full.depth > 0).sum()
    aside = look_at((-1.0, 0.0, 0.2), (0.0, 5.0, 0.2))  # cloth in front of the camera but out of view
    assert scene.cloth_window(K, aside)[2] == scene.cloth_window(K, aside)[3]
    assert not scene.render(K, aside, cloth_window=True).depth.any()

"""Physics invariants of the cloth simulator (the paper's PD cloth in a SAPIEN rigid world)."""
import dataclasses

import numpy as np
import pytest

from uniclothdiff.sim.cloth import ClothSolver
from uniclothdiff.sim.colliders import Collider, quat_to_matrix
from uniclothdiff.sim.scene import ClothScene, cloth_params


def _solver(template, sim):
    return ClothSolver(template.vertices, template.faces, template.edges, template.mass, cloth_params(sim))


def _flat(template, height_m=0.0):
    x = template.vertices.astype(np.float64).copy()
    x[:, 2] += height_m
    return x


def test_a_dropped_cloth_comes_to_rest_above_the_table(cloth_template, sim_params):
    solver = _solver(cloth_template, sim_params)
    x = _flat(cloth_template, 0.08)
    x[:, 2] += 0.3 * x[:, 0]  # tilted, so it hits the table corner first and slides
    scene = ClothScene(solver, x)
    scene.settle(2.0)
    assert scene.x[:, 2].min() > -1e-3
    assert np.abs(solver.edge_strain(scene.x)).max() < 0.05
    assert np.linalg.norm(scene.v, axis=1).max() < 0.05  # at rest
    assert scene.x[:, 2].max() < 0.03  # lies on the table rather than floating


def test_a_tshirt_sliding_off_the_tables_edge_stays_within_the_strain_rejection_limit(tshirt_template, sim_params):
    # 40% of the shirt lies beyond the table's edge (y = 0.4 m) and drapes over it. The rigid contact at
    # the edge and the strain limit used to undo each other there (13% edges); the limiter now keeps
    # the contacts inside its loop.
    solver = _solver(tshirt_template, sim_params)
    x = _flat(tshirt_template, 1e-3)
    x[:, 1] += 0.4 - 0.6 * x[:, 1].max()
    scene = ClothScene(solver, x)
    worst = 0.0
    for _ in range(50):
        scene.step()
        worst = max(worst, float(solver.edge_strain(scene.x).max()))
    assert (scene.x[:, 2] < -0.01).mean() > 0.2, "part of the shirt should hang over the edge"
    assert worst < sim_params.max_strain


def test_after_a_vertex_pair_fold_far_apart_vertices_stay_apart(cloth_template, sim_params):
    solver = _solver(cloth_template, sim_params)
    scene = ClothScene(solver, _flat(cloth_template, 1e-3))
    n = int(round(np.sqrt(cloth_template.n_vertices)))
    corner, opposite = 0, n * n - 1
    scene.carry(corner, scene.x[opposite] + [0, 0, 0.016], steps=60)
    scene.settle(1.0)
    x, rest = scene.x, cloth_template.vertices
    r = sim_params.collision_thickness_m
    folded = (x[:, 2] > 0.004).mean()
    assert folded > 0.3, "the corner should have been carried over the cloth"
    i, j = np.triu_indices(len(x), 1)
    far = np.linalg.norm(rest[i] - rest[j], axis=1) > 4 * r
    d = np.linalg.norm(x[i[far]] - x[j[far]], axis=1)
    assert d.min() >= 0.5 * r
    assert x[:, 2].min() > -1e-3


def test_the_tshirt_layers_stay_apart_when_pressed_together(tshirt_template, sim_params):
    solver = _solver(tshirt_template, sim_params)
    x = _flat(tshirt_template, 1e-3)
    scene = ClothScene(solver, x)
    r = sim_params.collision_thickness_m
    front = np.flatnonzero(tshirt_template.layer == 1)
    back = np.flatnonzero(tshirt_template.layer == 0)
    # Each front vertex lies above one back vertex in the template.
    rest = tshirt_template.vertices
    match = back[np.argmin(np.linalg.norm(rest[front, None, :2] - rest[None, back, :2], axis=2), axis=1)]
    plate_half = np.array([0.5, 0.5, 0.01])
    for k in range(60):  # a plate pushes down onto the shirt, to just above the collision radius
        z = max(0.03 - k * 0.001, r + 1.5e-3)
        plate = Collider("box", np.array([0, 0, z + plate_half[2]]), half_size=plate_half,
                         linear_velocity=np.array([0, 0, -0.05 if z > r + 1.5e-3 else 0.0]))
        colliders = scene.world.colliders() + [plate]
        scene.x, scene.v, _ = solver.step(scene.x, scene.v, colliders)
        gap = scene.x[front, 2] - scene.x[match, 2]
        assert gap.min() > 0.0, f"front passed through back at step {k}"
    assert gap.min() > 0.5 * r
    assert scene.x[:, 2].max() < r + 2.5e-3  # really pressed flat


def test_a_grasped_vertex_follows_the_end_effector_within_1mm(cloth_template, sim_params):
    scene = ClothScene(_solver(cloth_template, sim_params), _flat(cloth_template, 1e-3))
    v = 7
    scene.grasp(v)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-0.03, 0.03, 3)
        a[2] = abs(a[2])
        for k in range(sim_params.substeps):
            scene.step(scene.ee_position + a / sim_params.substeps)
            assert np.linalg.norm(scene.x[v] - scene.ee_position) < 1e-3


def test_a_hand_pins_every_vertex_within_its_radius(cloth_template, sim_params):
    scene = ClothScene(_solver(cloth_template, sim_params), _flat(cloth_template, 1e-3), embodiment="hand",
                       hand_radius_m=0.03)
    scene.grasp(312)
    assert len(scene.grasped) > 5
    before = scene.x[scene.grasped].copy()
    scene.move([0.0, 0.0, 0.05], 5)
    np.testing.assert_allclose(scene.x[scene.grasped] - before, [[0, 0, 0.05]] * len(before), atol=1e-6)


def test_nothing_goes_non_finite_over_a_200_step_random_episode(tshirt_template, sim_params):
    solver = _solver(tshirt_template, sim_params)
    scene = ClothScene(solver, _flat(tshirt_template, 1e-3))
    rng = np.random.default_rng(1)
    for t in range(200):
        if t % 25 == 0:
            scene.release() if scene.grasped is not None else scene.grasp(int(rng.integers(solver.rest.shape[0])))
        # A random walk of the end effector that stays over the table.
        ee = scene.ee_position
        target = np.clip(ee + rng.uniform(-0.05, 0.05, 3), [-0.3, -0.2, 0.005], [0.3, 0.2, 0.3])
        scene.move(target - ee, 1)
        assert np.all(np.isfinite(scene.x)) and np.all(np.isfinite(scene.v))
    # Dragged about, the shirt may hang over the table's edge, but never inside the table.
    assert scene.world.colliders()[0].signed_distance(scene.x)[0].min() > -1e-3


def test_a_released_cloth_falls(cloth_template, sim_params):
    scene = ClothScene(_solver(cloth_template, sim_params), _flat(cloth_template, 1e-3))
    scene.grasp(0)
    scene.move([0, 0, 0.2], 10)
    assert scene.x[0, 2] > 0.19
    scene.release()
    scene.settle(1.0)
    assert scene.x[0, 2] < 0.08  # back down (it may land on the cloth it dragged up)


def test_friction_holds_a_cloth_on_a_gentle_slope_and_not_on_a_steep_one(cloth_template, sim_params):
    # Coulomb: a block on a slope sticks when tan(angle) < mu (0.5) and slides when above.
    def slide(angle_deg):
        solver = _solver(cloth_template, sim_params)
        ang = np.deg2rad(angle_deg)
        q = np.array([np.cos(ang / 2), 0, np.sin(ang / 2), 0])
        slope = Collider("box", np.array([0, 0, -0.05]), q, half_size=np.array([1.0, 1.0, 0.05]))
        x = _flat(cloth_template, 0.0) @ np.array([[np.cos(ang), 0, -np.sin(ang)], [0, 1, 0], [np.sin(ang), 0, np.cos(ang)]])
        x += 1e-3 * np.array([np.sin(ang), 0, np.cos(ang)])
        v = np.zeros_like(x)
        start = x.mean(axis=0)
        for _ in range(50):
            x, v, _ = solver.step(x, v, [slope])
        return np.linalg.norm(x.mean(axis=0) - start)

    assert slide(15) < 0.01
    assert slide(45) > 0.05


@pytest.mark.parametrize("kind", ["box", "sphere"])
def test_collider_signed_distance_is_zero_on_the_surface(kind):
    c = Collider(kind, np.array([0.1, 0.2, 0.3]), half_size=np.array([0.1, 0.2, 0.05]), radius=0.07)
    pts = np.array([[0.1, 0.2, 0.3 + (0.05 if kind == "box" else 0.07)], [0.1, 0.2, 0.3]])
    phi, n, closest = c.signed_distance(pts)
    assert abs(phi[0]) < 1e-12 and phi[1] < 0
    np.testing.assert_allclose(n[0], [0, 0, 1], atol=1e-12)


def test_a_collider_advanced_moves_and_turns_by_its_velocity():
    c = Collider("box", np.array([0.1, 0.0, 0.0]), half_size=np.array([0.1, 0.2, 0.05]),
                 linear_velocity=np.array([0.0, 0.4, 0.0]), angular_velocity=np.array([0.0, 0.0, np.pi]))
    later = c.advanced(0.5)
    np.testing.assert_allclose(later.position, [0.1, 0.2, 0.0])
    quarter_turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(quat_to_matrix(later.quaternion), quarter_turn, atol=1e-12)
    np.testing.assert_allclose(c.position, [0.1, 0.0, 0.0])  # the original is left as it was


def test_a_failed_step_is_redone_as_two_half_steps(cloth_template, sim_params):
    params = dataclasses.replace(cloth_params(sim_params), max_subdivisions=1)
    solver = ClothSolver(cloth_template.vertices, cloth_template.faces, cloth_template.edges, cloth_template.mass,
                         params)
    half = ClothSolver(cloth_template.vertices, cloth_template.faces, cloth_template.edges, cloth_template.mass,
                       dataclasses.replace(params, dt_s=0.5 * params.dt_s, max_subdivisions=0))
    box = Collider("box", np.array([0.0, 0.0, -0.02]), half_size=np.array([0.6, 0.4, 0.02]),
                   linear_velocity=np.array([0.05, 0.0, 0.0]))
    x, v = _flat(cloth_template, 2e-3), np.zeros((cloth_template.n_vertices, 3))
    pinned, target = np.array([0]), x[[0]] + [0.0, 0.0, 0.03]
    solver._failed = lambda y, _: y is not start  # only the whole step fails; its halves are checked as usual
    start = x.copy()
    x1, v1, wrenches = solver.step(start, v.copy(), [box], pinned, target)
    xm, vm, w1 = half.step(x.copy(), v.copy(), [box], pinned, 0.5 * (x[[0]] + target))
    x2, v2, w2 = half.step(xm, vm, [box.advanced(0.5 * params.dt_s)], pinned, target)
    assert solver.last_subdivisions == 1
    np.testing.assert_allclose(x1, x2)
    np.testing.assert_allclose(v1, v2)
    np.testing.assert_allclose(x1[0], target[0])
    np.testing.assert_allclose(wrenches[0][0], 0.5 * (w1[0][0] + w2[0][0]))  # the step's mean force
    assert wrenches[0][0][2] > 0  # what the cloth receives: the table holds it up


def test_a_step_from_a_state_that_already_fails_is_not_halved(cloth_template, sim_params):
    solver = ClothSolver(cloth_template.vertices, cloth_template.faces, cloth_template.edges, cloth_template.mass,
                         cloth_params(sim_params))
    x, v = _flat(cloth_template, 2e-3), np.zeros((cloth_template.n_vertices, 3))
    far = x[[0]] + [0.5, 0.0, 0.0]  # a pinned corner half a metre out: no step size lets the cloth follow
    assert solver.params.max_subdivisions > 0
    x1, v1, _ = solver.step(x, v, [], np.array([0]), 0.5 * (x[[0]] + far))
    assert solver.last_subdivisions > 0 and solver._failed(x1, [])  # this step caused the failure: halved
    x2, _, _ = solver.step(x1, v1, [], np.array([0]), far)
    assert solver.last_subdivisions == 0 and solver._failed(x2, [])  # this one inherited it: taken whole
    np.testing.assert_allclose(x2[0], far[0])

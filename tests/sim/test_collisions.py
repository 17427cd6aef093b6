"""Self-collision, friction and contact-force invariants: the guarantees of issue 13.

Every test checks the edge-triangle crossing count (`uniclothdiff.sim.intersection`) or a
force against its analytical value; none of them can pass with the cloth passing through itself.
"""
import dataclasses

import numpy as np
import pytest
from assets.shirt_mesh import write_worn_tshirt_obj

from uniclothdiff.assets import build_template
from uniclothdiff.assets.garments import square_cloth
from uniclothdiff.config import MeshSpec
from uniclothdiff.sim.cloth import ClothSolver
from uniclothdiff.sim.colliders import Collider, quat_to_matrix
from uniclothdiff.sim.episodes import rejection_reason
from uniclothdiff.sim.intersection import crossings, crossings_per_frame
from uniclothdiff.sim.mesh_operators import triangle_areas
from uniclothdiff.sim.rigid import ObstacleSpec
from uniclothdiff.sim.scene import ClothScene, cloth_params

TABLE = Collider("box", np.array([0.0, 0.0, -0.02]), half_size=np.array([0.6, 0.4, 0.02]))


def _edges(faces):
    return np.unique(np.sort(np.r_[faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1), axis=0)


def _sheets(*sheets, density_kg_m2=0.1):
    """One mesh made of several separate sheets [(vertices, faces)]: vertices, faces, edges, masses."""
    v, f, n = [], [], 0
    for vs, fs in sheets:
        v.append(vs)
        f.append(fs + n)
        n += len(vs)
    v, f = np.concatenate(v).astype(np.float64), np.concatenate(f)
    mass = np.zeros(len(v))
    for k in range(3):
        np.add.at(mass, f[:, k], triangle_areas(v, f) / 3 * density_kg_m2)
    return v, f, _edges(f), mass


def _solver(v, f, e, mass, sim, **changes):
    return ClothSolver(v, f, e, mass, dataclasses.replace(cloth_params(sim), **changes))


def _tilt(points, angle_deg):
    a = np.deg2rad(angle_deg)
    return points @ np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])


# -- the intersection check ---------------------------------------------------------------------
def test_the_crossing_count_sees_an_edge_through_a_triangle_and_nothing_else():
    faces = np.array([[0, 1, 2]])
    tri = np.array([[-1.0, -1, 0], [1, -1, 0], [0, 1, 0]])
    through = np.r_[tri, [[0.0, 0, -0.5], [0.0, 0, 0.5]]]
    beside = np.r_[tri, [[3.0, 0, -0.5], [3.0, 0, 0.5]]]
    edges = np.array([[3, 4]])
    assert crossings(through, faces, edges) == 1
    assert crossings(beside, faces, edges) == 0
    # An edge that shares a vertex with the triangle is its neighbour, never a crossing.
    assert crossings(through, faces, np.array([[0, 4]])) == 0


def test_a_state_with_a_sheet_through_another_is_rejected(sim_params):
    flat_v, flat_f = square_cloth(6, 0.1)
    wall_v, wall_f = square_cloth(4, 0.06)
    wall_v = wall_v[:, [0, 2, 1]] + [0.005, 0.003, 0.0]  # vertical, centred on the flat sheet: it pierces it
    V, F, E, mass = _sheets((flat_v + [0, 0, 0.05], flat_f), (wall_v + [0, 0, 0.05], wall_f))
    scene = ClothScene(_solver(V, F, E, mass, sim_params), V + 0.0)
    assert crossings(scene.x, F, E) > 0
    assert rejection_reason(scene, sim_params.max_strain).startswith("self-intersecting")
    scene.x = np.concatenate([flat_v + [0, 0, 0.05], wall_v + [0, 0, 0.09]])  # lifted clear
    assert rejection_reason(scene, sim_params.max_strain) is None


def test_a_state_that_crosses_only_once_rounded_to_float32_as_saved_is_rejected(sim_params):
    # A tilted triangle with float32-exact corners, and a vertical sheet whose lowest vertex is a few
    # tenths of a nanometre above its plane: clear in float64, through it once rounded to float32.
    tri = np.array([[-0.05, -0.05, 0.05], [0.05, -0.05, 0.05], [0.0, 0.05, 0.04]], dtype=np.float32)
    xy = np.array([0.0, -0.025])
    u = (xy[1] - tri[0, 1]) / (tri[2, 1] - tri[0, 1])  # barycentric weight of the third corner
    plane = (1 - u) * float(tri[0, 2]) + u * float(tri[2, 2])
    below = float(np.float32(plane))
    below = below if below < plane else float(np.nextafter(np.float32(plane), np.float32(0)))
    z = plane + 0.25 * (plane - below)  # above the plane, and nearer to `below` than to the next float32 up
    assert np.float32(z) == np.float32(below)
    wall = np.array([[xy[0], xy[1], z], [xy[0] - 0.01, xy[1], z + 0.02], [xy[0] + 0.01, xy[1], z + 0.02]])
    V, F, E, mass = _sheets((tri.astype(np.float64), np.array([[0, 1, 2]])), (wall, np.array([[0, 1, 2]])))
    scene = ClothScene(_solver(V, F, E, mass, sim_params), V + 0.0)
    assert crossings(scene.x, F, E) == 0 and crossings(scene.x.astype(np.float32), F, E) > 0
    assert rejection_reason(scene, sim_params.max_strain).startswith("self-intersecting")


# -- self-collision ------------------------------------------------------------------------------
def test_two_layers_offset_by_half_a_cell_pressed_together_stay_apart(sim_params):
    v, f = square_cloth(11, 0.2)
    cell = 0.2 / 10
    top = v + [cell / 2, cell / 2, 0.012]
    V, F, E, mass = _sheets((v, f), (top, f))
    solver = _solver(V, F, E, mass, sim_params)
    x, vel = V + [0, 0, 1e-3], np.zeros_like(V)
    thickness = sim_params.collision_thickness_m
    half = np.array([0.3, 0.3, 0.01])
    lowest = 1.5 * thickness
    for k in range(60):  # a plate comes down onto the stack, to 1.5 thicknesses above the table
        z = max(0.03 - k * 0.001, lowest)
        plate = Collider("box", np.array([0, 0, z + half[2]]), half_size=half,
                         linear_velocity=np.array([0, 0, -0.05 if z > lowest else 0.0]))
        x, vel, _ = solver.step(x, vel, [TABLE, plate])
        assert crossings(x, F, E) == 0, f"a layer passed through the other at step {k}"
    bottom, upper = x[:len(v)], x[len(v):]
    over = (np.abs(top[:, 0]) < 0.09) & (np.abs(top[:, 1]) < 0.09)  # top vertices that lie over the bottom sheet
    assert upper[over, 2].max() < lowest + 1e-3, "the plate pressed the stack"
    assert (upper[over, 2] - bottom[:, 2].max()).min() > 0.5 * thickness


@pytest.mark.parametrize("garment", ["cloth", "tshirt"])
def test_a_fast_pair_fold_has_no_crossing_in_any_frame(garment, cloth_template, tshirt_template, sim_params):
    template = cloth_template if garment == "cloth" else tshirt_template
    solver = ClothSolver(template.vertices, template.faces, template.edges, template.mass, cloth_params(sim_params))
    scene = ClothScene(solver, template.vertices + [0, 0, 1e-3])
    x = scene.x
    corner, opposite = int(np.argmin(x[:, 0] + x[:, 1])), int(np.argmax(x[:, 0] + x[:, 1]))
    goal = x[opposite] + [0, 0, 0.02]
    speed = 0.5
    steps = int(np.ceil(np.linalg.norm(goal - x[corner]) / speed / sim_params.dt_s))
    frames = []
    scene.grasp(corner)
    start = scene.ee_position
    for k in range(1, steps + 1):
        s = k / steps
        scene.step(start + (goal - start) * s + [0, 0, 0.1 * np.sin(np.pi * s)])
        frames.append(scene.x.copy())
    scene.release()
    for _ in range(25):
        scene.step()
        frames.append(scene.x.copy())
    assert crossings_per_frame(frames, template.faces, template.edges).max() == 0
    assert np.linalg.norm(scene.x[corner] - x[opposite]) < 0.08, "the corner was carried over"
    assert solver.edge_strain(scene.x).max() < sim_params.max_strain


def test_a_crumpling_drop_of_an_imported_worn_tshirt_has_no_crossing(tmp_path, sim_params):
    path = write_worn_tshirt_obj(tmp_path / "worn_tshirt.obj")
    t = build_template("worn", MeshSpec(kind="mesh", path=str(path), target_vertices=600, scale=1.0, resample="remesh"), 16, 200.0, 1e-3, 0)
    assert crossings(t.vertices, t.faces, t.edges) == 0
    solver = ClothSolver(t.vertices, t.faces, t.edges, t.mass, cloth_params(sim_params))
    # Turned onto its back (tilted 75 degrees about x) and 5 cm up: it lands, and the tubes of the
    # torso and sleeves flatten and fold onto themselves.
    a = np.deg2rad(75.0)
    rot_x = np.array([[1, 0, 0], [0, np.cos(a), np.sin(a)], [0, -np.sin(a), np.cos(a)]])
    x = (t.vertices.astype(np.float64) - t.vertices.mean(axis=0)) @ rot_x
    x[:, 2] += 0.05 - x[:, 2].min()
    scene = ClothScene(solver, x)
    frames = []
    for _ in range(200):
        scene.step()
        frames.append(scene.x)
    assert crossings_per_frame(frames, t.faces, t.edges).max() == 0
    assert scene.x[:, 2].max() < 0.5 * (x[:, 2].max()), "it collapsed"
    assert scene.world.colliders()[0].signed_distance(scene.x)[0].min() > -1e-3


# -- friction --------------------------------------------------------------------------------------
@pytest.mark.parametrize("mu, moves", [(0.5, False), (0.05, True)])
def test_a_flap_on_cloth_on_a_20_degree_slope_sticks_or_slides_by_the_cloth_friction(sim_params, mu, moves):
    base_v, base_f = square_cloth(16, 0.3)
    flap_v, flap_f = square_cloth(6, 0.08)
    flap_v = flap_v + [0.07, 0.005, 0.0045]  # up the slope (+x), so a sliding flap stays on the base
    V, F, E, mass = _sheets((base_v, base_f), (flap_v, flap_f))
    solver = _solver(V, F, E, mass, sim_params, self_friction=mu, friction=0.8)
    angle = 20.0
    q = np.array([np.cos(np.deg2rad(angle) / 2), 0, np.sin(np.deg2rad(angle) / 2), 0])
    slope = Collider("box", np.array([0, 0, -0.05]), q, half_size=np.array([1.0, 1.0, 0.05]))
    x = _tilt(V + [0, 0, 1e-3], angle)
    vel = np.zeros_like(x)
    n_base = len(base_v)
    for _ in range(5):  # land
        x, vel, _ = solver.step(x, vel, [slope])
    start = x.copy()
    for _ in range(40):
        x, vel, _ = solver.step(x, vel, [slope])
    base_moved = np.linalg.norm(x[:n_base].mean(axis=0) - start[:n_base].mean(axis=0))
    flap_moved = np.linalg.norm((x[n_base:] - start[n_base:]).mean(axis=0))
    assert base_moved < 0.005, "the base cloth sticks to the slope (mu 0.8 > tan 20 deg)"
    assert crossings(x, F, E) == 0
    # Sliding at mu = 0.05 accelerates at g (sin 20 - 0.05 cos 20) = 2.9 m/s^2: over 0.8 s, 0.9 m (or off
    # the base); sticking at mu = 0.5 leaves a creep of a few mm (static friction from zero each step).
    if moves:
        assert flap_moved > 0.05, f"tan 20 deg = 0.36 > {mu}: the flap slides ({flap_moved:.4f} m)"
    else:
        assert flap_moved < 0.01, f"tan 20 deg = 0.36 < {mu}: the flap sticks ({flap_moved:.4f} m)"


# -- contact forces --------------------------------------------------------------------------------
def test_the_normal_force_under_a_concentrated_load_on_a_box_edge_matches_the_load(sim_params):
    v, f = square_cloth(9, 0.08)
    V, F, E, mass = _sheets((v, f))
    edge_vertex = int(np.argmin(np.abs(V[:, 0] - V[:, 0].max()) + np.abs(V[:, 1])))  # middle of the +x side
    load_kg = 0.05
    mass[edge_vertex] += load_kg
    # Converged contact: iterate to a tight residual (the study's 12 iterations leave part of the load
    # to the final projection, whose impulse the rigid body still receives: the total is right either way).
    solver = _solver(V, F, E, mass, sim_params, pd_max_iterations=100, pd_tolerance_m=1e-5)
    box = Collider("box", np.array([V[edge_vertex, 0] - 0.1 + 1e-3, 0.0, 0.05]), half_size=np.array([0.1, 0.1, 0.05]))
    x, vel = V + [0, 0, 0.1 + 1e-3], np.zeros_like(V)
    for _ in range(40):
        x, vel, wrenches = solver.step(x, vel, [box])
    g = -sim_params.gravity_m_s2
    assert abs(wrenches[0][0][2] - mass.sum() * g) < 0.05 * load_kg * g, "the box carries the whole weight"
    contacts = solver.last_contacts[0]
    under_load = contacts.forces()[np.flatnonzero(contacts.idx == edge_vertex)[0], 2]
    assert abs(under_load - mass[edge_vertex] * g) < 0.05 * load_kg * g, (under_load, mass[edge_vertex] * g)


def test_a_cloth_dragged_over_a_free_box_tips_it_towards_the_pull(sim_params):
    sim = sim_params.model_copy(update={"obstacle_probability": 0.0})
    box = ObstacleSpec(position=(0.0, 0.0, 0.08), half_size=(0.03, 0.2, 0.08), density_kg_m3=20.0)
    v, f = square_cloth(9, 0.24)
    V, F, E, mass = _sheets((v, f), density_kg_m2=1.0)
    solver = _solver(V, F, E, mass, sim)
    x = V + [0.0, 0.0, 0.16 + 2e-3]  # draped over the top of the box (it hangs down both sides)
    scene = ClothScene(solver, x, obstacles=[box])
    scene.settle(0.3)
    grip = int(np.argmin(scene.x[:, 0] - 1e-3 * np.abs(scene.x[:, 1])))
    scene.grasp(grip)
    for _ in range(2):  # pull the -x side down and away: the cloth drags the box's top towards -x
        scene.move([-0.02, 0.0, -0.015], 3)
    up = quat_to_matrix(scene.world.obstacles[0].get_pose().q)[:, 2]
    # Its up axis leans towards the pull: it tips about its -x bottom edge (a force at its centre, without
    # the torque about it, would slide it instead).
    assert up[0] < -np.sin(np.deg2rad(10.0)), f"up axis {np.round(up, 3)}"

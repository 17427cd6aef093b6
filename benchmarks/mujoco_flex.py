"""The drop-and-fold scene of benchmarks/sim_speed.py in MuJoCo flex, self-collision on.

Needs the optional `bench` extra (`pip install -e .[bench]`, i.e. mujoco). The model:
- the cloth is a flexcomp grid (dim 2) of the same side, vertex count and total mass as ours,
  with MuJoCo's recommended cloth setup: continuum shell elasticity (young/poisson/thickness,
  elastic2d="both", Rayleigh damping) under the implicit `discrete` integrator and the Newton
  solver. The thickness is the assets' cloth thickness and Young's modulus makes the membrane
  stiffness E t equal to our stretch_stiffness (N/m); the bending rigidity E t^3 / (12 (1 - nu^2))
  is then ~1e-4 N m against our bend_stiffness 1e-3. Matching that too (t = 3.3 mm, see
  shell_material) makes MuJoCo's sharp fold spring back open after the release;
- self-collision on (selfcollide="auto": sweep-and-prune in 2D), contact with a table box of the
  same size as ours, Coulomb friction as in params;
- the gripper is a mocap body tied to corner 0 by a `connect` equality that is switched on at the
  grasp and off at the release (mocap attachments to elastic flexes are not supported);
- the start is ours exactly: the flat grid at 5 cm with z raised by 0.2 x.
"""
from __future__ import annotations

import time

import numpy as np

try:
    import mujoco
except ImportError:  # the bench extra is not installed
    mujoco = None

POISSON = 0.3
# Collision radius of the flex elements: below half the 50x50 grid spacing (6.1 mm), or
# non-adjacent triangles of the flat sheet touch for good (3 mm already does).
RADIUS_M = 0.002
RAYLEIGH_DAMPING_S = 0.01  # units of time; MuJoCo suggests 0.002-0.05 for cloth


def available() -> bool:
    return mujoco is not None


def version() -> str:
    return mujoco.__version__


def timestep_s(sim, res: int) -> float:
    """MuJoCo's time step for the scene: ours (params simulate.dt_s) up to 25x25, half of it above.

    At 50x50 and 0.02 s the released corner (falling ~1 cm a step) passes through the 4 mm thick
    lower layer (MuJoCo has no continuous collision); at 0.01 s it stays on top.
    """
    return float(sim.dt_s) if res <= 25 else float(sim.dt_s) / 2


def shell_material(membrane_n_m: float, bending_n_m: float, poisson: float = POISSON) -> tuple[float, float]:
    """(young Pa, thickness m) with E t = membrane and E t^3 / (12 (1 - nu^2)) = bending."""
    t = float(np.sqrt(12.0 * (1.0 - poisson**2) * bending_n_m / membrane_n_m))
    return membrane_n_m / t, t


def build_model(res: int, side_m: float, mass_kg: float, sim, timestep_s: float, thickness_m: float,
                radius_m: float = RADIUS_M, table_half_size_m=(0.6, 0.4), table_thickness_m: float = 0.04):
    """Compiled MjModel of the scene; the flex's vertex i is grid point (i // res, i % res) in (x, y)."""
    young, thickness = sim.stretch_stiffness / thickness_m, thickness_m
    spacing = side_m / (res - 1)
    hx, hy = table_half_size_m
    hz = table_thickness_m / 2
    mu = sim.friction
    xml = f"""
<mujoco model="drop_and_fold">
  <option timestep="{timestep_s}" gravity="0 0 {sim.gravity_m_s2}" integrator="discrete" solver="Newton"
          tolerance="1e-6"/>
  <worldbody>
    <geom name="table" type="box" size="{hx} {hy} {hz}" pos="0 0 {-hz}" friction="{mu} 0.005 0.0001"/>
    <body name="gripper" mocap="true" pos="0 0 0.5"/>
    <flexcomp name="cloth" type="grid" dim="2" count="{res} {res} 1" spacing="{spacing} {spacing} {spacing}"
              pos="0 0 0.05" mass="{mass_kg}" radius="{radius_m}">
      <elasticity young="{young}" poisson="{POISSON}" thickness="{thickness}" damping="{RAYLEIGH_DAMPING_S}"
                  elastic2d="both"/>
      <contact selfcollide="auto" condim="3" friction="{mu} 0.005 0.0001"/>
    </flexcomp>
  </worldbody>
  <equality>
    <connect name="grasp" body1="gripper" body2="cloth_0" anchor="0 0 0" active="false" solref="0.005 1"/>
  </equality>
</mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def drop_and_fold(res: int, side_m: float, mass_kg: float, sim, timestep_s: float, thickness_m: float,
                  lift_m: float = 0.12) -> dict:
    """Settle 1 s, carry corner 0 onto the opposite corner (+1.6 cm) on a sine arc over 1.5 s, release, settle 1 s.

    Returns simulated and wall seconds and the checks (as ours, taken outside the timing):
    distance of corner 0 to the goal at the release and at the end, and at the end the lowest
    vertex z and the largest |edge strain|.
    """
    m = build_model(res, side_m, mass_kg, sim, timestep_s, thickness_m)
    d = mujoco.MjData(m)
    bodies = m.flex_vertbodyid
    qz = m.jnt_qposadr[m.body_jntadr[bodies] + 2]  # the z slide of each vertex body
    x0 = m.body_pos[bodies]
    d.qpos[qz] = 0.2 * x0[:, 0]  # the tilt of ours: z = 0.05 + 0.2 x
    mujoco.mj_forward(m, d)
    eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "grasp")
    m.eq_data[eq, :6] = 0.0  # gripper origin == vertex 0
    corner, opposite = 0, res * res - 1
    e0, e1 = m.flex_edge[:, 0], m.flex_edge[:, 1]
    length0 = m.flexedge_length0

    def settle(seconds: float):
        for _ in range(int(round(seconds / timestep_s))):
            mujoco.mj_step(m, d)

    t0 = time.perf_counter()
    settle(1.0)
    start = d.flexvert_xpos[corner].copy()
    goal = d.flexvert_xpos[opposite] + [0.0, 0.0, 0.016]
    d.mocap_pos[0] = start
    d.eq_active[eq] = 1
    steps = int(round(1.5 / timestep_s))
    for k in range(1, steps + 1):
        s = k / steps
        p = start + (goal - start) * s
        p[2] += lift_m * np.sin(np.pi * s)
        d.mocap_pos[0] = p
        mujoco.mj_step(m, d)
    at_release = float(np.linalg.norm(d.flexvert_xpos[corner] - goal))
    d.eq_active[eq] = 0
    settle(1.0)
    wall = time.perf_counter() - t0
    x = d.flexvert_xpos
    strain = np.linalg.norm(x[e0] - x[e1], axis=1) / length0 - 1.0
    return {"sim_s": float(d.time), "wall_s": wall, "at_release_m": at_release,
            "final_m": float(np.linalg.norm(x[corner] - goal)), "min_z": float(x[:, 2].min()),
            "max_strain": float(np.abs(strain).max())}

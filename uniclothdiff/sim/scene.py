"""A cloth on the table in a SAPIEN rigid world, grasped and moved by an end effector.

Each time step alternates the two solvers: the cloth takes the rigid bodies' poses and
velocities as boundary conditions, then PhysX takes the cloth's contact forces.
"""
from __future__ import annotations

from dataclasses import fields

import numpy as np

from .cloth import ClothParams, ClothSolver
from .rigid import ObstacleSpec, RigidWorld


def cloth_params(sim) -> ClothParams:
    """ClothParams from the simulate section of the params (its keys of the same names)."""
    return ClothParams(**{f.name: getattr(sim, f.name) for f in fields(ClothParams)})


class ClothScene:
    """Coupled cloth + rigid world with a grasp that pins one vertex (gripper) or a patch (hand)."""

    def __init__(self, solver: ClothSolver, positions, *, table_half_size_m=(0.6, 0.4),
                 obstacles: list[ObstacleSpec] = (), embodiment: str = "gripper", hand_radius_m: float = 0.02):
        self.solver = solver
        self.x = np.array(positions, dtype=np.float64)
        self.v = np.zeros_like(self.x)
        self.world = RigidWorld(solver.params.dt_s, table_half_size_m, obstacles, solver.params.friction)
        self.embodiment = embodiment
        self.hand_radius_m = hand_radius_m
        self.grasped: np.ndarray | None = None
        self.grasp_vertex: int = -1  # the vertex the end effector closed on (-1: open)
        self._offsets = None
        self.time_s = 0.0
        self.steps_taken = 0
        self.steps_halved = 0  # time steps the solver redid as half steps (ClothSolver.step)
        self.warm: dict = {}  # contact forces carried from one step to the next

    @property
    def ee_position(self) -> np.ndarray:
        return self.world.end_effector_position()

    def grasp(self, vertex: int) -> None:
        """Close the end effector on a vertex (and, for a hand, every vertex within the hand radius)."""
        centre = self.x[vertex].copy()
        if self.embodiment == "hand":
            idx = np.flatnonzero(np.linalg.norm(self.x - centre, axis=1) <= self.hand_radius_m)
        else:
            idx = np.array([vertex])
        self.grasped = idx.astype(np.int64)
        self.grasp_vertex = int(vertex)
        self._offsets = self.x[self.grasped] - centre
        self.world.place_end_effector(centre)

    def release(self) -> None:
        """Open the end effector: grasped vertices fall freely from now on."""
        self.grasped = None
        self.grasp_vertex = -1
        self._offsets = None

    def step(self, ee_target=None) -> None:
        """One coupled time step; the end effector reaches ee_target (m) at its end."""
        if ee_target is None:
            ee_target = self.ee_position
        self.world.move_end_effector(ee_target)
        targets = None if self.grasped is None else np.asarray(ee_target) + self._offsets
        colliders = self.world.colliders()
        self.x, self.v, wrenches = self.solver.step(self.x, self.v, colliders, self.grasped, targets,
                                                     self.warm if self.solver.params.warm_start else None)
        self.world.apply_cloth_forces(wrenches)
        self.world.step()
        self.time_s += self.solver.params.dt_s
        self.steps_taken += 1
        self.steps_halved += self.solver.last_subdivisions > 0

    def move(self, displacement_m, substeps: int) -> None:
        """Move the end effector by a displacement in a straight line over substeps time steps."""
        start = self.ee_position
        d = np.asarray(displacement_m, dtype=np.float64)
        for k in range(1, substeps + 1):
            self.step(start + d * (k / substeps))

    def carry(self, vertex: int, goal, steps: int, lift_m: float = 0.12) -> None:
        """Grasp a vertex, carry it to goal (m) along a sine arc of height lift_m over steps time steps, release.

        The scripted fold (corner onto corner) of tests, benchmarks and goal making.
        """
        self.grasp(vertex)
        start, goal = self.ee_position, np.asarray(goal, dtype=np.float64)
        for k in range(1, steps + 1):
            s = k / steps
            p = start + (goal - start) * s
            p[2] += lift_m * np.sin(np.pi * s)
            self.step(p)
        self.release()

    def apply_action(self, grasp_vertex: int, displacement_m, substeps: int) -> None:
        """One action of an episode: (re)grasp or release as the grasp index says, then move.

        A vertex index closes an open end effector on that vertex (a closed one stays on its
        vertex); -1 opens it.
        """
        if grasp_vertex >= 0 and self.grasped is None:
            self.grasp(int(grasp_vertex))
        elif grasp_vertex < 0 and self.grasped is not None:
            self.release()
        self.move(displacement_m, substeps)

    def settle(self, seconds: float, rest_speed_m_s: float | None = None) -> None:
        """Let the cloth come to rest with the end effector where it is, for at most `seconds`; with
        rest_speed_m_s, stop as soon as no vertex moves faster than that for 0.1 s."""
        still = 0
        for _ in range(int(round(seconds / self.solver.params.dt_s))):
            self.step()
            if rest_speed_m_s is not None:
                still = still + 1 if float(np.abs(self.v).max()) < rest_speed_m_s else 0
                if still * self.solver.params.dt_s >= 0.1 - 1e-9:
                    break

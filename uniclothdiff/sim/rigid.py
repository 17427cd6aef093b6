"""The rigid world in SAPIEN (PhysX CPU): table, kinematic end effector, dynamic obstacles.

No renderer is created; the scene is physics only. The cloth sees every rigid body as
a Collider (pose and velocity at the start of a step); PhysX receives the cloth's
contact forces on the obstacles before it steps.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .colliders import Collider

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # sapien warns about Vulkan, which physics does not need
    import sapien


@dataclass(frozen=True)
class ObstacleSpec:
    """A box resting on the table (position of its centre, half extents, density kg/m^3)."""

    position: tuple[float, float, float]
    half_size: tuple[float, float, float]
    yaw_rad: float = 0.0
    density_kg_m3: float = 500.0


def _quat_yaw(yaw: float) -> list[float]:
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]


class RigidWorld:
    """SAPIEN PhysX scene stepped in lock-step with the cloth."""

    TABLE_THICKNESS_M = 0.04

    def __init__(self, dt_s: float, table_half_size_m=(0.6, 0.4), obstacles=(), friction: float = 0.5):
        self.scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
        self.scene.set_timestep(dt_s)
        material = sapien.physx.PhysxMaterial(friction, friction, 0.0)
        hz = self.TABLE_THICKNESS_M / 2
        self.table_half = np.array([table_half_size_m[0], table_half_size_m[1], hz])
        b = self.scene.create_actor_builder()
        b.add_box_collision(half_size=self.table_half.tolist(), material=material)
        self.table = b.build_static(name="table")
        self.table.set_pose(sapien.Pose([0, 0, -hz]))

        b = self.scene.create_actor_builder()
        b.add_sphere_collision(radius=0.005)
        self.end_effector = b.build_kinematic(name="end_effector")
        self.end_effector.set_pose(sapien.Pose([0, 0, 0.5]))
        self._ee_body = self.end_effector.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)

        self.obstacles, self._bodies, self._half = [], [], []
        for k, spec in enumerate(obstacles):
            b = self.scene.create_actor_builder()
            b.add_box_collision(half_size=list(spec.half_size), material=material, density=spec.density_kg_m3)
            actor = b.build(name=f"obstacle{k}")
            actor.set_pose(sapien.Pose(list(spec.position), _quat_yaw(spec.yaw_rad)))
            self.obstacles.append(actor)
            self._bodies.append(actor.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent))
            self._half.append(np.asarray(spec.half_size, dtype=np.float64))

    def move_end_effector(self, position) -> None:
        """Drive the kinematic end effector to a position by the end of the next step."""
        self._ee_body.set_kinematic_target(sapien.Pose(np.asarray(position, dtype=np.float64).tolist()))

    def place_end_effector(self, position) -> None:
        """Teleport the end effector (when a grasp closes on a vertex)."""
        pose = sapien.Pose(np.asarray(position, dtype=np.float64).tolist())
        self.end_effector.set_pose(pose)
        self._ee_body.set_kinematic_target(pose)

    def end_effector_position(self) -> np.ndarray:
        return np.asarray(self.end_effector.get_pose().p, dtype=np.float64)

    def colliders(self) -> list[Collider]:
        """Table and obstacles as cloth colliders, with current poses and velocities."""
        out = [Collider("box", np.array([0.0, 0.0, -self.table_half[2]]), half_size=self.table_half)]
        for actor, body, half in zip(self.obstacles, self._bodies, self._half):
            pose = actor.get_pose()
            out.append(Collider("box", np.asarray(pose.p, dtype=np.float64), np.asarray(pose.q, dtype=np.float64),
                                half_size=half, linear_velocity=np.asarray(body.get_linear_velocity()),
                                angular_velocity=np.asarray(body.get_angular_velocity())))
        return out

    def apply_cloth_forces(self, wrenches_on_cloth) -> None:
        """Apply the reaction of the cloth's contact wrenches (force, torque about the body's centre;
        one per collider, table first) to the obstacles."""
        for body, (f, tau) in zip(self._bodies, list(wrenches_on_cloth)[1:]):
            if np.any(f) or np.any(tau):
                body.add_force_torque(-np.asarray(f, dtype=np.float64), -np.asarray(tau, dtype=np.float64))

    def step(self) -> None:
        self.scene.step()

    def geometry(self) -> np.ndarray:
        """Rigid scene geometry as (K, 11) rows of Collider.as_array (table first)."""
        return np.stack([c.as_array() for c in self.colliders()])

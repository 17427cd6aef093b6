"""Rigid shapes the cloth collides with (table, obstacles), and their contact forces.

Each step a collider linearises its surface at the start-of-step positions of the
nodes that could reach it, then a projected Jacobi update (Ly et al. 2020) finds
per-node forces that satisfy non-penetration and Coulomb friction.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import kernels


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


@dataclass
class Collider:
    """A box (half extents) or sphere (radius) with a pose and rigid velocity."""

    kind: str  # "box" | "sphere"
    position: np.ndarray
    quaternion: np.ndarray = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))
    half_size: np.ndarray | None = None
    radius: float = 0.0
    linear_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def signed_distance(self, x: np.ndarray):
        """Signed distance (m), outward normal and closest surface point for each row of x."""
        pos = np.asarray(self.position, dtype=np.float64)
        if self.kind == "sphere":
            d = x - pos
            r = np.linalg.norm(d, axis=1, keepdims=True)
            n = d / np.maximum(r, 1e-12)
            return r[:, 0] - self.radius, n, pos + n * self.radius
        return kernels.box_signed_distance(np.ascontiguousarray(x, dtype=np.float64), pos,
                                           quat_to_matrix(self.quaternion),
                                           np.asarray(self.half_size, dtype=np.float64))

    def point_velocity(self, points: np.ndarray) -> np.ndarray:
        """Rigid velocity (m/s) of the collider at world points."""
        r = points - np.asarray(self.position, dtype=np.float64)
        return np.asarray(self.linear_velocity) + np.cross(np.asarray(self.angular_velocity), r)

    def advanced(self, t_s: float) -> "Collider":
        """The collider moved on by its rigid velocity for t_s seconds."""
        w = np.asarray(self.angular_velocity, dtype=np.float64)
        angle = float(np.linalg.norm(w)) * t_s
        q = np.asarray(self.quaternion, dtype=np.float64)
        if angle > 0:
            axis = w / np.linalg.norm(w)
            r = np.r_[np.cos(0.5 * angle), np.sin(0.5 * angle) * axis]  # r (x) q: turned in the world frame
            q = np.array([r[0] * q[0] - r[1:] @ q[1:], *(r[0] * q[1:] + q[0] * r[1:] + np.cross(r[1:], q[1:]))])
        return replace(self, position=np.asarray(self.position, dtype=np.float64) + t_s * np.asarray(self.linear_velocity),
                       quaternion=q)

    def detect(self, x0: np.ndarray, slack_m: float, dt_s: float, held=None) -> "Contacts":
        """Nodes that may touch this collider during the step, with their linearised surface.

        Nodes the end effector holds (held) are left out: their position is prescribed, so a
        contact on them could only build up force without moving them."""
        phi, n, c = self.signed_distance(x0)
        near = phi < slack_m
        if held is not None and len(held):
            near[np.asarray(held)] = False
        idx = np.flatnonzero(near)
        return Contacts(idx, n[idx], c[idx], self.point_velocity(c[idx]), dt_s, len(x0))

    def as_array(self) -> np.ndarray:
        """Geometry as 11 floats: kind (0 box, 1 sphere), position, quaternion, half size or radius."""
        size = np.asarray(self.half_size) if self.kind == "box" else np.array([self.radius, 0, 0])
        return np.r_[0.0 if self.kind == "box" else 1.0, self.position, self.quaternion, size].astype(np.float64)

    @staticmethod
    def from_array(a) -> "Collider":
        """Inverse of as_array."""
        a = np.asarray(a, dtype=np.float64)
        if a[0] == 0:
            return Collider("box", a[1:4], a[4:8], half_size=a[8:11])
        return Collider("sphere", a[1:4], a[4:8], radius=float(a[8]))


class Contacts:
    """Contact forces between the cloth nodes idx and one collider during one step."""

    def __init__(self, idx, normals, points, surface_velocity, dt_s, n_vertices):
        self.idx, self.vs, self.dt_s = idx, surface_velocity, dt_s
        self.points = points
        self.surface = np.ascontiguousarray(points + surface_velocity * dt_s)  # surface at the end of the step
        self.slide = np.ascontiguousarray(surface_velocity * dt_s)
        self.n = np.ascontiguousarray(normals)
        self.n_vertices = n_vertices
        self.lam = np.zeros(len(idx))
        self.tangential = np.zeros((len(idx), 3))
        self.impulse = np.zeros((len(idx), 3))  # force equivalent of the final position projection

    def warm_start(self, state) -> None:
        """Start from the forces the same nodes carried at the end of the previous step."""
        if state is None or len(self.idx) == 0 or len(state[0]) == 0:
            return
        idx, lam, tangential = state
        pos = np.searchsorted(idx, self.idx)
        pos = np.minimum(pos, len(idx) - 1)
        same = idx[pos] == self.idx
        self.lam[same] = lam[pos[same]]
        self.tangential[same] = tangential[pos[same]]

    def state(self):
        """(sorted node ids, normal forces, friction forces) for the next step's warm start.

        The normal force includes what the final projection had to add, so a resting cloth
        starts the next step from the force that holds it."""
        order = np.argsort(self.idx)
        lam = self.lam + np.einsum("ij,ij->i", self.impulse, self.n)
        return self.idx[order], lam[order], self.tangential[order]

    def apply(self, force) -> None:
        """Add the current forces to force (V,3)."""
        if len(self.idx):
            force[self.idx] += self.lam[:, None] * self.n + self.tangential  # node ids are unique

    def load(self, x, out) -> None:
        """Count the active or penetrating contacts of each node into out (V,)."""
        if len(self.idx):
            gap = np.einsum("ij,ij->i", x[self.idx] - self.surface, self.n)
            out[self.idx[(self.lam > 0) | (gap < 0)]] += 1.0  # node ids are unique

    def update(self, x, x0, compliance, friction, force) -> float:
        """One projected Jacobi update of normal and friction forces, added to force (V,3).

        Returns the deepest penetration at x (m)."""
        if len(self.idx) == 0:
            return 0.0
        return kernels.contact_update(x, x0, self.idx, self.n, self.surface, self.slide, compliance, friction,
                                      self.lam, self.tangential, force)

    def project(self, x, mass_h2=None):
        """Move any node still inside the collider back onto its surface (in place).

        With mass_h2 (m / h^2 per node), the projection's momentum change is kept as a force."""
        if len(self.idx) == 0:
            return
        gap = np.einsum("ij,ij->i", x[self.idx] - self.surface, self.n)
        inside = gap < 0
        push = -gap[inside, None] * self.n[inside]
        x[self.idx[inside]] += push
        if mass_h2 is not None:
            self.impulse[inside] += mass_h2[self.idx[inside], None] * push

    def forces(self) -> np.ndarray:
        """Force (N) on each contact node from the collider: normal, friction and projection."""
        return self.lam[:, None] * self.n + self.tangential + self.impulse

    def total_force(self) -> np.ndarray:
        """Total force (N) the collider exerts on the cloth."""
        return self.forces().sum(axis=0) if len(self.idx) else np.zeros(3)

    def wrench(self, centre) -> tuple[np.ndarray, np.ndarray]:
        """Total force (N) and torque about centre (N m) the collider exerts on the cloth."""
        if len(self.idx) == 0:
            return np.zeros(3), np.zeros(3)
        f = self.forces()
        return f.sum(axis=0), np.cross(self.points - np.asarray(centre), f).sum(axis=0)

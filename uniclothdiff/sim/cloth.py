"""Projective-dynamics cloth (Bouaziz et al. 2014) with contact forces that keep the factorisation.

Implicit Euler is solved by local/global iterations. The global matrix
    A = M / h^2 + sum_e w_e S_e^T S_e + L^T W_b L
never changes for a mesh, so it is factorised once. Everything that changes from
step to step (grasp pins, table and obstacle contact with Coulomb friction,
self-collision) enters as forces on the right-hand side:
- pins are exact: the k x k block of A^-1 for the pinned vertices is computed once
  per grasp set and turns the free solution into one that meets the targets;
- contacts follow Ly et al. 2020: per-node (or per-pair) forces updated by a
  projected Jacobi step, clamped to the Signorini condition and the Coulomb cone. The
  local stiffness is the mass term m/h^2 (the softest any mode of A can be), so the
  update never overshoots; the diagonal of A diverges when a whole sheet lands at once.
After the iterations a position projection removes any residual penetration, so
no vertex ends a step inside the table or an obstacle.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from . import kernels
from .colliders import Collider
from .self_collision import SelfCollision


@dataclass(frozen=True)
class ClothParams:
    """Physical and numerical parameters of the cloth (SI units)."""

    dt_s: float = 0.02
    pd_iterations: int = 6
    stretch_stiffness: float = 1e3
    bend_stiffness: float = 1e-3
    damping: float = 1e-2
    gravity_m_s2: float = -9.81
    friction: float = 0.5
    collision_margin_m: float = 1e-3
    collision_radius_m: float = 8e-3
    self_collision: bool = True


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of each triangle (m^2)."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def cotangent_laplacian(vertices: np.ndarray, faces: np.ndarray, vertex_area: np.ndarray) -> sp.csr_matrix:
    """Area-normalised cotangent Laplacian: (L x)_i is the mean-curvature normal (1/m)."""
    n = len(vertices)
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, o = faces[:, (k + 1) % 3], faces[:, (k + 2) % 3], faces[:, k]
        u = vertices[i] - vertices[o]
        v = vertices[j] - vertices[o]
        cross = np.linalg.norm(np.cross(u, v), axis=1)
        cot = np.einsum("ij,ij->i", u, v) / np.maximum(cross, 1e-12)
        cot = np.clip(cot, -1e3, 1e3)
        rows += [i, j]
        cols += [j, i]
        vals += [0.5 * cot, 0.5 * cot]
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    offdiag = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    lap = offdiag - sp.diags(np.asarray(offdiag.sum(axis=1)).ravel())
    return (sp.diags(1.0 / np.maximum(vertex_area, 1e-12)) @ lap).tocsr()


def boundary_vertices(faces: np.ndarray) -> np.ndarray:
    """Indices of vertices on boundary edges (edges used by exactly one triangle)."""
    e = np.sort(np.r_[faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    return np.unique(uniq[count == 1])


class ClothSolver:
    """One cloth mesh: factorised PD system plus per-step contact handling."""

    def __init__(self, rest_vertices, faces, edges, mass_kg, params: ClothParams,
                 self_collision_exclusion_m: float | None = None):
        self.params = params
        self.rest = np.asarray(rest_vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.edges = np.asarray(edges, dtype=np.int64)
        self.mass = np.asarray(mass_kg, dtype=np.float64)
        n = len(self.rest)
        h = params.dt_s

        # Stretch: one spring-like PD constraint per edge, weight from membrane stiffness.
        areas = triangle_areas(self.rest, self.faces)
        vertex_area = np.zeros(n)
        for k in range(3):
            np.add.at(vertex_area, self.faces[:, k], areas / 3.0)
        self.vertex_area = vertex_area
        edge_vec = self.rest[self.edges[:, 0]] - self.rest[self.edges[:, 1]]
        self.rest_length = np.linalg.norm(edge_vec, axis=1)
        # Area of the triangles beside each edge: on a regular grid this makes w_e ~ stiffness (N/m).
        face_edges = np.sort(np.r_[self.faces[:, [0, 1]], self.faces[:, [1, 2]], self.faces[:, [2, 0]]], axis=1)
        key = face_edges[:, 0] * n + face_edges[:, 1]
        edge_key = np.minimum(self.edges[:, 0], self.edges[:, 1]) * n + np.maximum(self.edges[:, 0], self.edges[:, 1])
        order = np.argsort(edge_key)
        pos = order[np.searchsorted(edge_key[order], key)]
        edge_area = np.bincount(pos, np.tile(areas, 3), minlength=len(self.edges))
        self.w_stretch = params.stretch_stiffness * edge_area / np.maximum(self.rest_length, 1e-9) ** 2
        e = len(self.edges)
        ar = np.arange(e)
        self.e0 = np.ascontiguousarray(self.edges[:, 0])
        self.e1 = np.ascontiguousarray(self.edges[:, 1])
        self.inv_mass = 1.0 / self.mass
        self.D = sp.csr_matrix((np.r_[np.ones(e), -np.ones(e)], (np.r_[ar, ar], np.r_[self.edges[:, 0], self.edges[:, 1]])),
                               shape=(e, n))
        self.Dt_w = (self.D.T @ sp.diags(self.w_stretch)).tocsr()

        # Bending: keep the magnitude of the rest mean-curvature normal (zero for flat rest shapes).
        self.L = cotangent_laplacian(self.rest, self.faces, vertex_area)
        # Boundary vertices have an in-plane Laplacian even on a flat sheet: bending acts on interior ones.
        interior = np.ones(n, dtype=bool)
        interior[boundary_vertices(self.faces)] = False
        self.w_bend = params.bend_stiffness * vertex_area * interior
        rest_curv = self.L @ self.rest
        self.rest_curvature = np.linalg.norm(rest_curv, axis=1) * interior
        self.curved_rest = bool(np.any(self.rest_curvature > 1e-6))
        self.Lt_w = (self.L.T @ sp.diags(self.w_bend)).tocsr()

        self.M_h2 = self.mass / h**2
        A = sp.diags(self.M_h2) + self.Dt_w @ self.D + self.Lt_w @ self.L
        self.A = A.tocsc()
        # Minimum degree on A + A^T with symmetric pivoting: ~30% less fill than COLAMD on cloth meshes.
        self.lu = splu(self.A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        self._pin_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        exclusion = self_collision_exclusion_m
        if exclusion is None:
            exclusion = max(2.0 * params.collision_radius_m, 1.5 * float(np.mean(self.rest_length)))
        self.self_collision = SelfCollision(self.rest, self.edges, params.collision_radius_m, exclusion) \
            if params.self_collision else None

    # -- pins -------------------------------------------------------------------------------
    def _pin_operator(self, pinned: np.ndarray):
        key = tuple(int(i) for i in pinned)
        if key not in self._pin_cache:
            rhs = np.zeros((len(self.rest), len(pinned)))
            rhs[pinned, np.arange(len(pinned))] = 1.0
            cols = self.lu.solve(rhs)  # V x k columns of A^-1
            block = cols[pinned]  # k x k, symmetric positive definite
            self._pin_cache[key] = (cols, np.linalg.inv(block))
            if len(self._pin_cache) > 64:
                self._pin_cache.pop(next(iter(self._pin_cache)))
        return self._pin_cache[key]

    # -- one implicit Euler step --------------------------------------------------------------
    def step(self, x, v, colliders: list[Collider] = (), pinned=None, pin_targets=None):
        """Advance positions and velocities by one time step.

        Returns (x_new, v_new, contact_forces) where contact_forces[c] is the total force (N)
        the cloth receives from collider c this step.
        """
        p = self.params
        h = p.dt_s
        x0 = x
        y = x + h * (1.0 - p.damping) * v
        y[:, 2] += h * h * p.gravity_m_s2
        b_inertia = self.M_h2[:, None] * y

        # How far a node may travel this step: against a still collider its own motion counts,
        # between two cloth nodes only motion relative to the whole cloth (a falling sheet
        # does not collide with itself).
        motion = y - x0
        slack = float(np.max(np.linalg.norm(motion, axis=1))) + p.collision_margin_m
        rel_slack = float(np.max(np.linalg.norm(motion - motion.mean(axis=0), axis=1))) + p.collision_margin_m
        contacts = [c.detect(x0, slack, h) for c in colliders]
        pairs = self.self_collision.detect(x0, rel_slack) if self.self_collision is not None else None

        pin_cols = pin_inv = None
        if pinned is not None and len(pinned):
            pinned = np.asarray(pinned, dtype=np.int64)
            pin_cols, pin_inv = self._pin_operator(pinned)
            y[pinned] = pin_targets

        xk = y.copy()
        rhs = np.empty_like(xk)
        force = np.zeros_like(xk)
        for _ in range(p.pd_iterations):
            kernels.stretch_rhs(xk, self.e0, self.e1, self.rest_length, self.w_stretch, b_inertia, rhs)
            rhs += force
            if self.curved_rest:
                rhs += self.Lt_w @ self._project_bending(xk)
            xk = self.lu.solve(rhs)
            if pin_cols is not None:
                xk += pin_cols @ (pin_inv @ (pin_targets - xk[pinned]))
            force[:] = 0.0
            for c in contacts:
                c.update(xk, x0, self.M_h2, p.friction, force)
            if pairs is not None:
                pairs.update(xk, self.M_h2, force)

        # Rigid contact has the last word: a pair separation must not push a vertex into the table.
        if pairs is not None:
            pairs.project(xk, self.inv_mass)
        for c in contacts:
            c.project(xk)
        if pin_cols is not None:
            xk[pinned] = pin_targets
        v_new = (xk - x0) / h
        return xk, v_new, [c.total_force() for c in contacts]

    def _project_bending(self, x):
        q = self.L @ x
        mag = np.linalg.norm(q, axis=1, keepdims=True)
        return q * (self.rest_curvature[:, None] / np.maximum(mag, 1e-12))

    def edge_strain(self, x) -> np.ndarray:
        """Relative stretch of every edge (|l| / l0 - 1)."""
        length = np.linalg.norm(self.D @ x, axis=1)
        return length / self.rest_length - 1.0

"""Projective-dynamics cloth (Bouaziz et al. 2014) with converged contact and intersection-free self-collision.

Implicit Euler is solved by local/global iterations. The global matrix
    A = M / h^2 + sum_t w_t G_t G_t^T + L^T W_b L
(triangle strain elements, Laplacian bending) never changes for a mesh, so it is factorised
once. Everything that changes from step to step enters as forces on the right-hand side:
- pins are exact: the k x k block of A^-1 for the pinned vertices is computed once
  per grasp set and turns the free solution into one that meets the targets;
- contacts (table, obstacles, cloth-cloth proximity pairs) follow Ly et al. 2020: per-contact
  forces updated by a projected Jacobi step, clamped to the Signorini condition and the
  Coulomb cone. The local stiffness comes from the prefactored system itself: one solve
  r = A^-1 c with c counting the active contacts of each vertex gives the displacement per
  unit force of each contact when all push together, an upper bound of the true compliance
  (A^-1 is nonnegative), so the update neither overshoots nor crawls: an isolated contact is
  resolved in one iteration. Forces are warm-started from the previous step and the
  iterations stop on a residual (deepest penetration and position change).
After the iterations, a Gauss-Seidel pass limits every triangle's principal stretch
(strain limiting), a position projection removes residual penetration (its impulse is part
of the force handed to the rigid bodies), and continuous collision detection with impact
zones (`self_collision.py`) guarantees that the cloth never passes through itself.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from . import kernels
from .colliders import Collider
from .mesh_operators import boundary_vertices, cotangent_laplacian, triangle_areas, triangle_frames
from .self_collision import SelfCollision


def _rigid_planes(n_vertices: int, contacts) -> tuple:
    """Per-vertex rigid-contact half-spaces (point, outward normal, has one) for kernels.limit_strain; a vertex
    touching two colliders keeps the last one's (the projection after the limiting enforces every one)."""
    point, normal = np.zeros((n_vertices, 3)), np.zeros((n_vertices, 3))
    has = np.zeros(n_vertices, dtype=np.bool_)
    for c in contacts:
        if len(c.idx):
            point[c.idx], normal[c.idx], has[c.idx] = c.surface, c.n, True
    return point, normal, has


@dataclass(frozen=True)
class ClothParams:
    """Physical and numerical parameters of the cloth (SI units): the simulate section's keys of these names
    (sim/config.py documents each; scene.cloth_params copies them), nothing else and no defaults."""

    dt_s: float
    pd_iterations: int  # fewest local/global iterations per step
    pd_max_iterations: int  # most, when contacts have not converged
    pd_tolerance_m: float  # contacts converged: no penetration deeper than this
    stretch_stiffness: float
    bend_stiffness: float
    damping: float
    gravity_m_s2: float
    friction: float  # cloth on rigid bodies
    self_friction: float  # cloth on cloth
    collision_margin_m: float
    collision_thickness_m: float
    max_stretch: float  # strain limit: no triangle stretched more than this
    warm_start: bool  # carry contact forces from step to step (hidden state: see docs)
    self_collision: bool
    max_subdivisions: int  # a step that fails its checks is redone as two half steps, this deep at most


PROJECTION_ROUNDS = 3  # Gauss-Seidel rounds of strain limit, self-collision and rigid contact after the solve
ZONE_ROUNDS = 10       # strain limiting and CCD again after impact zones, at most this often
STRAIN_SWEEPS = 64     # most Gauss-Seidel sweeps of the final strain limiting (it stops once within the limit)


def _inelastic_velocity(x0, x_solved, x_end, h):
    """End-of-step velocities when contact projections moved x_solved to x_end: the velocity without
    them, less its part against their correction (a projected contact neither bounces nor keeps sinking)."""
    v = (x_solved - x0) / h
    d = x_end - x_solved
    dd = np.einsum("ij,ij->i", d, d)
    vd = np.einsum("ij,ij->i", v, d)
    hit = (dd > 0) & (vd < 0)
    v[hit] -= (vd[hit] / dd[hit])[:, None] * d[hit]
    return v


class ClothSolver:
    """One cloth mesh: factorised PD system plus per-step contact handling."""

    def __init__(self, rest_vertices, faces, edges, mass_kg, params: ClothParams):
        self.params = params
        self.rest = np.asarray(rest_vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.edges = np.asarray(edges, dtype=np.int64)
        self.mass = np.asarray(mass_kg, dtype=np.float64)
        n = len(self.rest)
        h = params.dt_s

        areas = triangle_areas(self.rest, self.faces)
        vertex_area = np.zeros(n)
        for k in range(3):
            np.add.at(vertex_area, self.faces[:, k], areas / 3.0)
        self.vertex_area = vertex_area
        self.rest_length = np.linalg.norm(self.rest[self.edges[:, 0]] - self.rest[self.edges[:, 1]], axis=1)
        e = len(self.edges)
        ar = np.arange(e)
        self.D = sp.csr_matrix((np.r_[np.ones(e), -np.ones(e)], (np.r_[ar, ar], np.r_[self.edges[:, 0], self.edges[:, 1]])),
                               shape=(e, n))
        # Stretch: one PD strain constraint per triangle (deformation gradient -> closest rotation),
        # weight = membrane stiffness x area.
        self.Dm, self.G = triangle_frames(self.rest, self.faces)
        self.w_stretch = params.stretch_stiffness * areas
        blocks = self.w_stretch[:, None, None] * (self.G @ self.G.transpose(0, 2, 1))  # (F,3,3)
        rows = np.repeat(self.faces, 3, axis=1).ravel()
        cols = np.tile(self.faces, (1, 3)).ravel()
        K_stretch = sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(n, n))
        self.inv_mass = 1.0 / self.mass

        # Bending: keep the rest mean-curvature normal. Interior vertices keep its magnitude (zero on
        # a flat rest shape); boundary vertices, whose Laplacian has an in-plane part even on a flat
        # sheet, keep the rest vector turned with their one-ring (a best-fit rotation).
        self.L = cotangent_laplacian(self.rest, self.faces, vertex_area)
        self.boundary = boundary_vertices(self.faces)
        self.w_bend = params.bend_stiffness * vertex_area
        rest_curv = self.L @ self.rest
        self.rest_curvature = np.linalg.norm(rest_curv, axis=1)
        self.rest_curvature[self.boundary] = 0.0
        self.rest_curv_boundary = rest_curv[self.boundary]
        ring = sp.csr_matrix((np.ones(2 * e), (np.r_[self.edges[:, 0], self.edges[:, 1]],
                                               np.r_[self.edges[:, 1], self.edges[:, 0]])), shape=(n, n))
        self.ring = ring[self.boundary].tocsr()
        self.has_boundary_bending = bool(len(self.boundary)) and params.bend_stiffness > 0
        self.curved_rest = bool(np.any(self.rest_curvature > 1e-6)) or self.has_boundary_bending
        self.Lt_w = (self.L.T @ sp.diags(self.w_bend)).tocsr()

        self.M_h2 = self.mass / h**2
        A = sp.diags(self.M_h2) + K_stretch + self.Lt_w @ self.L
        self.A = A.tocsc()
        # Minimum degree on A + A^T with symmetric pivoting: ~30% less fill than COLAMD on cloth meshes.
        self.lu = splu(self.A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        self._pin_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self.self_collision = SelfCollision(self.rest, self.faces, self.edges, params.collision_thickness_m) \
            if params.self_collision else None
        self.last_zone_vertices = 0
        self.last_iterations = 0
        self.last_contacts: list = []
        self._half: ClothSolver | None = None
        self.last_subdivisions = 0  # how many half steps the last step took beyond one (0: none)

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
    def step(self, x, v, colliders: list[Collider] = (), pinned=None, pin_targets=None, warm: dict | None = None):
        """Advance positions and velocities by one time step.

        A step whose end state overstretches an edge beyond twice the strain limit or leaves a vertex
        deeper in a collider than the margin is redone as two half steps (the pins moving halfway, the
        colliders moving on by their velocity), at most max_subdivisions deep. A step that starts from a
        state that already fails these checks is taken whole: halving cannot undo a failure the step did
        not cause (a pin dragged where the cloth cannot follow), and would only repeat it 15 times over.

        warm: the contact forces of the previous step of the same cloth (a dict this call reads and
        refills; a scene keeps its own); None starts every contact from zero.
        Returns (x_new, v_new, wrenches) where wrenches[c] = (force, torque about the collider's
        position) is what the cloth receives from collider c this step (N, N m).
        """
        p = self.params
        carried = dict(warm) if warm is not None else None
        out = self._step(x, v, colliders, pinned, pin_targets, warm)
        self.last_subdivisions = 0
        if p.max_subdivisions <= 0 or not self._failed(out[0], colliders) or self._failed(x, colliders):
            return out
        half = self._half_solver()
        if warm is not None:
            warm.clear()
            warm.update(carried)
        h = 0.5 * p.dt_s
        mid = None if pinned is None or not len(pinned) else 0.5 * (x[pinned] + np.asarray(pin_targets))
        xm, vm, w1 = half.step(x, v, colliders, pinned, mid, warm)
        n1 = half.last_subdivisions
        later = [c.advanced(h) for c in colliders]
        x1, v1, w2 = half.step(xm, vm, later, pinned, pin_targets, warm)
        self.last_subdivisions = 1 + n1 + half.last_subdivisions
        for attr in ("last_iterations", "last_contacts", "last_zone_vertices"):
            setattr(self, attr, getattr(half, attr))
        wrenches = []
        for (f1, t1), (f2, t2), c, c2 in zip(w1, w2, colliders, later):  # the second torque is about c2's centre
            shift = np.asarray(c2.position, dtype=np.float64) - np.asarray(c.position)
            wrenches.append((0.5 * (f1 + f2), 0.5 * (t1 + t2 + np.cross(shift, f2))))
        return x1, v1, wrenches

    def _failed(self, x, colliders) -> bool:
        """Whether an end state breaks what a step must keep: strain within twice the limit, no collider
        penetrated deeper than the collision margin."""
        if not np.all(np.isfinite(x)) or self.edge_strain(x).max() > 2.0 * self.params.max_stretch:
            return True
        return any(c.signed_distance(x)[0].min() < -self.params.collision_margin_m for c in colliders)

    def _half_solver(self) -> "ClothSolver":
        if self._half is None:
            p = self.params
            self._half = ClothSolver(self.rest, self.faces, self.edges, self.mass,
                                     replace(p, dt_s=0.5 * p.dt_s, max_subdivisions=p.max_subdivisions - 1))
        return self._half

    def _step(self, x, v, colliders, pinned, pin_targets, warm):
        p = self.params
        h = p.dt_s
        x0 = x
        y = x + h * (1.0 - p.damping) * v
        y[:, 2] += h * h * p.gravity_m_s2
        b_inertia = self.M_h2[:, None] * y

        pin_cols = pin_inv = None
        if pinned is not None and len(pinned):
            pinned = np.asarray(pinned, dtype=np.int64)
            pin_cols, pin_inv = self._pin_operator(pinned)
            y[pinned] = pin_targets

        # Contacts that may act this step: everything the predicted motion (inertia and pin
        # targets) can reach, plus a margin.
        slack = float(np.max(np.linalg.norm(y - x0, axis=1))) + p.collision_margin_m
        contacts = [c.detect(x0, slack, h, pinned) for c in colliders]
        # Self-collision pairs are found after the first solve, which shows where the gripper drags the
        # cloth (with a warm start, also before it, so that the carried forces act from the start).
        pairs = broad = None
        if self.self_collision is not None and warm:
            pairs, broad = self.self_collision.detect(x0, [y], p.collision_margin_m)
        if warm:
            self._warm_start(warm, contacts, pairs)

        xk = y.copy()
        rhs = np.empty_like(xk)
        force = np.zeros_like(xk)
        for c in contacts + ([pairs] if pairs is not None else []):
            c.apply(force)
        compliance = None
        it = 0
        # Boundary bending targets turn with their one-ring; within one step the turn is taken as fixed.
        ring_targets = self._boundary_bending_targets(x0) if self.has_boundary_bending else None
        for it in range(1, p.pd_max_iterations + 1):
            kernels.stretch_rhs(xk, self.faces, self.G, self.w_stretch, b_inertia, rhs)
            rhs += force
            if self.curved_rest:
                rhs += self.Lt_w @ self._project_bending(xk, ring_targets)
            xk = self.lu.solve(rhs)
            if pin_cols is not None:
                xk += pin_cols @ (pin_inv @ (pin_targets - xk[pinned]))
            if it == 1 and self.self_collision is not None:
                carried = pairs.state() if pairs is not None else None
                pairs, broad = self.self_collision.detect(x0, [y, xk], p.collision_margin_m)
                if pairs is not None:
                    pairs.warm_start(carried)
            # The compliance must cover every contact that acts: recompute it when one joins.
            load = self._contact_load(xk, contacts, pairs)
            if compliance is None or (load > covered).any():
                covered = np.maximum(load, covered if compliance is not None else 0.0)
                compliance = self._compliance(covered)
            force[:] = 0.0
            deepest = 0.0
            for c in contacts:
                deepest = max(deepest, c.update(xk, x0, compliance, p.friction, force))
            if pairs is not None:
                deepest = max(deepest, pairs.update(xk, x0, compliance, p.self_friction, force))
            if it >= p.pd_iterations and deepest < p.pd_tolerance_m:
                break
        self.last_iterations = it
        self.last_contacts = contacts  # for diagnostics: per-node forces of each collider this step

        # A Gauss-Seidel position projection of what the forces left (strain limit, self pairs and rigid
        # contact in turn, rigid contact last), then the no-crossing guarantee; pins stay exact.
        inv_mass = self.inv_mass.copy()
        if pin_cols is not None:
            xk[pinned] = pin_targets
            inv_mass[pinned] = 0.0
        pushed = np.zeros_like(xk)  # what contact projections moved (strain limiting is not contact)

        def project_contacts():
            before = xk.copy()
            if pairs is not None:
                pairs.project(xk, inv_mass, self.M_h2, sweeps=2)
            for c in contacts:
                c.project(xk, self.M_h2)
            pushed[:] += xk - before

        no_planes = _rigid_planes(len(xk), [])
        planes = _rigid_planes(len(xk), contacts)  # rigid contacts kept inside the final strain limiting

        for _ in range(PROJECTION_ROUNDS if pairs is not None else 0):
            kernels.limit_strain(xk, self.faces, self.G, self.Dm, inv_mass, p.max_stretch, 2, *no_planes)
            project_contacts()
        kernels.limit_strain(xk, self.faces, self.G, self.Dm, inv_mass, p.max_stretch, STRAIN_SWEEPS, *planes)
        pairs_kept, pairs = pairs, None  # the last round: rigid contact only
        project_contacts()
        pairs = pairs_kept
        if pin_cols is not None:
            xk[pinned] = pin_targets
            pushed[pinned] = 0.0
        v_new = _inelastic_velocity(x0, xk - pushed, xk, h)
        self.last_zone_vertices = 0
        if self.self_collision is not None:
            x_projected = xk
            xk, zone_vertices = self.self_collision.resolve(x0, xk, pinned, broad)
            self.last_zone_vertices = zone_vertices
            for _ in range(ZONE_ROUNDS):  # zones moved rigidly against their neighbours: limit strain again
                if not zone_vertices:
                    break
                kernels.limit_strain(xk, self.faces, self.G, self.Dm, inv_mass, p.max_stretch, STRAIN_SWEEPS, *planes)
                for c in contacts:
                    c.project(xk, self.M_h2)
                xk, zone_vertices = self.self_collision.resolve(x0, xk, pinned, broad)
                self.last_zone_vertices = max(self.last_zone_vertices, zone_vertices)
            zone = np.any(xk != x_projected, axis=1)
            v_new[zone] = (xk[zone] - x0[zone]) / h  # impact zones move as one: their velocity is the zone's
        if warm is not None:
            self._keep_warm(warm, contacts, pairs)
        return xk, v_new, [c.wrench(np.asarray(col.position, dtype=np.float64)) for c, col in zip(contacts, colliders)]

    @staticmethod
    def _contact_load(x, contacts, pairs) -> np.ndarray:
        """How many active or penetrating contacts act on each vertex (stencils by |weight|)."""
        load = np.zeros(len(x))
        for c in contacts:
            c.load(x, load)
        if pairs is not None:
            pairs.load(x, load)
        return load

    def _compliance(self, load) -> np.ndarray:
        """Displacement per unit force at each vertex when every contact of the load pattern pushes at once
        (A^-1 load). A vertex outside the pattern has no contact acting on it yet; should one join, the
        pattern grows and this is recomputed."""
        if not load.any():
            return np.full(len(load), 1e30)
        return np.maximum(self.lu.solve(load), 1e-12)

    @staticmethod
    def _warm_start(warm, contacts, pairs) -> None:
        for k, c in enumerate(contacts):
            c.warm_start(warm.get(("c", k)))
        if pairs is not None:
            pairs.warm_start(warm.get("pairs"))

    @staticmethod
    def _keep_warm(warm, contacts, pairs) -> None:
        warm.clear()
        warm.update({("c", k): c.state() for k, c in enumerate(contacts)})
        if pairs is not None:
            warm["pairs"] = pairs.state()

    def _boundary_bending_targets(self, x):
        return kernels.rotate_ring_vectors(x, self.rest, self.boundary, self.ring.indptr, self.ring.indices,
                                           self.rest_curv_boundary)

    def _project_bending(self, x, ring_targets=None):
        q = self.L @ x
        mag = np.linalg.norm(q, axis=1, keepdims=True)
        target = q * (self.rest_curvature[:, None] / np.maximum(mag, 1e-12))
        if ring_targets is not None:
            target[self.boundary] = ring_targets
        return target

    def edge_strain(self, x) -> np.ndarray:
        """Relative stretch of every edge (|l| / l0 - 1)."""
        length = np.linalg.norm(self.D @ x, axis=1)
        return length / self.rest_length - 1.0

"""Cloth self-collision: proximity forces with friction, then CCD with impact zones.

Two layers of protection, as in Bridson et al. 2002 and Harmon et al. 2008:
1. **Proximity.** Vertex-triangle and edge-edge pairs (sharing no vertex) whose swept boxes
   come within the collision thickness get a repulsion force and Coulomb friction inside the
   projective-dynamics iterations, each on the stencil's closest points and the separating
   direction of the start of the step. This does the physics: layers rest on each other at
   the thickness and do not slide freely.
2. **Guarantee.** After the step, continuous collision detection (`geometry.accd`) tests every
   pair's straight-line motion from the start of the step to its end. Vertices of pairs that
   would come too close are merged into impact zones that move rigidly (Provot 1997); zones
   that still collide fall back to a common translation, and in the end to no motion. A
   start state without crossings thus always gives an end state without crossings.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from . import broad_phase, geometry, kernels


NEIGHBOUR_THICKNESS = 0.25  # share of the thickness kept by stencils of one-ring neighbours
NEIGHBOUR_SEPARATION = 0.1  # share of the CCD separation they must keep


class SelfCollision:
    """Broad and narrow phase of one mesh's self-collision."""

    def __init__(self, rest_vertices, faces, edges, thickness_m: float):
        self.rest = np.ascontiguousarray(rest_vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        self.edges = np.ascontiguousarray(edges, dtype=np.int64)
        self.n_vertices = n = len(rest_vertices)
        self.thickness = thickness_m
        self.vertex_ids = np.arange(n, dtype=np.int64)[:, None]  # vertices as one-column cells
        ring = sp.csr_matrix((np.ones(2 * len(self.edges)), (np.r_[self.edges[:, 0], self.edges[:, 1]],
                                                           np.r_[self.edges[:, 1], self.edges[:, 0]])), shape=(n, n))
        ring.sort_indices()
        self.ring_ptr, self.ring_idx = ring.indptr.astype(np.int64), ring.indices.astype(np.int64)
        # Canonical (lowest-index) triangle of every edge and vertex, for one contact per feature.
        f = self.faces
        pairs = np.sort(np.r_[f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1)
        owner = np.tile(np.arange(len(f)), 3)
        keys = pairs[:, 0] * n + pairs[:, 1]
        order = np.lexsort((owner, keys))
        keys, owner = keys[order], owner[order]
        first = np.r_[True, keys[1:] != keys[:-1]]
        self.edge_keys = np.r_[keys[first], n].astype(np.int64)  # V appended: the key base
        self.edge_face = np.r_[owner[first], -1].astype(np.int64)
        self.vertex_face = np.full(n, len(f), dtype=np.int64)
        np.minimum.at(self.vertex_face, f.ravel(), np.repeat(np.arange(len(f)), 3))
        self.rest_near = self._rest_near_keys()

    def _rest_near_keys(self) -> np.ndarray:
        """Sorted pair keys of the VT and EE pairs closer than the thickness in the rest shape (the
        layers beside a seam): neighbours on the cloth, not contacts."""
        vt, ee = self._candidates(self.rest, self.rest, 0.5 * self.thickness)
        idx, is_vt = self._stencils(vt, ee)
        w = np.empty(4)
        near = np.array([geometry._stencil_distance(self.rest, idx[k], is_vt[k], w) < self.thickness
                         for k in range(len(idx))], dtype=bool)
        keys = np.r_[2 * (vt[:, 0] * len(self.faces) + vt[:, 1]), 2 * (ee[:, 0] * len(self.edges) + ee[:, 1]) + 1]
        return np.sort(keys[near]).astype(np.int64) if len(keys) else np.zeros(0, dtype=np.int64)

    def _candidates(self, xa: np.ndarray, xb: np.ndarray, pad: float):
        """VT (vertex, face) and EE (edge, edge) pairs sharing no vertex whose boxes swept from
        xa to xb (per-vertex bounds, elementwise), padded by pad, overlap."""
        vmin = np.ascontiguousarray(np.minimum(xa, xb) - pad)
        vmax = np.ascontiguousarray(np.maximum(xa, xb) + pad)
        fmin, fmax = broad_phase.element_boxes(vmin, vmax, self.faces)
        emin, emax = broad_phase.element_boxes(vmin, vmax, self.edges)
        bp = broad_phase
        vt = bp.unshared_pairs(bp.box_pairs(vmin, vmax, fmin, fmax, False), self.vertex_ids, self.faces)
        ee = bp.unshared_pairs(bp.box_pairs(emin, emax, emin, emax, True), self.edges, self.edges)
        return vt, ee

    def _stencils(self, vt, ee) -> tuple[np.ndarray, np.ndarray]:
        """(P,4) vertex ids and kinds of the VT and EE candidate pairs."""
        return geometry.pair_stencils(vt, ee, self.faces, self.edges)

    def _separations(self, idx, is_vt, separation: float) -> np.ndarray:
        """CCD separation of each stencil: one-ring neighbours (a seam or crease folded flat, which
        only come close, not through) may come ten times closer before they count as a hit."""
        return geometry.stencil_separations(idx, is_vt, self.ring_ptr, self.ring_idx, separation,
                                            NEIGHBOUR_SEPARATION * separation)

    def detect(self, x0: np.ndarray, predictions, margin_m: float):
        """Pairs that may come within the thickness during a step predicted to go from x0 to any of
        the predicted end positions (e.g. the inertial guess and a first solve that drags the cloth
        after the gripper).

        Returns (PairContacts or None, broad phase); hand the broad phase (its swept boxes and
        pairs) to `resolve`, which reuses its pairs when the step ends inside those boxes."""
        pad = 0.5 * (self.thickness + margin_m) + margin_m  # an extra margin: resolve can reuse the pairs
        lo, hi, motion = x0 - pad, x0 + pad, np.zeros(len(x0))
        for x_pred in predictions:
            x_rel = _co_moving(x0, x_pred)
            motion = np.maximum(motion, np.linalg.norm(x_rel - x0, axis=1))
            lo, hi = np.minimum(lo, x_rel - pad), np.maximum(hi, x_rel + pad)
        vt, ee = self._candidates(lo, hi, 0.0)
        broad = (lo, hi, vt, ee)
        if len(vt) + len(ee) == 0:
            return None, broad
        reach = self.thickness + margin_m + 2.0 * float(motion.max())
        idx, is_vt, w, n, d, neighbour = geometry.proximity_stencils(x0, self.faces, self.edges, vt, ee, reach,
                                                          self.rest_near, self.ring_ptr, self.ring_idx,
                                                          self.edge_keys,
                                                          self.edge_face, self.vertex_face)
        # Neighbours on the cloth (across a seam or crease) keep a quarter of the thickness.
        thick = np.where(neighbour, NEIGHBOUR_THICKNESS * self.thickness, self.thickness)
        # Keep the stencils whose predicted motion can close their gap to the thickness.
        near = d < thick + margin_m + 2.0 * motion[idx].max(axis=1) if len(idx) else d > 0
        if not near.any():
            return None, broad
        return PairContacts(idx[near], is_vt[near], w[near], n[near], thick[near]), broad

    def resolve(self, x0: np.ndarray, x1: np.ndarray, pinned=None, broad=None, floor_z: float | None = 0.0,
                separation: float = 0.1, zone_rounds: int = 5) -> tuple[np.ndarray, int]:
        """End positions free of crossings given crossing-free x0: x1 with impact zones applied.

        The first zone_rounds rounds move impact zones rigidly (then by a translation); after that,
        the vertices of every pair still colliding keep their start positions, which ends since the
        held set only grows; pairs of held vertices that still collide were too close at x0 already
        (an x0 with crossings, e.g. a learned estimate), and are left as they are. Returns (positions,
        number of vertices in impact zones). Pinned vertices keep their motion in zones; a zone never
        takes its members below floor_z.
        """
        x1 = x1.copy()
        parent = np.arange(self.n_vertices)

        def find(i):
            root = i
            while parent[root] != root:
                root = parent[root]
            while parent[i] != root:
                parent[i], i = root, parent[i]
            return root

        pin_mask = np.zeros(self.n_vertices, dtype=bool)
        if pinned is not None and len(pinned):
            pin_mask[np.asarray(pinned)] = True
        in_zone = np.zeros(self.n_vertices, dtype=bool)
        held = np.zeros(self.n_vertices, dtype=bool)
        rnd = 0
        while True:
            x1_rel = _co_moving(x0, x1)
            if (broad is not None and (np.minimum(x0, x1_rel) >= broad[0]).all()
                    and (np.maximum(x0, x1_rel) <= broad[1]).all()):
                vt, ee = broad[2], broad[3]  # the step stayed inside detect's swept boxes
            else:
                vt, ee = self._candidates(x0, x1_rel, 0.0)
            if len(vt) + len(ee) == 0:
                break
            idx, is_vt = self._stencils(vt, ee)
            toi = geometry.accd(x0, x1, idx, is_vt, self._separations(idx, is_vt, separation), 2000)
            hit = idx[toi < 1.0]
            if len(hit) == 0:
                break
            in_zone[hit.ravel()] = True
            if rnd >= zone_rounds:  # the last resort: the colliding vertices stay where they were
                fresh = hit.ravel()[~held[hit.ravel()]]
                if len(fresh) == 0:
                    break  # only pairs that did not move collide: too close already at x0
                held[fresh] = True
                x1[held] = x0[held]
                rnd += 1
                continue
            for row in hit:
                r0 = find(row[0])
                for v in row[1:]:
                    rv = find(v)
                    if rv != r0:
                        parent[rv] = r0
            roots = np.array([find(i) for i in range(self.n_vertices)])
            mode = "rigid" if rnd < zone_rounds - 2 else "translate"
            for root in np.unique(roots[in_zone]):
                members = np.flatnonzero(roots == root)
                x1[members] = _zone_motion(x0[members], x1[members], pin_mask[members], mode, floor_z)
            rnd += 1
        return x1, int(in_zone.sum())


def _co_moving(x0, x1):
    """x1 less the cloth's mean displacement: a common translation changes no distance within the
    cloth, so swept boxes in this frame are as tight as the relative motion allows."""
    return x1 - (x1 - x0).mean(axis=0)


def _zone_motion(x0, x1, pinned, mode, floor_z):
    """End positions of one impact zone: its free members take a rigid fit of their motion (mode
    "rigid") or its translation; pinned members keep theirs."""
    out = x1.copy()
    free = ~pinned
    if free.sum() == 0:
        return out
    a, b = x0[free], x1[free]
    c0, c1 = a.mean(axis=0), b.mean(axis=0)
    if mode == "rigid" and len(a) >= 3:
        h = (a - c0).T @ (b - c1)
        u, _, vt = np.linalg.svd(h)
        d = np.sign(np.linalg.det(vt.T @ u.T))
        rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
        moved = (a - c0) @ rot.T + c1
    else:
        moved = a + (c1 - c0)
    if floor_z is not None:  # members that started above the table top stay above it
        above = a[:, 2] >= floor_z - 1e-4
        if above.any():
            moved[:, 2] += max(0.0, float((floor_z - moved[above, 2]).max()))
    out[free] = moved
    return out


class PairContacts:
    """Repulsion and friction forces of the proximity pairs of one step (4-vertex stencils)."""

    def __init__(self, idx, is_vt, weights, normals, thickness_m):
        """thickness_m: the distance each stencil keeps (P,)."""
        self.idx = np.ascontiguousarray(idx)
        self.is_vt = is_vt
        self.w = np.ascontiguousarray(weights)
        self.n = np.ascontiguousarray(normals)
        self.thickness = thickness_m
        self.lam = np.zeros(len(idx))
        self.tangential = np.zeros((len(idx), 3))
        self.pushed = np.zeros(len(idx))  # normal correction of the final projection (m)
        self.mass_h2 = None

    def keys(self) -> np.ndarray:
        """One integer per stencil (its four vertex ids and kind), for matching across steps."""
        k = np.zeros(len(self.idx), dtype=np.int64)
        for j in range(4):
            k = k * 65521 + self.idx[:, j]
        return k * 2 + self.is_vt

    def warm_start(self, state) -> None:
        """Start from the forces the same stencils carried at the end of the previous step."""
        if state is None or len(state[0]) == 0 or len(self.idx) == 0:
            return
        keys, lam, tangential = state
        mine = self.keys()
        pos = np.minimum(np.searchsorted(keys, mine), len(keys) - 1)
        same = keys[pos] == mine
        self.lam[same] = lam[pos[same]]
        self.tangential[same] = tangential[pos[same]]

    def state(self):
        """(sorted keys, normal forces, friction forces) for the next step's warm start; the normal
        force includes the momentum change of the final projection."""
        keys = self.keys()
        order = np.argsort(keys)
        lam = self.lam
        if self.mass_h2 is not None:
            lam = lam + self.pushed / np.einsum("pk,pk->p", self.w ** 2, 1.0 / self.mass_h2[self.idx])
        return keys[order], lam[order], self.tangential[order]

    def apply(self, force) -> None:
        """Add the current stencil forces to force (V,3)."""
        f = self.lam[:, None] * self.n + self.tangential
        flat, n = self.idx.ravel(), len(force)
        contrib = (self.w[:, :, None] * f[:, None, :]).reshape(-1, 3)
        for c in range(3):
            force[:, c] += np.bincount(flat, contrib[:, c], minlength=n)

    def load(self, x, out) -> None:
        """Add the |weights| of active or violating stencils to out (V,), the compliance load."""
        kernels.stencil_load(x, self.idx, self.w, self.n, self.thickness, self.lam, out)

    def update(self, x, x0, compliance, friction, force) -> float:
        """One projected Jacobi update of pair forces and friction; adds them to force.

        Returns the deepest violation of the thickness at x (m, >= 0)."""
        return kernels.stencil_update(x, x0, self.idx, self.w, self.n, self.thickness, compliance, friction,
                                      self.lam, self.tangential, force)

    def project(self, x, inv_mass, mass_h2, sweeps: int = 2) -> float:
        """Push pairs still closer than the thickness apart (in place); the worst gap left."""
        self.mass_h2 = mass_h2
        return kernels.stencil_project(x, self.idx, self.w, self.n, self.thickness, inv_mass, sweeps,
                                       self.pushed)

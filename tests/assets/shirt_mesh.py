"""Test mesh: a worn 3-D T-shirt with closed (tube) sleeves, made of quads, written as an OBJ.

Used by tests/assets (importable as `shirt_mesh` there) and by benchmarks, e.g.

    python tests/assets/shirt_mesh.py data/shirt.obj        # writes the default 6598-vertex shirt

The shirt is a front and a back panel cut on one regular (column, row) pattern grid and
stitched along their shared seam vertices (side seams, underarms, shoulder and sleeve tops).
Each panel maps to 3-D as a graph over the xz-plane: x, z are the same for both panels and
y = +h (front) or -h (back), with h > 0 everywhere except on the seams, where it is 0. So the
two panels can only meet at the seams, which they share, and the sleeve-torso join is welded
by construction. The torso is a vertical elliptic tube (semi-axes a, b), the sleeves are
horizontal circular tubes of radius r, and the yoke above the armpits blends the two. It is
open at the neck, the waist and both cuffs (four boundary loops), z-up with the waist at z=0.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def worn_tshirt_quads(cell_m: float = 0.012, half_width_m: float = 0.22, half_depth_m: float = 0.13,
                      torso_height_m: float = 0.45, sleeve_radius_m: float = 0.07,
                      sleeve_length_m: float = 0.2, neck_cells: int | None = None,
                      neck_depth_cells: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Return (vertices (V,3) float64, quads (Q,4) int64) of a worn closed-sleeve T-shirt.

    cell_m is the pattern-grid spacing (roughly the 3-D quad edge); the other sizes are 3-D:
    torso half-width (x) and half-depth (y), torso height below the armpits, sleeve radius
    and length. The defaults give 6598 vertices and 6492 quads.
    """
    if not cell_m > 0:
        raise ValueError(f"cell_m must be > 0, got {cell_m}")
    a, b, rr = float(half_width_m), float(half_depth_m), float(sleeve_radius_m)
    # Cells across the torso panel (half an ellipse), rows below the armpit, rows of the yoke and
    # sleeve (half a circle of radius rr), sleeve columns; each rounded so quads are about square.
    half_perimeter = np.pi * np.sqrt(0.5 * (a * a + b * b))
    nb = 2 * max(3, int(round(half_perimeter / cell_m / 2)))  # even: the neck is centred
    ylow = max(2, int(round(torso_height_m / cell_m)))
    ws = max(4, int(round(np.pi * rr / cell_m)))
    s = max(2, int(round(sleeve_length_m / cell_m)))
    nn = neck_cells if neck_cells is not None else 2 * max(1, int(round(0.18 * nb)))
    dn = int(neck_depth_cells)
    if nn % 2 or not 2 <= nn <= nb - 4 or not 1 <= dn < ws:
        raise ValueError(f"neck_cells must be even in [2, {nb - 4}] and neck_depth_cells in [1, {ws - 1}]")
    lb, ncols = ylow + ws, 2 * s + nb
    x0, x1 = s, s + nb                  # torso side columns
    n0 = s + (nb - nn) // 2             # first neck column

    cell = np.zeros((lb, ncols), dtype=bool)  # cell[row, col]
    cell[:, x0:x1] = True
    cell[ylow:, :] = True
    cell[lb - dn:, n0:n0 + nn] = False
    present = np.zeros((lb + 1, ncols + 1), dtype=bool)
    for dr in (0, 1):
        for dc in (0, 1):
            present[dr:dr + lb, dc:dc + ncols] |= cell

    seam = np.zeros_like(present)
    seam[lb, :-1] |= cell[lb - 1]       # shoulder and sleeve tops
    seam[lb, 1:] |= cell[lb - 1]
    seam[ylow, :x0 + 1] = True          # underarms, up to the armpit corners
    seam[ylow, x1:] = True
    seam[:ylow + 1, x0] = True          # side seams, down to the hem corners
    seam[:ylow + 1, x1] = True
    seam &= present

    rows, cols = np.nonzero(present)
    r, c = rows.astype(np.float64), cols.astype(np.float64)
    sx = np.clip((c - x0) / nb * 2.0 - 1.0, -1.0, 1.0)     # -1..1 across the torso
    u = np.clip((r - ylow) / ws, 0.0, 1.0)                  # 0..1 up the yoke / round the sleeve
    t = 2.0 * u - 1.0
    za, ztop = ylow * cell_m, ylow * cell_m + 2.0 * rr
    ring = np.sin(0.5 * np.pi * t)                          # sleeve circle: z offset / rr
    h_sleeve = rr * np.cos(0.5 * np.pi * t)

    in_torso = (cols >= x0) & (cols <= x1)
    below = rows <= ylow
    x = np.where(in_torso,
                 (1.0 - u) * a * np.sin(0.5 * np.pi * sx) + u * a * sx,
                 np.sign(sx) * (a + np.where(cols < x0, x0 - c, c - x1) * cell_m))
    # Sleeve rows follow the circle; the yoke blends from evenly spaced rows (centre) to the circle (sides).
    w = sx * sx
    z_yoke = za + rr * (w * (1.0 + ring) + (1.0 - w) * 2.0 * u)
    z = np.where(below, r * cell_m, np.where(in_torso, z_yoke, za + rr * (1.0 + ring)))
    h_torso = b * np.cos(0.5 * np.pi * sx)
    h = np.where(below, h_torso, np.where(in_torso, (1.0 - u) * h_torso + h_sleeve, h_sleeve))
    h = np.where(seam[rows, cols], 0.0, np.maximum(h, 0.0))
    assert z.max() <= ztop + 1e-12

    back = -np.ones(present.shape, dtype=np.int64)
    back[rows, cols] = np.arange(rows.size)
    front = back.copy()
    own = present & ~seam
    front[own] = rows.size + np.arange(int(own.sum()))
    keep = own[rows, cols]
    vertices = np.concatenate([np.column_stack([x, -h, z]),
                               np.column_stack([x, h, z])[keep]])

    cr, cc = np.nonzero(cell)
    def quads(index, flip):
        q = np.stack([index[cr, cc], index[cr, cc + 1], index[cr + 1, cc + 1], index[cr + 1, cc]], axis=1)
        return q[:, ::-1] if flip else q
    # (x, z) runs counter-clockwise seen from -y for the back, so flip the front to face +y.
    faces = np.concatenate([quads(back, False), quads(front, True)])
    assert (faces >= 0).all()
    return vertices, faces.astype(np.int64)


def write_obj(path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    """Write vertices and polygon faces (any arity, 0-based) as a Wavefront OBJ."""
    path = Path(path)
    lines = [f"v {p[0]:.7f} {p[1]:.7f} {p[2]:.7f}" for p in np.asarray(vertices, dtype=np.float64)]
    lines += ["f " + " ".join(str(int(i) + 1) for i in face) for face in np.asarray(faces)]
    path.write_text("# worn closed-sleeve T-shirt, quads\n" + "\n".join(lines) + "\n")
    return path


def write_worn_tshirt_obj(path, **kwargs) -> Path:
    """Write worn_tshirt_quads(**kwargs) to path as an OBJ with quad faces; return the path."""
    return write_obj(path, *worn_tshirt_quads(**kwargs))


if __name__ == "__main__":
    out = write_worn_tshirt_obj(sys.argv[1] if len(sys.argv) > 1 else "worn_tshirt.obj")
    v, q = worn_tshirt_quads()
    print(f"{out}: {len(v)} vertices, {len(q)} quads")

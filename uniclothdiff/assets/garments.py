"""Procedural garment meshes: a square cloth and two-panel shirts laid flat in T-pose.

All outputs are in metres, z-up, centred in xy with the lowest layer at z=0.
Shirts are built on a regular cell grid so that the back and front panels have
identical outlines and can share the vertices of their stitched seams.
"""
from __future__ import annotations

import numpy as np


def _grid_triangles(cells: np.ndarray, index: np.ndarray, flip: bool) -> np.ndarray:
    """Triangulate the given grid cells with alternating diagonals."""
    r, c = cells[:, 0], cells[:, 1]
    v00, v01 = index[r, c], index[r, c + 1]
    v10, v11 = index[r + 1, c], index[r + 1, c + 1]
    # Alternating the diagonal avoids the directional stiffness bias of a uniform split.
    even = ((r + c) % 2 == 0)[:, None]
    t1 = np.where(even, np.stack([v00, v01, v11], 1), np.stack([v00, v01, v10], 1))
    t2 = np.where(even, np.stack([v00, v11, v10], 1), np.stack([v01, v11, v10], 1))
    tris = np.stack([t1, t2], axis=1).reshape(-1, 3)
    # Counter-clockwise in xy gives +z normals; flipping makes the back panel face -z (outward).
    return (tris[:, ::-1] if flip else tris).astype(np.int64)


def square_cloth(resolution: int, side_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Return a flat square cloth of resolution x resolution vertices and side side_m."""
    if int(resolution) < 2:
        raise ValueError(f"square_cloth: resolution must be >= 2, got {resolution}")
    if not side_m > 0:
        raise ValueError(f"square_cloth: side_m must be > 0, got {side_m}")
    n = int(resolution)
    coords = (np.arange(n) / (n - 1) - 0.5) * side_m
    yy, xx = np.meshgrid(coords, coords, indexing="ij")
    vertices = np.stack([xx.ravel(), yy.ravel(), np.zeros(n * n)], axis=1).astype(np.float32)
    index = np.arange(n * n).reshape(n, n)
    rr, cc = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    cells = np.stack([rr.ravel(), cc.ravel()], axis=1)
    return vertices, _grid_triangles(cells, index, flip=False)


def _cells(h, body_width_m, body_length_m, sleeve_length_m, sleeve_width_m, neck_width_m):
    """Convert garment dimensions into whole grid cells and check the outline is stitchable."""
    nb = int(round(body_width_m / h))
    lb = int(round(body_length_m / h))
    s = int(round(sleeve_length_m / h))
    ws = int(round(sleeve_width_m / h))
    nn = max(1, int(round(neck_width_m / h)))
    # The notch must be centred exactly on the grid, so its width shares the body's parity.
    if (nb - nn) % 2:
        nn = nn + 1 if nn + 1 <= nb - 2 else nn - 1
    dn = max(1, int(round(0.25 * nn)))
    problems = []
    if s < 1:
        problems.append("sleeve_length_m is under one grid cell")
    # A one-cell sleeve would make its two panels share every vertex and collapse the cuff.
    if ws < 2:
        problems.append("sleeve_width_m is under two grid cells")
    if lb < ws + 1:
        problems.append("body_length_m must exceed sleeve_width_m by a grid cell")
    if nn < 1 or nb - nn < 2:
        problems.append("neck_width_m must leave at least one cell of shoulder each side")
    if dn > lb - 1:
        problems.append("neck notch is deeper than the body")
    if problems:
        raise ValueError(f"shirt outline at grid spacing {h:.4g} m: " + "; ".join(problems))
    return nb, lb, s, ws, nn, dn


def _shirt(resolution, body_width_m, body_length_m, sleeve_length_m, sleeve_width_m,
           neck_width_m, layer_gap_m):
    """Build the two-panel shirt shared by tshirt() and longsleeve()."""
    if int(resolution) < 4:
        raise ValueError(f"shirt: resolution must be >= 4, got {resolution}")
    dims = (body_width_m, body_length_m, sleeve_length_m, sleeve_width_m, neck_width_m, layer_gap_m)
    if not all(np.isfinite(d) and d > 0 for d in dims):
        raise ValueError(f"shirt: all dimensions must be finite and > 0, got {dims}")
    h = body_width_m / (int(resolution) - 1)
    nb, lb, s, ws, nn, dn = _cells(h, body_width_m, body_length_m, sleeve_length_m,
                                   sleeve_width_m, neck_width_m)
    ncols = 2 * s + nb
    x0, x1 = s, s + nb                      # body side lines (vertex columns)
    ylow = lb - ws                          # sleeve bottom line (vertex row)
    n0 = s + (nb - nn) // 2                 # first notch column

    cell = np.zeros((lb, ncols), dtype=bool)  # cell[row, col], row = y
    cell[:, x0:x1] = True
    cell[ylow:, :] = True
    cell[lb - dn:, n0:n0 + nn] = False

    present = np.zeros((lb + 1, ncols + 1), dtype=bool)
    for dr in (0, 1):
        for dc in (0, 1):
            present[dr:dr + lb, dc:dc + ncols] |= cell

    seam = np.zeros_like(present)
    # Shoulder tops and sleeve tops: every top-row vertex that borders a top cell.
    seam[lb, :-1] |= cell[lb - 1]
    seam[lb, 1:] |= cell[lb - 1]
    # Underarm: bottom edges of both sleeves, ending at the armpit corners.
    seam[ylow, :x0 + 1] = True
    seam[ylow, x1:] = True
    # Side seams: body sides below the sleeves, down to and including the hem corners.
    seam[:ylow + 1, x0] = True
    seam[:ylow + 1, x1] = True
    seam &= present

    rows, cols = np.nonzero(present)
    back = -np.ones(present.shape, dtype=np.int64)
    back[rows, cols] = np.arange(rows.size)
    front = back.copy()
    own = present & ~seam
    frows, fcols = np.nonzero(own)
    front[frows, fcols] = rows.size + np.arange(frows.size)

    xy = np.stack([(cols - ncols / 2.0) * h, (rows - lb / 2.0) * h], axis=1)
    fxy = np.stack([(fcols - ncols / 2.0) * h, (frows - lb / 2.0) * h], axis=1)
    is_seam = seam[rows, cols]
    z_back = np.where(is_seam, 0.5 * layer_gap_m, 0.0)
    vertices = np.concatenate([
        np.column_stack([xy, z_back]),
        np.column_stack([fxy, np.full(frows.size, layer_gap_m)]),
    ]).astype(np.float32)
    layer = np.concatenate([np.where(is_seam, 2, 0), np.ones(frows.size)]).astype(np.int8)

    cells = np.argwhere(cell)
    faces = np.concatenate([_grid_triangles(cells, back, flip=True),
                            _grid_triangles(cells, front, flip=False)])
    return vertices, faces, layer


def tshirt(resolution: int, body_width_m: float, body_length_m: float, sleeve_length_m: float,
           sleeve_width_m: float, neck_width_m: float, layer_gap_m: float):
    """Return (vertices, faces, layer) of a flat two-panel T-shirt in T-pose."""
    return _shirt(resolution, body_width_m, body_length_m, sleeve_length_m, sleeve_width_m,
                  neck_width_m, layer_gap_m)


def longsleeve(resolution: int, body_width_m: float, body_length_m: float, sleeve_length_m: float,
               sleeve_width_m: float, neck_width_m: float, layer_gap_m: float):
    """Return (vertices, faces, layer) of a flat two-panel long-sleeve shirt in T-pose."""
    # Same construction; the caller supplies longer, narrower sleeves.
    return _shirt(resolution, body_width_m, body_length_m, sleeve_length_m, sleeve_width_m,
                  neck_width_m, layer_gap_m)

"""Cloth templates: procedural garments and imported meshes, cleaned, partitioned and saved as .npz."""
from __future__ import annotations

from . import garments
from .mesh_import import load_user_mesh
from .template import Template, load_template, make_template, save_template

__all__ = ["Template", "load_template", "save_template", "make_template", "build_template",
           "load_user_mesh"]

_SHIRT_FIELDS = ("resolution", "body_width_m", "body_length_m", "sleeve_length_m",
                 "sleeve_width_m", "neck_width_m", "layer_gap_m")


def _get(spec, attr: str, name: str):
    if not hasattr(spec, attr):
        raise ValueError(f"template '{name}': spec of kind '{spec.kind}' lacks '{attr}'")
    return getattr(spec, attr)


def build_template(name: str, spec, n_patches: int, density_kg_m3: float, thickness_m: float,
                   seed: int) -> Template:
    """Build the Template described by spec (kind square, tshirt, longsleeve or mesh)."""
    kind = getattr(spec, "kind", None)
    layer = None
    if kind == "square":
        res, side = int(_get(spec, "resolution", name)), float(_get(spec, "side_m", name))
        vertices, faces = garments.square_cloth(res, side)
        report = [f"square cloth {res}x{res} vertices, side {side:.4g} m"]
    elif kind in ("tshirt", "longsleeve"):
        args = [_get(spec, a, name) for a in _SHIRT_FIELDS]
        build = garments.tshirt if kind == "tshirt" else garments.longsleeve
        vertices, faces, layer = build(int(args[0]), *map(float, args[1:]))
        report = [f"{kind}: {len(vertices)} vertices, {len(faces)} faces, "
                  f"{int((layer == 2).sum())} shared seam vertices"]
    elif kind == "mesh":
        target = _get(spec, "target_vertices", name)
        vertices, faces, report = load_user_mesh(
            _get(spec, "path", name), None if target is None else int(target),
            float(_get(spec, "scale", name)), str(getattr(spec, "resample", "remesh")))
    else:
        raise ValueError(f"template '{name}': unknown kind {kind!r} "
                         "(expected square, tshirt, longsleeve or mesh)")
    return make_template(name, kind, vertices, faces, density_kg_m3, thickness_m,
                         n_patches, seed, layer=layer, report=tuple(report))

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


def _square(spec, name: str):
    res, side = int(_get(spec, "resolution", name)), float(_get(spec, "side_m", name))
    vertices, faces = garments.square_cloth(res, side)
    return vertices, faces, None, [f"square cloth {res}x{res} vertices, side {side:.4g} m"]


def _shirt(build):
    def make(spec, name: str):
        args = [_get(spec, a, name) for a in _SHIRT_FIELDS]
        vertices, faces, layer = build(int(args[0]), *map(float, args[1:]))
        return vertices, faces, layer, [f"{spec.kind}: {len(vertices)} vertices, {len(faces)} faces, "
                                        f"{int((layer == 2).sum())} shared seam vertices"]
    return make


def _mesh(spec, name: str):
    target = _get(spec, "target_vertices", name)
    vertices, faces, report = load_user_mesh(_get(spec, "path", name), None if target is None else int(target),
                                             float(_get(spec, "scale", name)), str(getattr(spec, "resample", "remesh")))
    return vertices, faces, None, report


# A template's geometry by the kind of its spec (assets/config.py: the GarmentSpec union's tags).
BUILDERS = {"square": _square, "tshirt": _shirt(garments.tshirt), "longsleeve": _shirt(garments.longsleeve),
            "mesh": _mesh}


def build_template(name: str, spec, n_patches: int, density_kg_m3: float, thickness_m: float,
                   seed: int) -> Template:
    """Build the Template described by spec (kind square, tshirt, longsleeve or mesh)."""
    kind = getattr(spec, "kind", None)
    if kind not in BUILDERS:
        raise ValueError(f"template '{name}': unknown kind {kind!r} (expected {', '.join(BUILDERS)})")
    vertices, faces, layer, report = BUILDERS[kind](spec, name)
    return make_template(name, kind, vertices, faces, density_kg_m3, thickness_m,
                         n_patches, seed, layer=layer, report=tuple(report))

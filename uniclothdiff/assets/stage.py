"""The assets stage: every garment template named in params, built and saved to data/assets/.

Writes <out>/<garment>.npz and <out>/manifest.json (sha256, vertex, face and patch counts and the
cleaning report of each template) into <out>.partial, then renames the whole folder, so a failed run
leaves the previous output whole.
"""
from __future__ import annotations

import time
from pathlib import Path

from ..config import ConfigError
from ..data.npz import sha256_file
from ..data.publish import publishing
from . import build_template, save_template


def build_assets(params, out: Path, params_path: str = "params.yaml") -> dict:
    """Build and save the templates of params.garments; returns the manifest and the stage's `wall_s`.
    params_path names the params file in errors."""
    a = params.assets
    for g in params.garments:
        spec = a.specs[g]
        if spec.kind == "mesh" and not Path(spec.path).exists():
            raise ConfigError(f"{params_path}: assets.specs.{g}.path = {spec.path!r}: file not found")
    t0 = time.time()
    templates = {g: build_template(g, a.specs[g], a.n_patches, a.density_kg_m3, a.thickness_m, params.seed)
                 for g in params.garments}
    manifest = {"garments": {}, "sha256": {}}
    with publishing(out, manifest) as tmp:
        for g, t in templates.items():
            save_template(t, tmp / f"{g}.npz")
            manifest["sha256"][f"{g}.npz"] = sha256_file(tmp / f"{g}.npz")
            manifest["garments"][g] = {"kind": t.kind, "vertices": t.n_vertices, "faces": int(len(t.faces)),
                                       "patches": t.n_patches, "report": list(t.report)}
    return {**manifest, "wall_s": time.time() - t0}


def summary(m: dict, out: Path) -> str:
    """The assets stage's report: each template's cleaning messages, then one line of sizes."""
    g = m["garments"]
    lines = [f"assets {name}: {line}" for name, t in g.items() for line in t["report"]]
    sizes = ", ".join(f"{name} {t['vertices']} vertices" for name, t in g.items())
    return "\n".join([*lines, f"assets: {len(g)} templates ({sizes}) in {m['wall_s']:.1f} s -> {out}"])

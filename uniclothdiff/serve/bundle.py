"""The deployable bundle: everything the planning service needs, hashed, in one folder.

Layout (models/bundle/ by default)::

    manifest.json                 format, bundle id, code hash (the package source's sha256), params hash,
                                  sha256 + size of every file
    params.json                   the params sections the service uses (seed, garments, simulate, fuse,
                                  dpm, plan, ddm, deploy), exactly as validated at build time
    <garment>/template.npz        the garment template (no pickles)
    <garment>/dpm/model.{json,safetensors}   the DPM (diffusion) weights, config and normalisation stats
    <garment>/ddm/model.{json,safetensors}   the DDM (diffusion) weights, config and normalisation stats
    check/<garment>-*.{npz,json}  the deploy stage's held-out request and its expected plan

Loading verifies every file against the manifest and refuses (BundleError, one line naming the file)
a missing file, a changed byte, a link or any file the manifest does not list. Nothing is unpickled:
weights are safetensors, templates and arrays npz with allow_pickle=False, the rest JSON.

The manifest names no commit, host or time: the same inputs and code give the same bytes on any
machine and commit. `code_sha256` is the checkpoints' fingerprint of the package source; the commit
holding that code is found with `uniclothdiff provenance CODE_HASH` (docs/deploy.md).
"""
from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from ..data.npz import sha256_file, write_json
from ..registry import DEPLOYED, deployed_models

FORMAT = "uniclothdiff-bundle/1"
MODEL_FILES = ("model.json", "model.safetensors")
PARAM_SECTIONS = ("seed", "garments", "simulate", "fuse", "dpm", "plan", "ddm", "deploy")
MANIFEST = "manifest.json"


class BundleError(ValueError):
    """A bundle that is missing, incomplete, tampered with or inconsistent (message is one line)."""


def bundle_params(params) -> dict:
    """The params sections the service needs, JSON-ready (aliases kept, so they validate back)."""
    full = params.model_dump(mode="json", by_alias=True)
    return {k: full[k] for k in PARAM_SECTIONS}


def _payload(folder: Path) -> dict[str, dict]:
    """sha256 and size of every file under folder except the manifest (relative POSIX paths)."""
    files = {}
    for f in sorted(folder.rglob("*")):
        rel = f.relative_to(folder).as_posix()
        if f.is_symlink():
            raise BundleError(f"{folder}: {rel} is a link (a bundle holds plain files only)")
        if f.is_file() and rel != MANIFEST:
            files[rel] = {"sha256": sha256_file(f), "bytes": f.stat().st_size}
    return files


def _bundle_id(files: dict) -> str:
    text = "\n".join(f"{k} {v['sha256']}" for k, v in sorted(files.items()))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def write_manifest(folder: Path, info: dict) -> dict:
    """(Re)write folder/manifest.json over the folder's current files; returns the manifest."""
    folder = Path(folder)
    files = _payload(folder)
    params_text = (folder / "params.json").read_bytes()
    manifest = {"format": FORMAT, "bundle_id": _bundle_id(files), "files": files,
                "params_sha256": hashlib.sha256(params_text).hexdigest(), **info}
    write_json(folder / MANIFEST, manifest)
    return manifest


def code_sha256() -> str:
    """sha256 of the package source: the fingerprint the training checkpoints carry."""
    from ..train.checkpoint import code_fingerprint

    return code_fingerprint()


def check_budget_caps(plan, deploy, source: str = "params") -> None:
    """The service's default budget (the plan params) must lie within its caps (deploy.max_*)."""
    for key in ("iterations", "samples", "horizon"):
        value, cap = getattr(plan, key), getattr(deploy, f"max_{key}")
        if value > cap:
            raise BundleError(f"{source}: plan.{key} = {value} exceeds deploy.max_{key} = {cap} (the service's "
                              f"default budget must be within its caps)")


def build_bundle(params, models_dir: Path, assets_dir: Path, out: Path) -> dict:
    """Copy the DPM, DDM and template of every garment and the params into a fresh folder out.

    Returns the manifest. out must not exist or is replaced (callers build into a `.partial` folder).
    """
    check_budget_caps(params.plan, params.deploy)
    models_dir, assets_dir, out = Path(models_dir), Path(assets_dir), Path(out)
    missing = [str(p) for g in params.garments for p in
               [assets_dir / f"{g}.npz"] + [models_dir / ref.folder / f for ref in deployed_models(g).values()
                                            for f in MODEL_FILES]
               if not p.is_file()]
    if missing:
        raise BundleError(f"{missing[0]}: missing (run `dvc repro` for the garment's assets and train stages)")
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    sources = {}
    for g in params.garments:
        (out / g).mkdir()
        shutil.copyfile(assets_dir / f"{g}.npz", out / g / "template.npz")
        sources[f"{g}/template.npz"] = str(assets_dir / f"{g}.npz")
        for kind, ref in deployed_models(g).items():
            (out / g / kind).mkdir()
            for name in MODEL_FILES:
                src = models_dir / ref.folder / name
                shutil.copyfile(src, out / g / kind / name)
                sources[f"{g}/{kind}/{name}"] = str(src)
    write_json(out / "params.json", bundle_params(params))
    return write_manifest(out, {"garments": list(params.garments), "sources": sources, "code_sha256": code_sha256()})


def _safe_relative(folder: Path, rel: str) -> Path:
    p = Path(rel)
    if not rel or p.is_absolute() or ".." in p.parts or "\\" in rel:
        raise BundleError(f"{folder}/{MANIFEST}: file name {rel!r} is not a plain relative path")
    return folder / p


def verify_bundle(folder: Path) -> dict:
    """The manifest of a bundle whose files all match it; BundleError (one line, naming the file) otherwise."""
    folder = Path(folder)
    path = folder / MANIFEST
    if not path.is_file():
        raise BundleError(f"{folder}: no {MANIFEST} (not a bundle, or unfinished: build it with `dvc repro deploy`)")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise BundleError(f"{path}: not valid JSON ({err.msg})") from None
    if not (isinstance(manifest, dict) and manifest.get("format") == FORMAT
            and isinstance(manifest.get("files"), dict)):
        raise BundleError(f"{path}: not a {FORMAT} manifest")
    files = manifest["files"]
    for rel, entry in sorted(files.items()):
        f = _safe_relative(folder, rel)
        if f.is_symlink() or not f.is_file():
            raise BundleError(f"{f}: listed in the manifest but {'a link' if f.is_symlink() else 'missing'}")
        ok = isinstance(entry, dict) and f.stat().st_size == entry.get("bytes")
        if not (ok and sha256_file(f) == entry.get("sha256")):
            raise BundleError(f"{f}: sha256 does not match the manifest (file changed, truncated or corrupt)")
    extra = sorted(set(_payload(folder)) - set(files))
    if extra:
        raise BundleError(f"{folder / extra[0]}: not in the manifest (unexpected file; rebuild the bundle)")
    if manifest.get("bundle_id") != _bundle_id(files):
        raise BundleError(f"{path}: bundle_id does not match the listed files")
    if "params.json" not in files or manifest.get("params_sha256") != files["params.json"]["sha256"]:
        raise BundleError(f"{path}: params_sha256 does not match params.json")
    return manifest


@dataclass(frozen=True)
class GarmentModels:
    """One garment of a loaded bundle."""

    template: object
    dpm: object  # PerceptionPredictor
    ddm: object  # DynamicsPredictor

    @property
    def n_vertices(self) -> int:
        return self.template.n_vertices

    @property
    def history(self) -> int:
        return self.ddm.history

    @property
    def embodiment(self) -> str:
        """The grasp the DDM was trained with: a hand (a patch within hand_radius_m) or a gripper (one vertex)."""
        return "hand" if self.ddm.hand_radius_m > 0 else "gripper"


@dataclass(frozen=True)
class Bundle:
    """A verified, loaded bundle: params sections and per-garment models."""

    path: Path
    manifest: dict
    seed: int
    simulate: object
    fuse: object
    dpm: object
    plan: object
    ddm: object
    deploy: object
    garments: dict  # name -> GarmentModels

    @property
    def bundle_id(self) -> str:
        return self.manifest["bundle_id"]


def _sections(folder: Path) -> dict:
    from pydantic import ValidationError

    from ..config import DDMParams, DeployParams, DPMParams, FuseParams, PlanParams, SimulateParams

    try:
        data = json.loads((folder / "params.json").read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise BundleError(f"{folder / 'params.json'}: not valid JSON ({type(err).__name__})") from None
    if not isinstance(data, dict):
        raise BundleError(f"{folder / 'params.json'}: not a JSON object of params sections")
    classes = {"simulate": SimulateParams, "fuse": FuseParams, "dpm": DPMParams, "plan": PlanParams,
               "ddm": DDMParams, "deploy": DeployParams}
    out = {"seed": data.get("seed"), "garments": data.get("garments")}
    if not isinstance(out["seed"], int) or not isinstance(out["garments"], list) or not out["garments"]:
        raise BundleError(f"{folder / 'params.json'}: seed and garments are missing or malformed")
    for key, cls in classes.items():
        if not isinstance(data.get(key), dict):
            raise BundleError(f"{folder / 'params.json'}: section {key!r} is missing")
        try:
            out[key] = cls.model_validate(data[key])
        except ValidationError as err:
            e = err.errors()[0]
            raise BundleError(f"{folder / 'params.json'}: {key}.{'.'.join(map(str, e['loc']))}: {e['msg']}") from None
    check_budget_caps(out["plan"], out["deploy"], str(folder / "params.json"))
    return out


def load_bundle(folder: Path) -> Bundle:
    """Verify a bundle against its manifest, then load its params, templates and models (CPU)."""
    from ..assets import load_template
    from ..train.checkpoint import CheckpointError
    from ..train.saved import load_predictor

    folder = Path(folder)
    manifest = verify_bundle(folder)
    s = _sections(folder)
    garments = {}
    for g in s["garments"]:
        try:
            template = load_template(folder / g / "template.npz")
            models = {k: load_predictor(folder / g / k, template) for k in DEPLOYED}
        except (CheckpointError, ValueError, KeyError) as err:
            raise BundleError(f"{folder / g}: {str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
        for kind, want in (("dpm", "dpm"), ("ddm", "ddm")):
            cfg = models[kind].config
            if cfg["kind"] != want or cfg["variant"] != "diffusion":
                raise BundleError(f"{folder / g / kind}: a {cfg['kind']} {cfg['variant']} model, expected the {want} "
                                  f"diffusion model")
        if s["ddm"].commit > models["ddm"].future:
            raise BundleError(f"{folder / g / 'ddm'}: predicts {models['ddm'].future} steps, fewer than ddm.commit = "
                              f"{s['ddm'].commit}")
        garments[g] = GarmentModels(template, models["dpm"], models["ddm"])
    return Bundle(folder, manifest, s["seed"], s["simulate"], s["fuse"], s["dpm"], s["plan"], s["ddm"], s["deploy"],
                  garments)


def bundle_size(manifest: dict) -> tuple[int, int]:
    """(number of files, total bytes) of a bundle, manifest excluded."""
    files = manifest["files"]
    return len(files), int(sum(v["bytes"] for v in files.values()))

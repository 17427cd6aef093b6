"""Deterministic, atomic .npz files and manifest.json: the on-disk form of every stage output."""
from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

_EPOCH = (1980, 1, 1, 0, 0, 0)


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> str:
    """Write arrays to path atomically and byte-reproducibly; returns the file's sha256.

    np.savez stamps the current time into the zip, so identical data would give different
    bytes; here every member has a fixed date and the file appears only when complete.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED) as zf:
                for name in sorted(arrays):
                    # Not ascontiguousarray: it would turn 0-d string scalars into 1-element vectors.
                    arr = np.asarray(arrays[name])
                    buf = io.BytesIO()
                    np.lib.format.write_array(buf, arr if arr.flags.c_contiguous else arr.copy(order="C"),
                                              allow_pickle=False)
                    info = zipfile.ZipInfo(name + ".npy", date_time=_EPOCH)
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.external_attr = 0o644 << 16  # fixed permissions: the umask must not reach the bytes
                    zf.writestr(info, buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        digest = sha256_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return digest


def read_npz(path: str | Path) -> dict[str, np.ndarray]:
    """Load every array of an .npz (no pickles)."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_text(path: str | Path, text: str) -> None:
    """Write a text file atomically (temporary name, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_json(path: str | Path, obj) -> None:
    """Write JSON atomically (sorted keys, so equal content gives equal bytes)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)


def read_manifest(folder: str | Path, verify: bool = True) -> dict:
    """Read a stage output's manifest.json and check every listed shard's sha256."""
    folder = Path(folder)
    path = folder / "manifest.json"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no manifest (run the stage that writes {folder})")
    manifest = json.loads(path.read_text())
    if verify:
        for name, digest in manifest.get("sha256", {}).items():
            f = folder / name
            if not f.exists():
                raise ValueError(f"{f}: listed in the manifest but missing")
            if sha256_file(f) != digest:
                raise ValueError(f"{f}: sha256 does not match the manifest (file changed or corrupt)")
    return manifest

"""Request bodies on the wire: JSON (arrays as nested lists) or NPZ (compact, for large clouds).

An NPZ body is a zip of .npy members, read with allow_pickle=False. The member `request` (a 0-d
unicode array) holds the request's non-array fields as JSON; every other member is an array placed
at its dotted path, e.g. `observation.points`, `goal.mesh`, `history.0.points`. The same request in
either form validates to the same thing. Sizes are checked before anything is unpacked.
"""
from __future__ import annotations

import io
import json
import re
import zipfile

import numpy as np

from .schema import RequestError, one_line

JSON = "application/json"
NPZ = "application/x-npz"
META = "request"
MAX_MEMBERS = 256
MAX_INDEX = 64
_KEY = re.compile(r"^[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)*$")


def decode_body(body: bytes, content_type: str | None, max_bytes: int):
    """The request object of a body (dict for a well-formed one), or RequestError 400 / 413 / 415."""
    ct = (content_type or "").split(";")[0].strip().lower()
    if ct not in (JSON, NPZ):
        raise RequestError(415, f"Content-Type {ct or '(none)'!s}: send {JSON} or {NPZ}")
    if not body:
        raise RequestError(400, f"empty body: send a request as {JSON} or {NPZ}")
    return decode_json(body) if ct == JSON else decode_npz(body, max_bytes)


def decode_json(body: bytes):
    try:
        return json.loads(body)
    except RecursionError:
        raise RequestError(400, "body: JSON nested too deeply") from None
    except json.JSONDecodeError as err:
        raise RequestError(400, f"body is not valid JSON ({err.msg} at line {err.lineno} column {err.colno})") from None
    except (UnicodeDecodeError, ValueError) as err:
        raise RequestError(400, f"body is not valid JSON ({type(err).__name__})") from None


def _place(obj: dict, key: str, value) -> None:
    """Put value at the dotted path key of obj (digits index lists, which grow as needed)."""
    parts = key.split(".")
    node = obj
    for k, part in enumerate(parts):
        last = k == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= MAX_INDEX:
                raise RequestError(400, f"NPZ member {key!r}: {part!r} is not a list index below {MAX_INDEX}")
            slot = int(part)
            node.extend({} for _ in range(slot + 1 - len(node)))
        elif isinstance(node, dict):
            slot = part
            if last and part in node:
                raise RequestError(400, f"NPZ member {key!r} conflicts with the request's fields")
            if not last and part not in node:
                node[part] = [] if parts[k + 1].isdigit() else {}
        else:
            raise RequestError(400, f"NPZ member {key!r} conflicts with the request's fields")
        if last:
            node[slot] = value
        else:
            node = node[slot]


def decode_npz(body: bytes, max_bytes: int) -> dict:
    """The request object of an NPZ body (no pickles; members may unpack to at most max_bytes)."""
    try:
        zf = zipfile.ZipFile(io.BytesIO(body))
        infos = zf.infolist()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError):
        raise RequestError(400, "body is not an NPZ (zip) archive") from None
    if len(infos) > MAX_MEMBERS:
        raise RequestError(400, f"NPZ body has {len(infos)} members, at most {MAX_MEMBERS}")
    unpacked = sum(i.file_size for i in infos)
    if unpacked > max_bytes:
        raise RequestError(413, f"NPZ body unpacks to {unpacked} bytes, more than deploy.max_body_bytes = {max_bytes}")
    arrays = {}
    for info in infos:
        name = info.filename
        key = name[:-4] if name.endswith(".npy") else ""
        if not _KEY.match(key):
            raise RequestError(400, f"NPZ member {one_line(name, 60)!r}: expected <dotted.name>.npy")
        try:
            with zf.open(info) as fh:
                arrays[key] = np.lib.format.read_array(fh, allow_pickle=False)
        except Exception as err:  # header, pickle refusal, zip and decompression errors: a malformed member
            raise RequestError(400, f"NPZ member {name!r} is not a readable array ({type(err).__name__}: "
                                    f"{one_line(str(err), 80)})") from None
    meta = {}
    if META in arrays:
        m = arrays.pop(META)
        if m.dtype.kind != "U" or m.ndim != 0:
            raise RequestError(400, f"NPZ member {META!r} must be a 0-d string holding the request's JSON fields")
        meta = decode_json(str(m).encode())
        if not isinstance(meta, dict):
            raise RequestError(400, f"NPZ member {META!r} must hold a JSON object")
    for key in sorted(arrays):
        _place(meta, key, arrays[key])
    return meta


_ARRAY = object()


def _split(obj, prefix: str, arrays: dict):
    """obj with its arrays moved to arrays under their dotted paths (None left in lists in their place)."""
    if isinstance(obj, np.ndarray):
        arrays[prefix] = obj
        return _ARRAY
    join = (lambda k: f"{prefix}.{k}") if prefix else str  # noqa: E731
    if isinstance(obj, dict):
        return {k: r for k, v in obj.items() if (r := _split(v, join(k), arrays)) is not _ARRAY}
    if isinstance(obj, (list, tuple)):
        return [None if (r := _split(v, join(i), arrays)) is _ARRAY else r for i, v in enumerate(obj)]
    return obj


def encode_npz(request: dict) -> bytes:
    """An NPZ body of a request whose arrays are numpy arrays (the inverse of decode_npz)."""
    arrays: dict = {}
    meta = _split(request, "", arrays)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        members = {META: np.array(json.dumps(meta, default=_jsonable)), **arrays}
        for key, arr in members.items():
            b = io.BytesIO()
            np.lib.format.write_array(b, np.ascontiguousarray(arr) if arr.ndim else arr, allow_pickle=False)
            zf.writestr(f"{key}.npy", b.getvalue())
    return buf.getvalue()


def _jsonable(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def encode_json(request: dict) -> bytes:
    """A JSON body of a request (numpy arrays as nested lists)."""
    return json.dumps(request, default=_jsonable).encode()

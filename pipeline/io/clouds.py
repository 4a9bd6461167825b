"""Reading users' point clouds: PCD (ascii / binary) and PLY (ascii / binary little- or big-endian).

`read_cloud(path) -> (points (N, 3) float32, intensity (N,) float32 or None)`. Only the vertex
x, y, z (and an `intensity` field when present) are read; other fields are skipped."""
from __future__ import annotations

from pathlib import Path

import numpy as np

_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4",
              ("I", 8): "i8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}
_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def read_cloud(path) -> tuple[np.ndarray, np.ndarray | None]:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".pcd":
        return _read_pcd(path)
    if suffix == ".ply":
        return _read_ply(path)
    raise ValueError(f"{path}: unsupported point cloud format {suffix!r} (use .pcd or .ply)")


def _split(path: Path, data: bytes, marker: bytes) -> tuple[list[str], bytes]:
    end = data.find(marker)
    if end < 0:
        raise ValueError(f"{path}: malformed header (no {marker.decode().strip()!r} line)")
    line_end = data.find(b"\n", end)
    line_end = len(data) if line_end < 0 else line_end + 1
    header = data[:line_end].decode("ascii", errors="replace").splitlines()
    return [h.strip() for h in header if h.strip()], data[line_end:]


def _columns(path, names, array) -> tuple[np.ndarray, np.ndarray | None]:
    for axis in ("x", "y", "z"):
        if axis not in names:
            raise ValueError(f"{path}: the cloud has no {axis!r} field (fields: {names})")
    points = np.stack([np.asarray(array[a], dtype=np.float32) for a in "xyz"], axis=1)
    intensity = np.asarray(array["intensity"], dtype=np.float32) if "intensity" in names else None
    return points, intensity


def _read_pcd(path: Path):
    data = path.read_bytes()
    header, body = _split(path, data, b"DATA")
    meta = {}
    for line in header:
        if line.startswith("#"):
            continue
        key, *vals = line.split()
        meta[key.upper()] = vals
    try:
        names = meta["FIELDS"]
        sizes = [int(s) for s in meta["SIZE"]]
        types = meta["TYPE"]
        counts = [int(c) for c in meta.get("COUNT", ["1"] * len(names))]
        n_points = int(meta["POINTS"][0])
        mode = meta["DATA"][0].lower()
    except (KeyError, IndexError, ValueError) as err:
        raise ValueError(f"{path}: malformed PCD header ({err})") from None
    if any(c != 1 for c in counts):
        # fields with COUNT > 1 are flattened into name_0, name_1, ...
        flat = []
        for name, size, typ, count in zip(names, sizes, types, counts):
            flat += [(f"{name}_{k}" if count > 1 else name, size, typ) for k in range(count)]
    else:
        flat = list(zip(names, sizes, types))
    try:
        dtype = np.dtype([(n, "<" + _PCD_TYPES[(t, s)]) for n, s, t in flat])
    except KeyError as err:
        raise ValueError(f"{path}: unsupported PCD field type {err}") from None
    if mode == "ascii":
        values = np.loadtxt(body.decode("ascii").splitlines(), dtype=np.float64, ndmin=2) \
            if n_points else np.zeros((0, len(flat)))
        if values.shape != (n_points, len(flat)):
            raise ValueError(f"{path}: expected {n_points} rows of {len(flat)} values, got {values.shape}")
        array = {n: values[:, k] for k, (n, _, _) in enumerate(flat)}
    elif mode == "binary":
        if len(body) < n_points * dtype.itemsize:
            raise ValueError(f"{path}: truncated binary PCD ({len(body)} bytes for {n_points} points)")
        array = np.frombuffer(body, dtype=dtype, count=n_points)
    else:
        raise ValueError(f"{path}: PCD DATA {mode!r} is not supported (ascii or binary)")
    return _columns(path, [n for n, _, _ in flat], array)


def _read_ply(path: Path):
    data = path.read_bytes()
    header, body = _split(path, data, b"end_header")
    if not header or header[0] != "ply":
        raise ValueError(f"{path}: not a PLY file")
    fmt, elements, current = None, [], None
    for line in header[1:]:
        parts = line.split()
        if parts[0] == "format":
            fmt = parts[1]
        elif parts[0] == "element":
            current = (parts[1], int(parts[2]), [])
            elements.append(current)
        elif parts[0] == "property" and current is not None:
            if parts[1] == "list":
                current[2].append((parts[-1], None))
            else:
                current[2].append((parts[2], _PLY_TYPES.get(parts[1])))
    if not elements or elements[0][0] != "vertex":
        raise ValueError(f"{path}: PLY without a leading 'vertex' element")
    _, n_vertex, props = elements[0]
    if any(t is None for _, t in props):
        raise ValueError(f"{path}: list or unknown property types in the vertex element")
    names = [n for n, _ in props]
    if fmt == "ascii":
        lines = body.decode("ascii").splitlines()[:n_vertex]
        values = np.loadtxt(lines, dtype=np.float64, ndmin=2) if n_vertex else np.zeros((0, len(props)))
        array = {n: values[:, k] for k, n in enumerate(names)}
    elif fmt in ("binary_little_endian", "binary_big_endian"):
        order = "<" if fmt == "binary_little_endian" else ">"
        dtype = np.dtype([(n, order + t) for n, t in props])
        if len(body) < n_vertex * dtype.itemsize:
            raise ValueError(f"{path}: truncated binary PLY")
        array = np.frombuffer(body, dtype=dtype, count=n_vertex)
    else:
        raise ValueError(f"{path}: unknown PLY format {fmt!r}")
    return _columns(path, names, array)

"""Reading users' point clouds: PCD (ascii / binary) and PLY (ascii / binary little- or big-endian).

`read_cloud(path) -> (points (N, 3) float32, intensity (N,) float32 or None)`. Only the vertex
x, y, z (and an `intensity` field when present) are read; other fields are skipped. A malformed or
inconsistent file (header that does not parse, fewer points than it declares, values that are not
numbers) raises sim.errors.UserError naming the file; NaN/inf coordinates are returned as they are
(`finite_rows`, which pipeline.detect.ground.sanitize_points and the LiCamPose importer use, drops
them with a warning)."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from sim.errors import UserError


def finite_rows(xyz: np.ndarray, name, stacklevel: int = 2) -> np.ndarray:
    """(N,) mask of the rows with finite x, y, z, warning (naming `name`, with the count) when
    some are not. The documented fallback of every reader of users' clouds (docs/detection.md):
    LiDAR drivers write NaN for missing returns, so such rows are dropped, never kept (they would
    poison every range and crop downstream) and never an error."""
    finite = np.isfinite(np.asarray(xyz)[:, :3]).all(axis=1)
    if not finite.all():
        warnings.warn(f"{name}: dropped {int((~finite).sum())} of {len(finite)} points with non-finite "
                      "coordinates", RuntimeWarning, stacklevel=stacklevel + 1)
    return finite

_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4",
              ("I", 8): "i8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}
_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def read_cloud(path) -> tuple[np.ndarray, np.ndarray | None]:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".pcd":
        return _read_pcd(path)
    if suffix == ".ply":
        return _read_ply(path)
    raise UserError(f"{path}: unsupported point cloud format {suffix!r} (use .pcd or .ply)")


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as err:
        raise UserError(f"{path}: cannot read ({err.strerror or err})") from None


def _split(path: Path, data: bytes, marker: bytes) -> tuple[list[str], bytes]:
    end = data.find(marker)
    if end < 0:
        raise UserError(f"{path}: malformed header (no {marker.decode().strip()!r} line)")
    line_end = data.find(b"\n", end)
    line_end = len(data) if line_end < 0 else line_end + 1
    header = data[:line_end].decode("ascii", errors="replace").splitlines()
    return [h.strip() for h in header if h.strip()], data[line_end:]


def _ascii_rows(path: Path, body: bytes, n_rows: int, n_cols: int, what: str) -> np.ndarray:
    """The first `n_rows` non-empty lines of an ASCII body as an (n_rows, n_cols) float array."""
    try:
        lines = [ln for ln in body.decode("ascii").splitlines() if ln.strip()]
    except UnicodeDecodeError as err:
        raise UserError(f"{path}: the ASCII body holds a non-ASCII byte at offset {err.start}") from None
    if len(lines) < n_rows:
        raise UserError(f"{path}: the header declares {n_rows} {what}, the file holds {len(lines)}")
    if n_rows == 0:
        return np.zeros((0, n_cols))
    try:
        values = np.loadtxt(lines[:n_rows], dtype=np.float64, ndmin=2)
    except ValueError as err:
        raise UserError(f"{path}: {what} that are not numbers ({str(err).splitlines()[0]})") from None
    if values.shape != (n_rows, n_cols):
        raise UserError(f"{path}: expected {n_rows} rows of {n_cols} values, got {values.shape}")
    return values


def _columns(path, names, array) -> tuple[np.ndarray, np.ndarray | None]:
    for axis in ("x", "y", "z"):
        if axis not in names:
            raise UserError(f"{path}: the cloud has no {axis!r} field (fields: {names})")
    points = np.stack([np.asarray(array[a], dtype=np.float32) for a in "xyz"], axis=1).reshape(-1, 3)
    intensity = np.asarray(array["intensity"], dtype=np.float32) if "intensity" in names else None
    return points, intensity


def _dtype(path, fields, order: str) -> np.dtype:
    names = [n for n, _ in fields]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError(f"{path}: field {dup[0]!r} declared twice")
    return np.dtype([(n, order + t) for n, t in fields])


def _read_pcd(path: Path):
    data = _read_bytes(path)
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
    except KeyError as err:
        raise UserError(f"{path}: malformed PCD header (no {err.args[0]} line)") from None
    except (IndexError, ValueError) as err:
        raise UserError(f"{path}: malformed PCD header ({err})") from None
    if not len(names) == len(sizes) == len(types) == len(counts):
        raise UserError(f"{path}: malformed PCD header (FIELDS, SIZE, TYPE and COUNT differ in length)")
    if n_points < 0 or min(counts, default=1) < 1:
        raise UserError(f"{path}: malformed PCD header (negative POINTS or COUNT)")
    if any(c != 1 for c in counts):
        # fields with COUNT > 1 are flattened into name_0, name_1, ...
        flat = []
        for name, size, typ, count in zip(names, sizes, types, counts):
            flat += [(f"{name}_{k}" if count > 1 else name, size, typ) for k in range(count)]
    else:
        flat = list(zip(names, sizes, types))
    try:
        dtype = _dtype(path, [(n, _PCD_TYPES[(t, s)]) for n, s, t in flat], "<")
    except KeyError as err:
        raise UserError(f"{path}: unsupported PCD field type {err}") from None
    if mode == "ascii":
        values = _ascii_rows(path, body, n_points, len(flat), "points")
        array = {n: values[:, k] for k, (n, _, _) in enumerate(flat)}
    elif mode == "binary":
        if len(body) < n_points * dtype.itemsize:
            raise UserError(f"{path}: truncated binary PCD ({len(body)} bytes for {n_points} points "
                            f"of {dtype.itemsize} bytes)")
        array = np.frombuffer(body, dtype=dtype, count=n_points)
    else:
        raise UserError(f"{path}: PCD DATA {mode!r} is not supported (ascii or binary)")
    return _columns(path, [n for n, _, _ in flat], array)


def _ply_header(path: Path, header: list[str]):
    """(format, [(element name, count, [(property name, numpy type or None for lists)])])."""
    if not header or header[0] != "ply":
        raise UserError(f"{path}: not a PLY file (first line is not 'ply')")
    fmt, elements, current = None, [], None
    for number, line in enumerate(header[1:], start=2):
        parts = line.split()
        bad = f"{path}: header line {number} {line!r}"
        if parts[0] == "format":
            if len(parts) < 2:
                raise UserError(f"{bad}: a format line needs the format name")
            fmt = parts[1]
        elif parts[0] == "element":
            if len(parts) != 3:
                raise UserError(f"{bad}: an element line is 'element <name> <count>'")
            try:
                count = int(parts[2])
            except ValueError:
                count = -1
            if count < 0:
                raise UserError(f"{bad}: the element count must be a whole number >= 0")
            current = (parts[1], count, [])
            elements.append(current)
        elif parts[0] == "property":
            if current is None:
                raise UserError(f"{bad}: a property before any element")
            if len(parts) >= 2 and parts[1] == "list":
                if len(parts) != 5:
                    raise UserError(f"{bad}: a list property is 'property list <count type> <type> <name>'")
                current[2].append((parts[4], None))
            elif len(parts) != 3:
                raise UserError(f"{bad}: a property line is 'property <type> <name>'")
            elif parts[1] not in _PLY_TYPES:
                raise UserError(f"{bad}: unknown property type {parts[1]!r}")
            else:
                current[2].append((parts[2], _PLY_TYPES[parts[1]]))
    return fmt, elements


def _read_ply(path: Path):
    data = _read_bytes(path)
    header, body = _split(path, data, b"end_header")
    fmt, elements = _ply_header(path, header)
    if not elements or elements[0][0] != "vertex":
        raise UserError(f"{path}: PLY without a leading 'vertex' element")
    _, n_vertex, props = elements[0]
    if any(t is None for _, t in props):
        raise UserError(f"{path}: list properties in the vertex element are not supported")
    names = [n for n, _ in props]
    if fmt == "ascii":
        _dtype(path, props, "<")
        values = _ascii_rows(path, body, n_vertex, len(props), "vertices")
        array = {n: values[:, k] for k, n in enumerate(names)}
    elif fmt in ("binary_little_endian", "binary_big_endian"):
        dtype = _dtype(path, props, "<" if fmt == "binary_little_endian" else ">")
        if len(body) < n_vertex * dtype.itemsize:
            raise UserError(f"{path}: truncated binary PLY (the header declares {n_vertex} vertices of "
                            f"{dtype.itemsize} bytes, the body holds {len(body)} bytes)")
        array = np.frombuffer(body, dtype=dtype, count=n_vertex)
    else:
        raise UserError(f"{path}: unknown PLY format {fmt!r}")
    return _columns(path, names, array)

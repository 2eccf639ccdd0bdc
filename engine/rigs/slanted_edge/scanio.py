"""Reading and writing range grids (thesis ch. 4: a scan "saved as a range image retaining the
individual scan lines", §4.2.2).

A range grid is a float64 array ``(H, W, 3)`` in mm with NaN (all three coordinates) for holes,
row 0 at the top (see :mod:`engine.rigs.slanted_edge.mtf`). Supported files:

``.ply`` *range grid* (the Stanford convention)
    ``obj_info num_cols W`` and ``obj_info num_rows H`` in the header, ``element vertex K`` with
    scalar properties ``x``, ``y``, ``z`` (any PLY scalar type; other properties are ignored)
    and ``element range_grid H*W`` with one list property (``property list uchar int
    vertex_indices``). The cells are in row-major order, row 0 being the top row; each cell
    lists 0 vertices (a hole) or 1 vertex index. ``ascii``, ``binary_little_endian`` and
    ``binary_big_endian``. Further elements (e.g. faces) are allowed and skipped.
``.ply`` *point list*
    No ``range_grid`` element but ``num_cols``/``num_rows`` and exactly ``H*W`` vertices in
    row-major order (row 0 on top). Holes are vertices with a NaN coordinate, vertices exactly
    at ``(0, 0, 0)`` (the scanner's origin, which no real sample can be: the usual exporter
    convention) or, when the vertex has a ``valid`` property, those with ``valid == 0``.
``.npy``
    An ``(H, W, 3)`` floating-point array in mm, NaN for holes (loaded with
    ``allow_pickle=False``).

Any NaN coordinate makes a hole (all three coordinates become NaN); infinite coordinates are
an error. Every problem is a :class:`~engine.errors.BadInput` naming the file, the element or
field, the value and what is allowed.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...atomic import atomic_path
from ...errors import BadInput

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")


@dataclass
class _Prop:
    name: str
    dtype: str  # numpy type code without byte order, e.g. "f4"
    count_dtype: str | None = None  # list properties: type of the count


@dataclass
class _Element:
    name: str
    count: int
    props: list[_Prop]


@dataclass
class _Header:
    fmt: str
    elements: list[_Element]
    obj_info: dict[str, str]
    body_offset: int


def _mixed_list_error(ew: str) -> BadInput:
    return BadInput(
        f"{ew}: has a list property together with other properties; only elements "
        "of scalar properties or of one list property are supported"
    )


def _parse_header(data: bytes, where: str) -> _Header:
    if not data.startswith(b"ply"):
        raise BadInput(f"{where}: not a PLY file (it must start with the line 'ply')")
    end = data.find(b"end_header")
    if end < 0:
        raise BadInput(f"{where}: PLY header has no 'end_header' line")
    nl = data.find(b"\n", end)
    if nl < 0:
        raise BadInput(f"{where}: PLY header ends without a newline after 'end_header'")
    try:
        text = data[:end].decode("ascii")
    except UnicodeDecodeError:
        raise BadInput(f"{where}: PLY header is not ASCII text") from None
    fmt = None
    elements: list[_Element] = []
    obj_info: dict[str, str] = {}
    for lineno, raw in enumerate(text.splitlines()[1:], start=2):
        tok = raw.split()
        if not tok or tok[0] in ("comment",):
            continue
        key = tok[0]
        if key == "format":
            if len(tok) != 3 or tok[1] not in _FORMATS:
                raise BadInput(
                    f"{where}: header line {lineno}: format {' '.join(tok[1:])!r}; use one of "
                    + ", ".join(_FORMATS)
                    + " (version 1.0)"
                )
            fmt = tok[1]
        elif key == "obj_info":
            if len(tok) >= 3:
                obj_info[tok[1]] = tok[2]
        elif key == "element":
            if len(tok) != 3 or not tok[2].isdigit():
                raise BadInput(
                    f"{where}: header line {lineno}: {raw.strip()!r}; use 'element NAME COUNT'"
                )
            elements.append(_Element(tok[1], int(tok[2]), []))
        elif key == "property":
            if not elements:
                raise BadInput(f"{where}: header line {lineno}: property before any element")
            if len(tok) == 5 and tok[1] == "list":
                ct, it = tok[2], tok[3]
                if ct not in _PLY_TYPES or it not in _PLY_TYPES:
                    raise BadInput(
                        f"{where}: header line {lineno}: list types {ct!r}, {it!r}; use PLY "
                        "scalar types (uchar, int, float, ...)"
                    )
                if _PLY_TYPES[ct][0] == "f":
                    raise BadInput(
                        f"{where}: header line {lineno}: list count type {ct!r} must be an "
                        "integer type"
                    )
                elements[-1].props.append(_Prop(tok[4], _PLY_TYPES[it], _PLY_TYPES[ct]))
            elif len(tok) == 3:
                if tok[1] not in _PLY_TYPES:
                    raise BadInput(
                        f"{where}: header line {lineno}: property type {tok[1]!r}; use one of "
                        + ", ".join(sorted(set(_PLY_TYPES)))
                    )
                elements[-1].props.append(_Prop(tok[2], _PLY_TYPES[tok[1]]))
            else:
                raise BadInput(
                    f"{where}: header line {lineno}: {raw.strip()!r}; use 'property TYPE NAME' "
                    "or 'property list COUNT_TYPE ITEM_TYPE NAME'"
                )
        elif key in ("ply", "obj_info"):
            continue
        else:
            raise BadInput(f"{where}: header line {lineno}: unknown keyword {key!r}")
    if fmt is None:
        raise BadInput(f"{where}: PLY header has no 'format' line")
    return _Header(fmt, elements, obj_info, nl + 1)


# --------------------------------------------------------------------------------------------
# list elements: record starts by pointer doubling (vectorised, no Python loop over records)
# --------------------------------------------------------------------------------------------


def _record_starts(step: np.ndarray, n: int, where: str) -> tuple[np.ndarray, int]:
    """Starts of ``n`` consecutive variable-length records and the end of the last one.

    ``step[p]`` is the length of a record starting at position ``p`` (in bytes or tokens). The
    orbit ``0, next(0), next(next(0)), …`` is found by pointer doubling: ``log2(n)`` gathers
    over the buffer instead of a Python loop over the records.
    """
    size = step.size
    idx_t = np.int32 if size < 2**31 - 2 else np.int64
    jump = np.minimum(np.arange(size, dtype=np.int64) + step, size).astype(idx_t)
    jump = np.append(jump, idx_t(size))  # sentinel: past the end stays there
    starts = np.zeros(1, dtype=idx_t)
    while starts.size < n:
        more = jump[starts[: n - starts.size]]
        starts = np.concatenate([starts, more])
        if starts.size < n:
            jump = jump[jump]
    if n and (starts[-1] >= size):
        raise BadInput(f"{where}: the data ends before the last record")
    end = int(starts[-1]) + int(step[int(starts[-1])]) if n else 0
    if end > size:
        raise BadInput(f"{where}: the data ends inside the last record")
    return starts.astype(np.int64), end


def _uint_at_every_byte(buf: np.ndarray, nbytes: int, big: bool) -> np.ndarray:
    """The unsigned integer of ``nbytes`` bytes starting at every byte position of ``buf``."""
    n = buf.size - nbytes + 1
    if n <= 0:
        return np.zeros(0, dtype=np.int64)
    if nbytes == 1:
        return buf.astype(np.int32)
    out = np.zeros(n, dtype=np.int64)
    for k in range(nbytes):
        shift = 8 * (nbytes - 1 - k) if big else 8 * k
        out |= buf[k : k + n].astype(np.int64) << shift
    return out


def _read_binary(data: bytes, hdr: _Header, where: str) -> dict[str, dict[str, np.ndarray]]:
    big = hdr.fmt == "binary_big_endian"
    bo = ">" if big else "<"
    pos = hdr.body_offset
    out: dict[str, dict[str, np.ndarray]] = {}
    for el in hdr.elements:
        if "vertex" in out and ("range_grid" in out or not _has(hdr, "range_grid")):
            break  # later elements (faces, ...) are not needed
        lists = [p for p in el.props if p.count_dtype is not None]
        ew = f"{where}: element {el.name!r}"
        if not lists:
            dt = np.dtype([(p.name, bo + p.dtype) for p in el.props])
            nbytes = dt.itemsize * el.count
            if pos + nbytes > len(data):
                raise BadInput(
                    f"{ew}: the file ends after {len(data) - pos} of the {nbytes} bytes of its "
                    f"{el.count} records (truncated file?)"
                )
            rec = np.frombuffer(data, dtype=dt, count=el.count, offset=pos)
            out[el.name] = {p.name: rec[p.name] for p in el.props}
            pos += nbytes
        elif len(el.props) == 1:
            p = el.props[0]
            csz = np.dtype(p.count_dtype).itemsize
            isz = np.dtype(p.dtype).itemsize
            buf = np.frombuffer(data, dtype=np.uint8, offset=pos)
            cnt_at = _uint_at_every_byte(buf, csz, big)
            if p.count_dtype[0] == "i":  # signed count: negative values are invalid
                cnt_at = np.where(cnt_at >= 1 << (8 * csz - 1), -1, cnt_at)
            if el.count == 0:
                out[el.name] = {p.name + "_count": np.zeros(0, np.int64)}
                continue
            if cnt_at.size == 0:
                raise BadInput(f"{ew}: the file ends before its first record (truncated file?)")
            step = np.where(cnt_at < 0, 1, csz + isz * np.maximum(cnt_at, 0))
            starts, end = _record_starts(step, el.count, ew)
            counts = cnt_at[starts]
            if (counts < 0).any():
                k = int(np.argmax(counts < 0))
                raise BadInput(f"{ew}: record {k} has a negative list count")
            first = np.full(el.count, -1, dtype=np.int64)
            has = counts > 0
            if has.any():
                off = starts[has] + csz
                raw = np.stack([buf[off + k] for k in range(isz)], axis=1).copy()
                first[has] = raw.view(bo + p.dtype).ravel().astype(np.int64)
            out[el.name] = {p.name + "_count": counts, p.name + "_first": first}
            pos += end
        else:
            raise _mixed_list_error(ew)
    return out


def _read_ascii(data: bytes, hdr: _Header, where: str) -> dict[str, dict[str, np.ndarray]]:
    tokens = data[hdr.body_offset :].split()
    pos = 0
    out: dict[str, dict[str, np.ndarray]] = {}
    for el in hdr.elements:
        if "vertex" in out and ("range_grid" in out or not _has(hdr, "range_grid")):
            break  # later elements (faces, ...) are not needed
        lists = [p for p in el.props if p.count_dtype is not None]
        ew = f"{where}: element {el.name!r}"
        if not lists:
            n = len(el.props) * el.count
            if pos + n > len(tokens):
                raise BadInput(
                    f"{ew}: the file ends after {len(tokens) - pos} of its {n} values "
                    "(truncated file?)"
                )
            try:
                vals = np.array(tokens[pos : pos + n]).astype(np.float64)
            except ValueError:
                bad = next(t for t in tokens[pos : pos + n] if not _is_number(t))
                raise BadInput(
                    f"{ew}: value {bad.decode(errors='replace')!r} is not a number"
                ) from None
            vals = vals.reshape(el.count, len(el.props))
            # values take the declared type (a 'float' property is float32, as in binary)
            out[el.name] = {p.name: vals[:, k].astype(p.dtype) for k, p in enumerate(el.props)}
            pos += n
        elif len(el.props) == 1:
            p = el.props[0]
            # at most 2 tokens per record when every list has 0 or 1 entries; more is an error
            chunk = tokens[pos : pos + 2 * el.count + 1]
            try:
                vals = np.array(chunk).astype(np.float64) if chunk else np.zeros(0)
            except ValueError:
                vals = np.array([float(t) if _is_number(t) else np.nan for t in chunk])
            if el.count == 0:
                out[el.name] = {p.name + "_count": np.zeros(0, np.int64)}
                continue
            if vals.size == 0:
                raise BadInput(f"{ew}: the file ends before its first record (truncated file?)")
            cnt = np.where(np.isfinite(vals) & (vals >= 0) & (vals == np.round(vals)), vals, -1)
            step = np.where(cnt < 0, 1, 1 + np.maximum(cnt, 0)).astype(np.int64)
            starts, end = _record_starts(step, el.count, ew)
            counts = cnt[starts].astype(np.int64)
            if (counts < 0).any():
                k = int(np.argmax(counts < 0))
                raise BadInput(
                    f"{ew}: record {k} starts with {chunk[int(starts[k])].decode()!r}; a list "
                    "must start with its length (a non-negative integer)"
                )
            if (counts > 1).any():
                k = int(np.argmax(counts > 1))
                raise BadInput(
                    f"{ew}: record {k} lists {counts[k]} entries; a range grid cell lists 0 "
                    "or 1 vertex"
                )
            first = np.full(el.count, -1, dtype=np.int64)
            has = counts > 0
            if has.any():
                fv = vals[starts[has] + 1]
                if not (np.isfinite(fv) & (fv == np.round(fv))).all():
                    raise BadInput(f"{ew}: a vertex index is not an integer")
                first[has] = fv.astype(np.int64)
            out[el.name] = {p.name + "_count": counts, p.name + "_first": first}
            pos += end
        else:
            raise _mixed_list_error(ew)
    return out


def _has(hdr: _Header, name: str) -> bool:
    return any(e.name == name for e in hdr.elements)


def _is_number(t: bytes) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


def _grid_size(hdr: _Header, where: str) -> tuple[int, int]:
    sizes = []
    for key in ("num_rows", "num_cols"):
        if key not in hdr.obj_info:
            raise BadInput(
                f"{where}: PLY header has no 'obj_info {key} N'; a range grid needs both "
                "num_cols and num_rows"
            )
        v = hdr.obj_info[key]
        if not v.isdigit() or int(v) < 1:
            raise BadInput(f"{where}: obj_info {key} = {v!r}; need a positive integer")
        sizes.append(int(v))
    return sizes[0], sizes[1]


def _xyz(el: dict[str, np.ndarray], where: str) -> np.ndarray:
    missing = [k for k in ("x", "y", "z") if k not in el]
    if missing:
        raise BadInput(
            f"{where}: element 'vertex' has no property {', '.join(missing)}; it needs x, y, z"
        )
    return np.stack([el["x"], el["y"], el["z"]], axis=1).astype(np.float64)


def _check_inf(xyz: np.ndarray, where: str, what: str) -> None:
    inf = np.isinf(xyz)
    if inf.any():
        i, k = np.argwhere(inf)[0]
        raise BadInput(
            f"{where}: {what} {i} has {'xyz'[k]} = {xyz[i, k]}; coordinates must be finite "
            "(holes are NaN or empty cells)"
        )


def _read_ply(path: Path) -> np.ndarray:
    where = str(path)
    data = path.read_bytes()
    hdr = _parse_header(data, where)
    names = [e.name for e in hdr.elements]
    if "vertex" not in names:
        raise BadInput(f"{where}: PLY file has no 'vertex' element")
    rows, cols = _grid_size(hdr, where)
    els = _read_ascii(data, hdr, where) if hdr.fmt == "ascii" else _read_binary(data, hdr, where)
    vtx = els["vertex"]
    xyz = _xyz(vtx, where)
    k = xyz.shape[0]
    if "range_grid" in names:
        grid_el = next(e for e in hdr.elements if e.name == "range_grid")
        if grid_el.count != rows * cols:
            raise BadInput(
                f"{where}: element 'range_grid' has {grid_el.count} cells but num_rows × "
                f"num_cols = {rows} × {cols} = {rows * cols}"
            )
        if len(grid_el.props) != 1 or grid_el.props[0].count_dtype is None:
            raise BadInput(
                f"{where}: element 'range_grid' must have one list property "
                "('property list uchar int vertex_indices')"
            )
        pname = grid_el.props[0].name
        g = els["range_grid"]
        counts, first = g[pname + "_count"], g[pname + "_first"]
        if (counts > 1).any():
            c = int(np.argmax(counts > 1))
            raise BadInput(
                f"{where}: range_grid cell {c} (row {c // cols}, column {c % cols}) lists "
                f"{counts[c]} vertices; a cell lists 0 or 1 vertex"
            )
        has = counts == 1
        bad = has & ((first < 0) | (first >= k))
        if bad.any():
            c = int(np.argmax(bad))
            raise BadInput(
                f"{where}: range_grid cell {c} (row {c // cols}, column {c % cols}) lists vertex "
                f"{first[c]}; vertex indices must be 0..{k - 1}"
            )
        out = np.full((rows * cols, 3), np.nan)
        out[has] = xyz[first[has]]
        _check_inf(out, where, "range_grid cell")
    else:
        if k != rows * cols:
            raise BadInput(
                f"{where}: point-list PLY has {k} vertices but num_rows × num_cols = {rows} × "
                f"{cols} = {rows * cols}; add a range_grid element or write every grid cell"
            )
        _check_inf(xyz, where, "vertex")
        out = xyz.copy()
        hole = np.all(out == 0.0, axis=1)
        if "valid" in vtx:
            hole |= np.asarray(vtx["valid"]) == 0
        out[hole] = np.nan
    out[np.isnan(out).any(axis=1)] = np.nan
    return out.reshape(rows, cols, 3)


def _read_npy(path: Path) -> np.ndarray:
    where = str(path)
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise BadInput(f"{where}: not a plain numpy array file ({exc})") from None
    except OSError as exc:
        raise BadInput(f"{where}: cannot read as .npy ({exc})") from None
    if not isinstance(arr, np.ndarray):
        raise BadInput(f"{where}: holds {type(arr).__name__}; need one (H, W, 3) array")
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise BadInput(
            f"{where}: array of shape {arr.shape}; need a range grid of shape (H, W, 3) "
            "(rows, columns, xyz in mm)"
        )
    if not np.issubdtype(arr.dtype, np.floating):
        raise BadInput(
            f"{where}: array of dtype {arr.dtype}; need floating point (float32 or float64, "
            "in mm, NaN for holes)"
        )
    out = arr.astype(np.float64)
    inf = np.isinf(out)
    if inf.any():
        r, c, k = np.argwhere(inf)[0]
        raise BadInput(
            f"{where}: cell (row {r}, column {c}) has {'xyz'[k]} = {out[r, c, k]}; coordinates "
            "must be finite (NaN marks holes)"
        )
    out[np.isnan(out).any(axis=2)] = np.nan
    return out


def read_scan(path: str | os.PathLike) -> np.ndarray:
    """Read a range grid from a PLY range grid, a PLY point list or a ``.npy`` array.

    Parameters
    ----------
    path : str or os.PathLike
        ``.ply`` or ``.npy`` file (see the module docstring for the conventions).

    Returns
    -------
    numpy.ndarray
        ``(H, W, 3)`` float64 in mm, NaN for holes, row 0 at the top.

    Raises
    ------
    BadInput
        When the file is missing, malformed or holds something other than a range grid.
    """
    p = Path(path)
    if not p.is_file():
        raise BadInput(f"{p}: no such file")
    ext = p.suffix.lower()
    if ext == ".ply":
        return _read_ply(p)
    if ext == ".npy":
        return _read_npy(p)
    raise BadInput(f"{p}: unknown scan format {ext or '(no extension)'!r}; use .ply or .npy")


def write_range_grid_ply(
    path: str | os.PathLike,
    points: np.ndarray,
    binary: bool = True,
    *,
    big_endian: bool = False,
    double: bool = False,
) -> None:
    """Write a Stanford PLY range grid, atomically (temporary file + rename).

    Parameters
    ----------
    path : str or os.PathLike
        Output file.
    points : numpy.ndarray
        ``(H, W, 3)`` in mm, NaN for holes (which become empty cells).
    binary : bool
        Binary (default) or ASCII body.
    big_endian : bool
        ``binary_big_endian`` instead of ``binary_little_endian``.
    double : bool
        Write ``double`` coordinates; the default ``float`` (the Stanford convention) rounds to
        float32, about 6e-5 mm at 600 mm.
    """
    pts = np.asarray(points)
    if pts.ndim != 3 or pts.shape[2] != 3:
        raise BadInput(f"write_range_grid_ply: points of shape {pts.shape}; need (H, W, 3)")
    if not np.issubdtype(pts.dtype, np.floating):
        raise BadInput(f"write_range_grid_ply: points of dtype {pts.dtype}; need floating point")
    if np.isinf(pts).any():
        raise BadInput("write_range_grid_ply: points contain ±inf; use NaN for holes")
    rows, cols, _ = pts.shape
    flat = pts.reshape(-1, 3).astype(np.float64)
    valid = np.isfinite(flat).all(axis=1)
    xyz = flat[valid]
    k = xyz.shape[0]
    ftype = "double" if double else "float"
    fmt = ("binary_big_endian" if big_endian else "binary_little_endian") if binary else "ascii"
    header = (
        "ply\n"
        f"format {fmt} 1.0\n"
        "comment Acquisition Lab range grid (row 0 is the top row), mm\n"
        f"obj_info num_cols {cols}\n"
        f"obj_info num_rows {rows}\n"
        f"element vertex {k}\n"
        f"property {ftype} x\n"
        f"property {ftype} y\n"
        f"property {ftype} z\n"
        f"element range_grid {rows * cols}\n"
        "property list uchar int vertex_indices\n"
        "end_header\n"
    ).encode("ascii")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header)
            if binary:
                bo = ">" if big_endian else "<"
                fh.write(xyz.astype(bo + ("f8" if double else "f4")).tobytes())
                n = rows * cols
                before = np.concatenate([[0], np.cumsum(valid)[:-1]])  # full cells before
                starts = np.arange(n) + 4 * before
                buf = np.zeros(n + 4 * k, dtype=np.uint8)
                buf[starts] = valid
                idx = np.arange(k, dtype=bo + "i4").view(np.uint8).reshape(k, 4)
                off = starts[valid] + 1
                for b in range(4):
                    buf[off + b] = idx[:, b]
                fh.write(buf.tobytes())
            else:
                spec = "%.17g" if double else "%.9g"
                vals = xyz if double else xyz.astype(np.float32).astype(np.float64)
                lines = [f"{spec % a} {spec % b} {spec % c}" for a, b, c in vals.tolist()]
                fh.write(("\n".join(lines) + ("\n" if lines else "")).encode("ascii"))
                vidx = np.cumsum(valid) - 1
                cells = [
                    f"1 {i}" if v else "0"
                    for v, i in zip(valid.tolist(), vidx.tolist(), strict=True)
                ]
                fh.write(("\n".join(cells) + "\n").encode("ascii"))


__all__ = ["read_scan", "write_range_grid_ply"]

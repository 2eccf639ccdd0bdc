"""IES TM-25 ray files: read, write, far field, and a smoothed ray source for the rig.

A TM-25 file ("Ray File Format for the Description of the Emission Property of Light
Sources", IES TM-25-13, revised as ANSI/IES TM-25-20) lists the rays of a measured or
simulated source: start point (mm), direction, flux, optionally wavelength, Stokes parameters
and tristimulus values. This module reads and writes the binary layout below, computes the far
field of a ray set, turns a ray set into a luminaire of the light-source rig (:class:`RaySource`:
photons drawn from the rays with a smoothing kernel) and writes a fitted light field as a
ray file (:func:`model_to_rays`).

Byte layout implemented (all little-endian; ``i32`` signed 32-bit, ``u64`` unsigned 64-bit,
``f32`` IEEE single)::

    offset  size  type        field (TM-25-13 section)
    0       4     ASCII       file identifier "TM25" (4.7.1.1)
    4       4     i32         version: 2013 (TM-25-13); 2020 is accepted too (4.7.1.2)
    8       4     i32         creation method: 0 simulation, 1 measurement; -1 seen (4.7.1.3)
    12      4     f32         total luminous flux Φv, lm; NaN = unknown (4.7.1.4)
    16      4     f32         total radiant flux Φ, W; NaN = unknown (4.7.1.5)
    20      8     u64         number of rays (4.7.1.6)
    28      28    ASCII/NUL   file creation date and time, nominally ISO 8601 (4.7.1.7)
    56      4     i32         ray start position identifier (4.7.1.8)
    60      4     i32         spectral data identifier (4.7.1.9): 0 none, 1 one wavelength,
                              2 a wavelength per ray, 3 one spectral table shared by all rays,
                              4 several tables and a table index per ray
    64      4     f32         the single wavelength, nm (identifier 1) (4.7.1.10)
    68      4     f32         minimum wavelength, nm (4.7.1.11)
    72      4     f32         maximum wavelength, nm (4.7.1.12)
    76      4     i32         number of spectral tables (4.7.1.13)
    80      4     i32         number of additional ray data items per ray (4.7.1.14)
    84      4     i32         size of the additional text block, bytes (4.7.1.15)
    88      168   zero        reserved; the file header block ends at 256
    256     32    8 × i32     known data flags, each 0 or 1 (4.7.2): position, direction,
                              radiant flux, wavelength, luminous flux, Stokes, tristimulus,
                              spectrum index
    288     36000 9 × 4000    description strings (4.7.3.1-9), 1000 UTF-32LE code units each,
                              NUL padded: name of the light source, manufacturer, creator of
                              the source model, creator of the ray file, equipment/software,
                              camera, operation (current, temperature), additional
                              information, data reference
    36288   …     tables      spectral tables (4.7.4), one per table: i32 point count N, then N
                              pairs (f32 wavelength nm, f32 weight ≥ 0); the whole block is
                              zero padded to a multiple of 32 bytes
    …       512·k UTF-32LE    names of the k additional columns (4.7.5), 512 bytes each
    …       T     UTF-32LE    additional text block (4.7.6), T bytes (offset 84)
    …       n·4c  f32 rows    the rays, c columns of 4 bytes each, in this order:
                              x y z (mm), kx ky kz (direction, unit or not: normalised here),
                              radiant flux W (flag 3), wavelength nm (flag 4),
                              luminous flux lm (flag 5), S1 S2 S3 and the polarisation
                              ellipse's major axis x y z (flag 6), tristimulus X Z (flag 7),
                              spectrum index 1..M (flag 8), then the k additional columns

Sources (read, not copied): the field list and order of J. Muschaweck's public-domain C++
reference (github.com/JuliusMuschaweck/TM25RaySetTools, ``TM25Library/TM25_impl.h``, whose
field names carry the section numbers), L. Boxler's C# library
(github.com/LarryBoxler/IESTM25RayFiles, ``FileHeaderBlock.cs``: the 256-byte header block
with its 168 reserved bytes) and the format notes of the ``tm25ray`` Rust crate
(github.com/holg/tm25ray, ``docs/format.md``: offsets checked on vendor files). The IES text
itself is not public.

Where the sources disagree, or files in the wild do, the reader accepts both:

- Stokes columns: the C++ reference and the Rust notes read six (S1 S2 S3 + ellipse axis);
  the Rust notes say TM-25-20 added the ellipse axis, so a TM-25-13 writer may have written
  only S1 S2 S3. With the Stokes flag set, the file size decides between 6 and 3 columns.
- Spectrum index column: an i32 (Rust notes, vendor files) or an f32 (the C++ reference writes
  floats). Both are accepted (the bit patterns of small integers cannot be confused).
- Description strings: UTF-32LE per the sources; a block that is not valid UTF-32 is read as
  UTF-16LE (the layout some descriptions of the format give), then as Latin-1.
- The "unknown" NaN: written little-endian (``00 00 C0 7F`` and friends) by most, but one vendor
  writes its bytes reversed (``7F 80 00 01`` → the denormal 2.36e-38 when read little-endian);
  both read as unknown (``None``).
- Spectral tables are read whenever the count at offset 76 is > 0, whatever the identifier (as
  the C++ reference does); identifiers 3 and 4 require at least one.

Units: lengths in mm, radiant flux in W, luminous flux in lm, wavelengths in nm. The ray set's
``flux`` is the radiant flux column where there is one, else the luminous one
(``flux_unit`` ``"W"`` or ``"lm"``).
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import BadInput, read_input_bytes
from ..contract import RigVerb
from .photon_transport import _frame  # two tangents completing unit vectors (Duff et al.)

MAGIC = b"TM25"
VERSIONS = (2013, 2020)
HEADER_BLOCK = 256
FLAGS_BLOCK = 32
TEXT_FIELD_BYTES = 4000
DESCRIPTION_FIELDS = (
    "name",
    "manufacturer",
    "model_creator",
    "ray_file_creator",
    "equipment",
    "camera",
    "operation",
    "additional_info",
    "data_reference",
)
DESCRIPTION_START = HEADER_BLOCK + FLAGS_BLOCK  # 288
SPECTRA_START = DESCRIPTION_START + len(DESCRIPTION_FIELDS) * TEXT_FIELD_BYTES  # 36288
COLUMN_NAME_BYTES = 512
FLAG_NAMES = (
    "position",
    "direction",
    "radiant_flux",
    "wavelength",
    "luminous_flux",
    "stokes",
    "tristimulus",
    "spectrum_index",
)
SPECTRAL_IDS = {
    0: "none",
    1: "single wavelength",
    2: "wavelength per ray",
    3: "shared spectral table",
    4: "spectral table per ray (index)",
}
#: the reversed-byte NaN one vendor writes (``7F 80 00 01`` read little-endian)
_SWAPPED_NAN_BITS = 0x0100807F
_HEADER_FMT = "<4siiffQ28siifffiii"  # 88 bytes up to the reserved block


@dataclass
class TM25Header:
    """The header of a TM-25 file (module doc for the layout). Unknown floats are ``None``."""

    version: int = 2013
    creation_method: int = 0
    luminous_flux_lm: float | None = None
    radiant_flux_w: float | None = None
    n_rays: int = 0
    date: str = ""
    start_position: int = 0
    spectral_id: int = 0
    single_wavelength_nm: float | None = None
    min_wavelength_nm: float | None = None
    max_wavelength_nm: float | None = None
    flags: dict = field(default_factory=dict)  # FLAG_NAMES → bool
    description: dict = field(default_factory=dict)  # DESCRIPTION_FIELDS → str
    spectra: list = field(default_factory=list)  # [(wavelength nm (N,), weight (N,))]
    column_names: list = field(default_factory=list)  # additional columns
    additional_text: str = ""
    text_encoding: str = "utf-32-le"
    stokes_columns: int = 6
    ray_start: int = 0  # byte offset of the first ray record

    @property
    def spectral_data(self) -> str:
        return SPECTRAL_IDS.get(self.spectral_id, "?")

    @property
    def flux_unit(self) -> str:
        return "W" if self.flags.get("radiant_flux") else "lm"

    def to_json(self) -> dict:
        return {
            "version": self.version,
            "creation_method": self.creation_method,
            "luminous_flux_lm": self.luminous_flux_lm,
            "radiant_flux_w": self.radiant_flux_w,
            "n_rays": self.n_rays,
            "date": self.date,
            "start_position": self.start_position,
            "spectral_id": self.spectral_id,
            "spectral_data": self.spectral_data,
            "single_wavelength_nm": self.single_wavelength_nm,
            "min_wavelength_nm": self.min_wavelength_nm,
            "max_wavelength_nm": self.max_wavelength_nm,
            "flags": dict(self.flags),
            "description": dict(self.description),
            "spectra": [
                {"wavelength_nm": np.asarray(w).tolist(), "weight": np.asarray(v).tolist()}
                for w, v in self.spectra
            ],
            "column_names": list(self.column_names),
            "additional_text": self.additional_text,
            "text_encoding": self.text_encoding,
            "columns": column_names(self),
        }


@dataclass
class RaySet:
    """Rays of a TM-25 file: ``columns`` maps each column name (:func:`column_names`) to its
    values (float64; the spectrum index as int64); directions are unit vectors."""

    header: TM25Header
    columns: dict
    path: str = ""

    @property
    def n_rays(self) -> int:
        return int(len(self.columns["x"]))

    @property
    def positions(self) -> np.ndarray:
        return np.stack([self.columns[k] for k in ("x", "y", "z")], axis=1)

    @property
    def directions(self) -> np.ndarray:
        return np.stack([self.columns[k] for k in ("kx", "ky", "kz")], axis=1)

    @property
    def flux(self) -> np.ndarray:
        key = "radiant_flux" if "radiant_flux" in self.columns else "luminous_flux"
        return self.columns[key]

    @property
    def flux_unit(self) -> str:
        return self.header.flux_unit

    @property
    def total_flux(self) -> float:
        return float(np.sum(self.flux))

    def bounding_box(self) -> dict:
        p = self.positions
        if not len(p):
            return {"min_mm": [0.0] * 3, "max_mm": [0.0] * 3}
        return {"min_mm": p.min(axis=0).tolist(), "max_mm": p.max(axis=0).tolist()}


# ---------------------------------------------------------------------------------------------
# columns


def column_names(h: TM25Header) -> list[str]:
    """The ray record's columns, in file order, for the header's flags."""
    f = h.flags
    cols = ["x", "y", "z", "kx", "ky", "kz"]
    if f.get("radiant_flux"):
        cols.append("radiant_flux")
    if f.get("wavelength"):
        cols.append("wavelength")
    if f.get("luminous_flux"):
        cols.append("luminous_flux")
    if f.get("stokes"):
        cols += ["s1", "s2", "s3"]
        if h.stokes_columns == 6:
            cols += ["ellipse_x", "ellipse_y", "ellipse_z"]
    if f.get("tristimulus"):
        cols += ["tristimulus_x", "tristimulus_z"]
    if f.get("spectrum_index"):
        cols.append("spectrum_index")
    cols += [f"extra:{name}" for name in h.column_names]
    return cols


# ---------------------------------------------------------------------------------------------
# reading


def _unknown(value: float, raw: bytes) -> float | None:
    if math.isnan(value) or struct.unpack("<I", raw)[0] == _SWAPPED_NAN_BITS:
        return None
    return float(value)


def _decode_text(raw: bytes) -> tuple[str, str]:
    """A NUL-padded text field: UTF-32LE, else UTF-16LE, else Latin-1 (module doc)."""
    for enc, unit in (("utf-32-le", 4), ("utf-16-le", 2)):
        n = len(raw) // unit * unit
        units = [raw[i : i + unit] for i in range(0, n, unit)]
        end = next((i for i, u in enumerate(units) if not any(u)), len(units))
        try:
            return b"".join(units[:end]).decode(enc), enc
        except UnicodeDecodeError:
            continue
    return raw.split(b"\0", 1)[0].decode("latin-1"), "latin-1"


def _encode_text(text: str, size: int, where: str) -> bytes:
    data = text.encode("utf-32-le")
    if len(data) > size:
        raise BadInput(f"{where}: {len(text)} characters; allowed: at most {size // 4}")
    return data + b"\0" * (size - len(data))


def _need(data: bytes, end: int, path, what: str) -> None:
    if len(data) < end:
        raise BadInput(
            f"{path}: truncated file: {what} ends at byte {end:,} but the file has "
            f"{len(data):,} bytes; expected a complete TM-25 header (module "
            "engine.rigs.light_source.tm25 lists the layout)"
        )


def read_tm25_header(data: bytes, path="ray file") -> TM25Header:
    """Parse and check the header of a TM-25 file held in ``data`` (module doc)."""
    _need(data, HEADER_BLOCK + FLAGS_BLOCK, path, "the header and flag blocks")
    vals = struct.unpack_from(_HEADER_FMT, data, 0)
    magic, version, method, phi_v, phi, n_rays, date = vals[:7]
    start, spec_id, lam, lam_min, lam_max, n_spec, n_add, text_size = vals[7:]
    raw = lambda off: data[off : off + 4]  # noqa: E731
    problems = []
    if magic != MAGIC:
        raise BadInput(
            f"{path}: bytes 0-3 (file identifier) = {magic!r}; allowed: b'TM25' (an IES TM-25 "
            "ray file)"
        )
    if version not in VERSIONS:
        problems.append(
            f"{path}: header field version (byte 4) = {version}; allowed: 2013 (TM-25-13) or "
            "2020 (TM-25-20)"
        )
    flags_raw = struct.unpack_from("<8i", data, HEADER_BLOCK)
    for k, (name, v) in enumerate(zip(FLAG_NAMES, flags_raw, strict=True)):
        if v not in (0, 1):
            problems.append(
                f"{path}: known-data flag {name!r} (byte {HEADER_BLOCK + 4 * k}) = {v}; "
                "allowed: 0 or 1"
            )
    flags = {n: bool(v == 1) for n, v in zip(FLAG_NAMES, flags_raw, strict=True)}
    for name in ("position", "direction"):
        if flags_raw[FLAG_NAMES.index(name)] == 0:
            problems.append(
                f"{path}: known-data flag {name!r} = 0: a ray file without ray {name}s is not "
                "supported; allowed: 1 (every ray has x y z and kx ky kz)"
            )
    if not (flags["radiant_flux"] or flags["luminous_flux"]):
        problems.append(
            f"{path}: known-data flags 'radiant_flux' and 'luminous_flux' are both 0: the rays "
            "carry no flux; allowed: at least one of them 1"
        )
    if spec_id not in SPECTRAL_IDS:
        problems.append(
            f"{path}: header field spectral data identifier (byte 60) = {spec_id}; allowed: "
            + ", ".join(f"{k} ({v})" for k, v in SPECTRAL_IDS.items())
        )
    if spec_id == 2 and not flags["wavelength"]:
        problems.append(
            f"{path}: spectral data identifier 2 (a wavelength per ray) but the 'wavelength' "
            "flag is 0; allowed: flag 1 with identifier 2"
        )
    if spec_id == 4 and not flags["spectrum_index"]:
        problems.append(
            f"{path}: spectral data identifier 4 but the 'spectrum_index' flag is 0; allowed: "
            "flag 1 with identifier 4"
        )
    if spec_id in (3, 4) and n_spec < 1:
        problems.append(
            f"{path}: spectral data identifier {spec_id} needs spectral tables but header "
            f"field number of spectral tables (byte 76) = {n_spec}; allowed: >= 1"
        )
    if spec_id == 1 and not (lam > 0):
        problems.append(
            f"{path}: spectral data identifier 1 (one wavelength) but the single wavelength "
            f"(byte 64) = {lam}; allowed: a wavelength > 0 nm"
        )
    if n_spec < 0 or n_add < 0 or text_size < 0:
        problems.append(
            f"{path}: header counts (bytes 76, 80, 84) = {n_spec}, {n_add}, {text_size}; "
            "allowed: numbers >= 0"
        )
    if problems:
        raise BadInput(problems)
    h = TM25Header(
        version=version,
        creation_method=method,
        luminous_flux_lm=_unknown(phi_v, raw(12)),
        radiant_flux_w=_unknown(phi, raw(16)),
        n_rays=int(n_rays),
        date=date.split(b"\0", 1)[0].decode("latin-1").strip(),
        start_position=start,
        spectral_id=spec_id,
        single_wavelength_nm=_unknown(lam, raw(64)),
        min_wavelength_nm=_unknown(lam_min, raw(68)),
        max_wavelength_nm=_unknown(lam_max, raw(72)),
        flags=flags,
    )
    _need(data, SPECTRA_START, path, "the description block (nine 4000-byte strings)")
    encodings = set()
    for k, name in enumerate(DESCRIPTION_FIELDS):
        off = DESCRIPTION_START + k * TEXT_FIELD_BYTES
        text, enc = _decode_text(data[off : off + TEXT_FIELD_BYTES])
        h.description[name] = text
        if text:
            encodings.add(enc)
    h.text_encoding = "utf-32-le" if encodings <= {"utf-32-le"} else "+".join(sorted(encodings))
    pos = SPECTRA_START
    for t in range(n_spec):
        _need(data, pos + 4, path, f"spectral table {t + 1}'s point count")
        (npts,) = struct.unpack_from("<i", data, pos)
        if npts <= 0:
            raise BadInput(
                f"{path}: spectral table {t + 1} (byte {pos}): point count = {npts}; allowed: > 0"
            )
        _need(data, pos + 4 + 8 * npts, path, f"spectral table {t + 1} ({npts} points)")
        pairs = np.frombuffer(data, "<f4", 2 * npts, pos + 4).reshape(npts, 2).astype(float)
        bad = np.flatnonzero(~(pairs[:, 0] > 0) | ~(pairs[:, 1] >= 0))
        if len(bad):
            j = int(bad[0])
            raise BadInput(
                f"{path}: spectral table {t + 1}, point {j}: wavelength {pairs[j, 0]:g} nm, "
                f"weight {pairs[j, 1]:g}; allowed: wavelength > 0 and weight >= 0"
            )
        h.spectra.append((pairs[:, 0], pairs[:, 1]))
        pos += 4 + 8 * npts
    pos = SPECTRA_START + -(-(pos - SPECTRA_START) // 32) * 32  # zero padded to 32 bytes
    for c in range(n_add):
        _need(data, pos + COLUMN_NAME_BYTES, path, f"additional column name {c + 1}")
        h.column_names.append(_decode_text(data[pos : pos + COLUMN_NAME_BYTES])[0] or f"c{c}")
        pos += COLUMN_NAME_BYTES
    _need(data, pos + text_size, path, f"the additional text block ({text_size} bytes)")
    h.additional_text = _decode_text(data[pos : pos + text_size])[0]
    h.ray_start = pos + text_size
    _fit_record(h, len(data), path)
    return h


def _fit_record(h: TM25Header, size: int, path) -> None:
    """Check the file size against ``ray_start + n_rays × record`` (Stokes: 6 or 3 columns)."""
    body = size - h.ray_start
    options = [6, 3] if h.flags.get("stokes") else [6]
    for sc in options:
        h.stokes_columns = sc
        rec = 4 * len(column_names(h))
        if body == h.n_rays * rec:
            return
    h.stokes_columns = 6
    rec = 4 * len(column_names(h))
    cols = " ".join(column_names(h))
    have = body / rec
    if body < h.n_rays * rec:
        raise BadInput(
            f"{path}: truncated file: header field number of rays (byte 20) = {h.n_rays:,} "
            f"needs {h.n_rays * rec:,} bytes of {rec}-byte records ({cols}) from byte "
            f"{h.ray_start:,}, but only {body:,} bytes follow ({have:,.2f} records); "
            "expected the complete file"
        )
    raise BadInput(
        f"{path}: header field number of rays (byte 20) = {h.n_rays:,} disagrees with the file "
        f"size: {body:,} bytes of ray data follow byte {h.ray_start:,}, {have:,.2f} records of "
        f"{rec} bytes ({cols}); allowed: exactly number of rays × {rec} bytes"
    )


def read_tm25(path: str | Path) -> RaySet:
    """Read a TM-25 ray file; every problem is one :class:`BadInput` naming the file and field.

    Directions are normalised; non-finite values, negative fluxes, zero directions and spectrum
    indices outside 1..M are refused with the first ray that has them.
    """
    path = Path(path)
    data = read_input_bytes(path, "an IES TM-25 ray file")
    h = read_tm25_header(data, path)
    names = column_names(h)
    nc = len(names)
    rec = np.frombuffer(data, "<f4", h.n_rays * nc, h.ray_start).reshape(h.n_rays, nc)
    cols: dict = {}
    for j, name in enumerate(names):
        if name == "spectrum_index":
            cols[name] = _spectrum_index(rec[:, j], len(h.spectra), path)
            continue
        v = rec[:, j].astype(np.float64)
        bad = np.flatnonzero(~np.isfinite(v))
        if len(bad) and not name.startswith("extra:"):
            raise BadInput(
                f"{path}: ray {int(bad[0])}, column {name!r}: {v[bad[0]]}; allowed: a finite number"
            )
        cols[name] = v
    k = np.stack([cols["kx"], cols["ky"], cols["kz"]], axis=1)
    norm = np.linalg.norm(k, axis=1)
    bad = np.flatnonzero(~(norm > 0))
    if len(bad):
        raise BadInput(
            f"{path}: ray {int(bad[0])}, columns kx ky kz: (0, 0, 0); allowed: a non-zero direction"
        )
    # normalise only what float32 rounding cannot explain, so that a file we wrote reads back
    # bit for bit
    norm = np.where(np.abs(norm - 1.0) > 1e-6, norm, 1.0)
    for j, key in enumerate(("kx", "ky", "kz")):
        cols[key] = k[:, j] / norm
    for key in ("radiant_flux", "luminous_flux", "wavelength"):
        if key in cols:
            bad = np.flatnonzero(cols[key] < 0 if key != "wavelength" else ~(cols[key] > 0))
            if len(bad):
                allowed = "> 0 nm" if key == "wavelength" else ">= 0 (TM-25 has no negative flux)"
                raise BadInput(
                    f"{path}: ray {int(bad[0])}, column {key!r}: {cols[key][bad[0]]:g}; "
                    f"allowed: {allowed}"
                )
    return RaySet(h, cols, str(path))


def _spectrum_index(col: np.ndarray, n_tables: int, path) -> np.ndarray:
    as_int = col.view("<i4").astype(np.int64)
    if np.all((as_int >= 1) & (as_int <= n_tables)):
        return as_int
    as_float = col.astype(np.float64)
    if np.all((as_float >= 1) & (as_float <= n_tables) & (as_float == np.round(as_float))):
        return as_float.astype(np.int64)
    bad = int(np.flatnonzero(~((as_int >= 1) & (as_int <= n_tables)))[0])
    raise BadInput(
        f"{path}: ray {bad}, column 'spectrum_index': {int(as_int[bad])} (as int32) / "
        f"{float(as_float[bad]):g} (as float32); allowed: a table number 1..{n_tables}"
    )


# ---------------------------------------------------------------------------------------------
# writing


def tm25_bytes(
    positions: np.ndarray,
    directions: np.ndarray,
    flux: np.ndarray,
    *,
    flux_unit: str = "W",
    description: dict | None = None,
    creation_method: int = 0,
    wavelength_nm: float | None = None,
    spectrum: tuple[np.ndarray, np.ndarray] | None = None,
    wavelengths: np.ndarray | None = None,
    date: str | None = None,
) -> bytes:
    """The bytes of a TM-25-13 file (module doc) holding these rays.

    ``flux_unit`` ``"W"`` writes the radiant flux column (and Φ), ``"lm"`` the luminous one
    (and Φv); the other total is NaN (unknown). Spectral data: ``wavelengths`` (a column,
    identifier 2), else ``spectrum`` (one shared table, identifier 3), else ``wavelength_nm``
    (identifier 1), else none (0).
    """
    p = np.asarray(positions, np.float64).reshape(-1, 3)
    k = np.asarray(directions, np.float64).reshape(-1, 3)
    phi = np.asarray(flux, np.float64).reshape(-1)
    if flux_unit not in ("W", "lm"):
        raise BadInput(f"flux_unit = {flux_unit!r}; allowed: 'W' or 'lm'")
    if not (len(p) == len(k) == len(phi)):
        raise ValueError("positions, directions and flux need the same number of rays")
    if len(phi) and float(phi.min()) < 0:
        raise BadInput(
            f"ray {int(np.argmin(phi))}: flux {float(phi.min()):g}; allowed: >= 0 "
            "(TM-25 has no negative flux)"
        )
    nan = float("nan")
    total = float(phi.sum())
    lam_min = lam_max = nan
    spec_id, n_spec, lam = 0, 0, nan
    if wavelengths is not None:
        wl = np.asarray(wavelengths, np.float64).reshape(-1)
        spec_id, lam_min, lam_max = 2, float(wl.min()), float(wl.max())
    elif spectrum is not None:
        spec_id, n_spec = 3, 1
        lam_min, lam_max = float(np.min(spectrum[0])), float(np.max(spectrum[0]))
    elif wavelength_nm is not None:
        spec_id, lam = 1, float(wavelength_nm)
    radiant = flux_unit == "W"
    stamp = date if date is not None else time.strftime("%Y-%m-%dT%H:%M:%S")
    head = struct.pack(
        _HEADER_FMT,
        MAGIC,
        2013,
        int(creation_method),
        nan if radiant else total,
        total if radiant else nan,
        len(phi),
        stamp.encode("ascii")[:28].ljust(28, b"\0"),
        0,
        spec_id,
        lam,
        lam_min,
        lam_max,
        n_spec,
        0,
        0,
    )
    flags = [1, 1, int(radiant), int(spec_id == 2), int(not radiant), 0, 0, 0]
    out = [head, b"\0" * (HEADER_BLOCK - len(head)), struct.pack("<8i", *flags)]
    desc = description or {}
    for name in DESCRIPTION_FIELDS:
        out.append(_encode_text(str(desc.get(name, "")), TEXT_FIELD_BYTES, f"description.{name}"))
    if spectrum is not None:
        w, v = (np.asarray(a, np.float64).reshape(-1) for a in spectrum)
        table = struct.pack("<i", len(w)) + np.stack([w, v], 1).astype("<f4").tobytes()
        out.append(table + b"\0" * (-len(table) % 32))
    cols = [p, k, phi[:, None]]
    if spec_id == 2:
        cols.append(np.asarray(wavelengths, np.float64).reshape(-1, 1))
    out.append(np.concatenate(cols, axis=1).astype("<f4").tobytes())
    return b"".join(out)


def write_tm25(path: str | Path, positions, directions, flux, **options) -> Path:
    """Write a TM-25-13 ray file atomically (:func:`tm25_bytes` for the options)."""
    from ...atomic import write_bytes

    write_bytes(path, tm25_bytes(positions, directions, flux, **options))
    return Path(path)


# ---------------------------------------------------------------------------------------------
# far field


def far_field_intensity(
    directions: np.ndarray, flux: np.ndarray, gamma_step_deg: float = 5.0, c_step_deg: float = 15.0
) -> dict:
    """Intensity of a ray set (W/sr or cd) on IES type C bins, start points ignored.

    Bins: polar angle γ from +z in steps of ``gamma_step_deg`` (the first, γ < step, is one
    cap for all C), azimuth C (:func:`farfield.direction_to_ies_angles`) in steps of
    ``c_step_deg``; ``I = Σ flux / ΔΩ`` with ``ΔΩ = ΔC (cos γ₀ − cos γ₁)``. ``peak`` is the
    largest bin's intensity, at ``peak_gamma_deg``/``peak_c_deg`` (the bin centre; the cap
    reports γ = 0).
    """
    from .farfield import direction_to_ies_angles

    flux = np.asarray(flux, np.float64).reshape(-1)
    g_edges = np.arange(0.0, 180.0 + 1e-9, gamma_step_deg)
    if g_edges[-1] < 180.0:
        g_edges = np.append(g_edges, 180.0)
    c_edges = np.arange(0.0, 360.0 + 1e-9, c_step_deg)
    if len(flux) == 0:
        inten = np.zeros((len(g_edges) - 1, len(c_edges) - 1))
    else:
        gamma, c = direction_to_ies_angles(directions)
        hist, _, _ = np.histogram2d(gamma, c, bins=(g_edges, c_edges), weights=flux)
        hist[0, :] = hist[0, :].sum() / hist.shape[1]  # the cap: one bin for all C
        cos = np.cos(np.radians(g_edges))
        omega = (cos[:-1] - cos[1:])[:, None] * np.radians(np.diff(c_edges))[None, :]
        inten = hist / omega
    i, j = np.unravel_index(int(np.argmax(inten)), inten.shape)
    return {
        "gamma_edges_deg": g_edges,
        "c_edges_deg": c_edges,
        "intensity": inten,
        "peak": float(inten[i, j]),
        "peak_gamma_deg": 0.0 if i == 0 else float(0.5 * (g_edges[i] + g_edges[i + 1])),
        "peak_c_deg": float(0.5 * (c_edges[j] + c_edges[j + 1])),
    }


def tangent_intensity(
    directions: np.ndarray, flux: np.ndarray, tx_edges: np.ndarray, ty_edges: np.ndarray
) -> np.ndarray:
    """Intensity (flux/sr) of rays binned on a grid of direction tangents ``kx/kz``, ``ky/kz``
    (forward rays only); each bin's solid angle is integrated exactly
    (``Ω = Σ±atan(xy/√(1+x²+y²))`` over its corners)."""
    d = np.asarray(directions, np.float64)
    ok = d[:, 2] > 0
    tx = d[ok, 0] / d[ok, 2]
    ty = d[ok, 1] / d[ok, 2]
    hist, _, _ = np.histogram2d(
        tx, ty, bins=(tx_edges, ty_edges), weights=np.asarray(flux, np.float64)[ok]
    )
    x, y = np.meshgrid(tx_edges, ty_edges, indexing="ij")
    f = np.arctan(x * y / np.sqrt(1 + x * x + y * y))
    omega = f[1:, 1:] - f[:-1, 1:] - f[1:, :-1] + f[:-1, :-1]
    return hist / omega


def summary(rays: RaySet) -> dict:
    """What ``python -m engine tm25 FILE --json`` prints (docs/light-source.md, "TM-25")."""
    ff = far_field_intensity(rays.directions, rays.flux)
    unit = rays.flux_unit
    return {
        "file": rays.path,
        "header": rays.header.to_json(),
        "n_rays": rays.n_rays,
        "total_flux": rays.total_flux,
        "flux_unit": unit,
        "bounding_box_mm": rays.bounding_box(),
        "far_field_peak_intensity": ff["peak"],
        "far_field_peak_intensity_unit": "W/sr" if unit == "W" else "cd",
        "far_field_peak_direction_deg": {"gamma": ff["peak_gamma_deg"], "c": ff["peak_c_deg"]},
        "far_field_bins_deg": {"gamma": 5.0, "c": 15.0},
    }


def plot_rays(rays: RaySet, path: str | Path) -> Path:
    """Two panels: the far-field intensity over (γ, C) and the density of ray starts in x-y."""
    from ...plotting import pyplot, save_png

    plt = pyplot()
    ff = far_field_intensity(rays.directions, rays.flux)
    unit = "W/sr" if rays.flux_unit == "W" else "cd"
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    im = a.pcolormesh(ff["c_edges_deg"], ff["gamma_edges_deg"], ff["intensity"], shading="flat")
    a.set_xlabel("C (deg)")
    a.set_ylabel("γ (deg from +z)")
    a.set_title(f"far-field intensity ({unit}); peak {ff['peak']:.4g}")
    a.invert_yaxis()
    fig.colorbar(im, ax=a)
    p = rays.positions
    h, xe, ye = np.histogram2d(p[:, 0], p[:, 1], bins=128, weights=rays.flux)
    area = (xe[1] - xe[0]) * (ye[1] - ye[0])
    im2 = b.imshow(
        (h / area).T, origin="lower", extent=(xe[0], xe[-1], ye[0], ye[-1]), aspect="equal"
    )
    b.set_xlabel("x (mm)")
    b.set_ylabel("y (mm)")
    b.set_title(f"ray starts: flux per mm² ({rays.flux_unit}/mm²)")
    fig.colorbar(im2, ax=b)
    name = rays.header.description.get("name") or Path(rays.path).name
    fig.suptitle(f"{name}: {rays.n_rays:,} rays, {rays.total_flux:.4g} {rays.flux_unit}")
    fig.tight_layout()
    return save_png(fig, path)


# ---------------------------------------------------------------------------------------------
# a ray file as a luminaire of the rig: the smoothed ray source

#: Scott's rule in the 4-D phase space (2 position + 2 direction dimensions): h = σ·n^(−1/8)
KERNEL_DIMENSIONS = 4
_RAY_CACHE: dict = {}


def load_rays_cached(path: str | Path) -> RaySet:
    """:func:`read_tm25`, cached by path, size and modification time (one file per run)."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise BadInput(f"{p}: ray file not found (luminaire.ray_file)") from None
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _RAY_CACHE:
        _RAY_CACHE.clear()
        _RAY_CACHE[key] = read_tm25(p)
    return _RAY_CACHE[key]


def auto_kernels(rays: RaySet) -> tuple[float, float]:
    """Scott's-rule kernel widths ``(σ_position mm, σ_direction rad)`` of a ray set.

    ``σ = s·n_eff^(−1/(d+4))`` with ``d = 4`` (two position, two direction dimensions across
    each ray), ``n_eff = (Σφ)²/Σφ²`` and ``s`` the flux-weighted spread: the rms of the x and y
    standard deviations of the start points, and of ``kx`` and ``ky`` for the directions.
    """
    phi = rays.flux
    w = phi / max(float(phi.sum()), 1e-300)
    n_eff = 1.0 / max(float(np.sum(w * w)), 1e-300)
    factor = n_eff ** (-1.0 / (KERNEL_DIMENSIONS + 4))

    def spread(a: np.ndarray, b: np.ndarray) -> float:
        va = float(np.sum(w * (a - np.sum(w * a)) ** 2))
        vb = float(np.sum(w * (b - np.sum(w * b)) ** 2))
        return math.sqrt(0.5 * (va + vb))

    c = rays.columns
    return factor * spread(c["x"], c["y"]), factor * spread(c["kx"], c["ky"])


class RaySource:
    """Photons drawn from a ray set with a Gaussian kernel in position and direction.

    A ray ``i`` is drawn with probability ``φ_i/Σφ``; with ``(t1, t2)`` two unit tangents
    across its direction ``k_i`` (:func:`_frame`), the photon starts at
    ``p_i + σ_p (g1 t1 + g2 t2)`` and travels along ``normalize(k_i + σ_d (g3 t1 + g4 t2))``,
    ``g`` independent standard normals: a 4-D Gaussian in the phase space across the ray (a
    shift along the ray changes nothing), of width ``σ_p`` mm and about ``σ_d`` rad. Every
    photon carries ``P/n_total`` on each RGB channel, ``P`` the source's power. Widths ``None``
    take :func:`auto_kernels`; ``0`` turns the kernel off (the rays themselves, repeated).

    Drop-in for :class:`photon_transport.Photons` in the photon pass and the power budget:
    ``emit``, ``trace`` (free space: the photons going towards +z escape, nothing is lost),
    ``one_colour``, ``total_power``, ``total_mean``.
    """

    def __init__(
        self,
        rays: RaySet,
        offset=(0.0, 0.0, 0.0),
        power_w: float | None = None,
        kernel_mm: float | None = None,
        kernel_rad: float | None = None,
    ) -> None:
        auto_p, auto_d = auto_kernels(rays)
        self.kernel_mm = auto_p if kernel_mm is None else float(kernel_mm)
        self.kernel_rad = auto_d if kernel_rad is None else float(kernel_rad)
        self.positions = rays.positions + np.asarray(offset, float)[None, :]
        self.directions = rays.directions
        phi = rays.flux
        total = float(phi.sum())
        if not total > 0:
            raise BadInput(f"{rays.path}: the rays carry no flux (total {total:g})")
        self.cdf = np.cumsum(phi) / total
        self.cdf[-1] = 1.0
        power = total if power_w is None else float(power_w)
        self.total_power = np.full(3, power)
        self.total_mean = power
        self.one_colour = True

    def emit(self, rng: np.random.Generator, n: int, n_total: int):
        """``n`` photons of a run of ``n_total``: origins, directions, powers (W, (n, 3))."""
        idx = np.minimum(np.searchsorted(self.cdf, rng.random(n), side="right"), len(self.cdf) - 1)
        k = self.directions[idx]
        t1, t2 = _frame(k)
        g = rng.standard_normal((n, 4))
        o = self.positions[idx] + self.kernel_mm * (g[:, :1] * t1 + g[:, 1:2] * t2)
        d = k + self.kernel_rad * (g[:, 2:3] * t1 + g[:, 3:4] * t2)
        d /= np.linalg.norm(d, axis=1)[:, None]
        w = np.full((n, 3), self.total_mean / max(int(n_total), 1))
        return o, d, w

    def trace(self, rng: np.random.Generator, o: np.ndarray, d: np.ndarray, w: np.ndarray):
        """Free space: the photons towards +z escape as they are; none is lost."""
        fwd = d[:, 2] > 0
        return o[fwd], d[fwd], w[fwd], 0.0


def is_ray_luminaire(desc) -> bool:
    return isinstance(desc, dict) and "ray_file" in desc


def ray_luminaire(path: str | Path, kernel_mm: float = 0.0, kernel_deg: float = 0.0) -> dict:
    """The luminaire description of a ray file (``[luminaire] source = "ray_file"``).

    ``kernel_mm``/``kernel_deg``: the smoothing widths; 0 = :func:`auto_kernels`.
    """
    from .luminaires import FORMAT, SCHEMA_VERSION

    rays = load_rays_cached(path)
    return validate_ray_luminaire(
        {
            "format": FORMAT,
            "schema": SCHEMA_VERSION,
            "name": rays.header.description.get("name") or Path(path).stem,
            "shapes": [],
            "points": [],
            "ray_file": {
                "path": str(Path(path).resolve()),
                "kernel_mm": float(kernel_mm),
                "kernel_deg": float(kernel_deg),
                "power_w": None,
            },
        }
    )


def validate_ray_luminaire(desc: dict, source: str = "luminaire") -> dict:
    rf = desc.get("ray_file")
    if not isinstance(rf, dict) or not isinstance(rf.get("path"), str):
        raise BadInput(f"{source}: ray_file: {rf!r}; allowed: an object with a 'path'")
    for key in ("kernel_mm", "kernel_deg"):
        v = rf.get(key, 0.0)
        if not isinstance(v, int | float) or not v >= 0:
            raise BadInput(f"{source}: ray_file.{key}: {v!r}; allowed: a number >= 0 (0 = auto)")
    load_rays_cached(rf["path"])
    return {**desc, "shapes": [], "points": [], "ray_file": dict(rf)}


def ray_emitted_power(desc: dict) -> np.ndarray:
    rf = desc["ray_file"]
    p = rf.get("power_w")
    return np.full(3, load_rays_cached(rf["path"]).total_flux if p is None else float(p))


def ray_source(desc: dict, offset) -> RaySource:
    """The :class:`RaySource` of a ray-file luminaire description placed at ``offset`` (mm)."""
    rf = desc["ray_file"]
    rays = load_rays_cached(rf["path"])
    kp = rf.get("kernel_mm") or None
    kd = math.radians(rf["kernel_deg"]) if rf.get("kernel_deg") else None
    return RaySource(rays, offset, rf.get("power_w"), kp, kd)


def ray_extent_xy(desc: dict) -> np.ndarray:
    """Start points' x-y corners ``[[x0, y0], [x1, y1]]`` (mm, luminaire frame)."""
    p = load_rays_cached(desc["ray_file"]["path"]).positions
    return np.array([p[:, :2].min(axis=0), p[:, :2].max(axis=0)])


def splat_truth(
    rig: dict,
    luminaire: dict,
    distance_mm: float,
    size_mm: float,
    resolution: int,
    photons: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Ground-truth irradiance (W/m², (res, res, 3), ``[i along x, j along y]``) of the
    smoothed ray source on the plane ``distance_mm`` in front of S: ``photons`` photons from
    :class:`RaySource` (``rng`` independent of the capture's), each added to the pixel of the
    centred square (side ``size_mm``) it reaches, divided by the pixel area. The same source
    as the capture's photon pass; no filter, no board."""
    from .luminaire_geometry import rig_offset

    z = float(distance_mm)
    if z <= 0:
        raise BadInput(f"validation.distances_mm: {z}; must be > 0 (in front of S)")
    src = ray_source(luminaire, rig_offset(rig))
    edges = np.linspace(-size_mm / 2, size_mm / 2, int(resolution) + 1)
    acc = np.zeros((int(resolution), int(resolution)))
    done, batch = 0, 1 << 19
    while done < photons:
        n = min(batch, photons - done)
        o, d, w = src.emit(rng, n, photons)
        o, d, w, _ = src.trace(rng, o, d, w)
        t = (z - o[:, 2]) / d[:, 2]
        ok = t > 0
        x = o[ok, 0] + t[ok] * d[ok, 0]
        y = o[ok, 1] + t[ok] * d[ok, 1]
        h, _, _ = np.histogram2d(x, y, bins=(edges, edges), weights=w[ok, 0])
        acc += h
        done += n
    area_m2 = (size_mm / resolution) ** 2 * 1e-6
    return np.repeat((acc / area_m2)[..., None], 3, axis=-1)


# ---------------------------------------------------------------------------------------------
# a fitted light field as a ray file, and a ray file as a light-field model


def _cell_clamp(pos, dirs, power, lf, cell_uv_mm: float, cell_st_mm: float):
    """Make signed photons non-negative cell by cell (docs/light-source.md, "TM-25 export").

    A cell is a box of side ``cell_uv_mm`` on S times one of side ``cell_st_mm`` on M (where
    the photon reaches ``z = d``). In a cell whose net power is positive the positive photons
    keep it (each scaled by net/positive), the negative ones go; a cell with net power ≤ 0 is
    emptied. Returns the non-negative powers and the power removed (the negative nets).
    """
    d = float(lf.distance)
    s = pos[:, 0] + d * dirs[:, 0] / dirs[:, 2]
    t = pos[:, 1] + d * dirs[:, 1] / dirs[:, 2]
    keys = np.stack(
        [
            np.floor(pos[:, 0] / cell_uv_mm),
            np.floor(pos[:, 1] / cell_uv_mm),
            np.floor(s / cell_st_mm),
            np.floor(t / cell_st_mm),
        ],
        axis=1,
    ).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    net = np.bincount(inv, weights=power)
    pos_sum = np.bincount(inv, weights=np.maximum(power, 0.0))
    ratio = np.where(net > 0, net / np.maximum(pos_sum, 1e-300), 0.0)
    out = np.where(power > 0, power * ratio[inv], 0.0)
    return out, float(-net[net < 0].sum())


def model_to_rays(
    model_dir: str | Path,
    n_rays: int,
    seed: int = 0,
    cell_uv_mm: float | None = None,
    cell_st_px: float = 8.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Rays leaving S drawn from a model's importance sampler, made non-negative.

    ``n_rays`` photons of :meth:`sampler.PhotonTable.emit_photons` (their start points on S,
    the channel mean as flux in W), non-negative by :func:`_cell_clamp` (cells: ``cell_uv_mm``
    on S, default one acquisition filter's width, × ``cell_st_px`` pixels of M), zero-flux
    rays dropped,
    positions moved into the luminaire's frame (front at z = 0: S is at
    ``z = luminaire distance``), so that the file used as a ``ray_file`` luminaire at the same
    distance starts its rays on S. Returns positions, directions, flux and the report
    (docs/light-source.md, "TM-25 export": ``negative_power_fraction``, ``power_bias``,
    ``far_field_rel_rms`` and its noise floor).
    """
    from .farfield import far_field, measured_tangent_range
    from .model_io import read_light_model
    from .sampler import PhotonTable

    model_dir = Path(model_dir)
    index, lf = read_light_model(model_dir)
    table = PhotonTable.load(model_dir / index["results"]["files"]["photon_table"])
    rng = np.random.default_rng([int(seed), 2513])
    pos, dirs, power = table.emit_photons(int(n_rays), rng, dtype=np.float64)
    pos, dirs = np.ascontiguousarray(pos), np.ascontiguousarray(dirs)
    power = np.asarray(power, np.float64)
    if power.ndim == 2:
        power = power.mean(axis=1)
    # cells as wide as one acquisition filter on S: the dual's negative lobes cancel inside
    # them (measured on light_ray_file_led: 0.63 % of the power removed at 30 mm, 4.2 % at
    # 15 mm, 8.4 % at 7.5 mm; docs/light-source.md "TM-25 export")
    cell_uv = float(cell_uv_mm or min(lf.grid.u.acquisition_width, lf.grid.v.acquisition_width))
    cell_st = float(cell_st_px) * float(min(lf.plane.pixel_size))
    flux, removed = _cell_clamp(pos, dirs, power, lf, cell_uv, cell_st)
    model_power = float(np.mean(np.atleast_1d(lf.total_power())))
    signed_power = float(power.sum())
    written = float(flux.sum())
    # far field: the written rays and the signed photons against the model, on 24 × 24 bins
    # of direction tangents over the measured range, where the model exceeds 1 % of its peak
    tx0, tx1, ty0, ty1 = measured_tangent_range(lf)
    txe, tye = np.linspace(tx0, tx1, 25), np.linspace(ty0, ty1, 25)
    ff = far_field(lf)
    sub = (np.arange(4) + 0.5) / 4  # 4 × 4 points per bin: the model's bin average
    fx = (txe[:-1, None] + np.diff(txe)[:, None] * sub).ravel()
    fy = (tye[:-1, None] + np.diff(tye)[:, None] * sub).ravel()
    gx, gy = np.meshgrid(fx, fy, indexing="ij")
    dd = np.stack([gx, gy, np.ones_like(gx)], -1).reshape(-1, 3)
    dd /= np.linalg.norm(dd, axis=1)[:, None]
    mv = np.asarray(ff(dd), float)
    if mv.ndim == 2:
        mv = mv.mean(axis=1)
    model_i = mv.reshape(24, 4, 24, 4).mean(axis=(1, 3))
    keep = flux > 0
    file_i = tangent_intensity(dirs[keep], flux[keep], txe, tye)
    signed_i = tangent_intensity(dirs, power, txe, tye)
    var_i = tangent_intensity(dirs[keep], flux[keep] ** 2, txe, tye)
    x, y = np.meshgrid(txe, tye, indexing="ij")
    f = np.arctan(x * y / np.sqrt(1 + x * x + y * y))
    omega = f[1:, 1:] - f[:-1, 1:] - f[1:, :-1] + f[:-1, :-1]
    sel = model_i > 0.01 * model_i.max()
    den = float(np.sqrt(np.mean(model_i[sel] ** 2)))

    def rms(a: np.ndarray) -> float:
        return float(np.sqrt(np.mean((a[sel] - model_i[sel]) ** 2)) / den)

    report = {
        "rays": int(keep.sum()),
        "photons_drawn": int(n_rays),
        "model_power_w": model_power,
        "signed_photon_power_w": signed_power,
        "written_power_w": written,
        "negative_power_removed_w": removed,
        "negative_power_fraction": removed / written if written > 0 else math.nan,
        "power_bias": (written - model_power) / model_power if model_power else math.nan,
        "cell_mm": {"s_plane": cell_uv, "m_plane": cell_st},
        "far_field_rel_rms": rms(file_i),
        "far_field_rel_rms_signed_photons": rms(signed_i),
        "far_field_noise_rel_rms": float(
            np.sqrt(np.mean((var_i / omega)[sel])) / den if sel.any() else math.nan
        ),
        "far_field_bins": int(sel.sum()),
    }
    front = np.asarray(index["results"]["frame"]["luminaire_position_mm"], float)
    return pos[keep] - front[None, :], dirs[keep], flux[keep], report


def export_model(
    model_dir: str | Path, out: str | Path, n_rays: int, seed: int = 0, **cells
) -> dict:
    """Write a model's light field as a TM-25 file (:func:`model_to_rays`); return the report."""
    pos, dirs, flux, report = model_to_rays(model_dir, n_rays, seed, **cells)
    index_name = Path(model_dir).resolve().name
    write_tm25(
        out,
        pos,
        dirs,
        flux,
        flux_unit="W",
        creation_method=0,
        description={
            "name": f"light field of model {index_name}",
            "ray_file_creator": "acquisition_lab (python -m engine tm25 --from-model)",
            "equipment": "importance sampler of the reconstructed light field (thesis §6.6.1)",
            "additional_info": "rays leave the filter plane S; luminaire frame, mm; negative "
            "light field made non-negative per phase-space cell: "
            f"{report['negative_power_fraction']:.4g} of the power removed",
        },
    )
    return {**report, "out": str(out)}


def ray_file_to_model(
    ray_path: str | Path,
    rig: dict,
    model_dir: str | Path,
    power_w: float | None = None,
) -> dict:
    """A ray file as a light-field model folder: its rays binned into the rig's filter grid.

    Every forward ray that starts behind S (placed by ``[luminaire]`` distance and offsets)
    is splatted through every filter whose support it crosses onto M, exactly as the photon
    pass does with photons (:class:`photon_pass._Splat`, no smoothing); the images are
    reconstructed (eq. 6.6) and written like a fitted model (gobos, photon table, IES), so
    Blender's Import Light builds the same gobo spot lights. ``power_w``: rescale the flux
    to this total (default: the file's flux, taken as W).
    """
    from .luminaire_geometry import rig_offset, sensor_follows_filter
    from .model_io import write_light_model
    from .photon_pass import _Splat
    from .reconstruction import LightField
    from .stages import luminaire_position, make_grid, make_plane

    rays = read_tm25(ray_path)
    grid, plane = make_grid(rig), make_plane(rig)
    follows = sensor_follows_filter(rig)
    scale = 1.0 if power_w is None else float(power_w) / max(rays.total_flux, 1e-300)
    o = rays.positions + rig_offset(rig)[None, :]
    d = rays.directions
    ok = (d[:, 2] > 0) & (o[:, 2] <= 0)
    splat = _Splat(grid, plane, True, follows)
    w = np.repeat((rays.flux * scale)[:, None], 3, axis=1)
    batch = 1 << 18
    idx = np.flatnonzero(ok)
    for a in range(0, len(idx), batch):
        sl = idx[a : a + batch]
        splat.add(o[sl], d[sl], w[sl])
    images = splat.images()
    lf = LightField.from_measurements(grid, plane, images["raw"], sensor_follows_filter=follows)
    ext = rays.positions[:, :2]
    diameter = float(np.max(ext.max(axis=0) - ext.min(axis=0))) if len(ext) else 0.0
    results = write_light_model(
        model_dir,
        lf,
        capture_root=None,
        luminaire_position_mm=luminaire_position(rig),
        luminaire_diameter_mm=diameter,
        extra_results={
            "source_ray_file": str(Path(ray_path).resolve()),
            "ray_file_rays": rays.n_rays,
            "ray_file_rays_binned": int(ok.sum()),
            "ray_file_flux": rays.total_flux,
            "ray_file_flux_unit": rays.flux_unit,
        },
    )
    return results


# ---------------------------------------------------------------------------------------------
# the verb: python -m engine tm25


def add_arguments(p) -> None:
    p.add_argument(
        "file", help="the ray file to read; with --from-model, the ray file to write (.ray)"
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--plot", default=None, metavar="PNG", help="far field and ray-start density")
    p.add_argument(
        "--from-model",
        default=None,
        metavar="MODEL_DIR",
        help="write this light-source model's light field as a TM-25 file (rays leaving S)",
    )
    p.add_argument("--rays", type=int, default=1_000_000, help="--from-model: rays to draw")
    p.add_argument("--seed", type=int, default=0, help="--from-model: random seed")
    p.add_argument(
        "--to-model",
        default=None,
        metavar="MODEL_DIR",
        help="bin the file's rays into the filter grid of --rig and write a model folder",
    )
    p.add_argument("--rig", default=None, help="--to-model: the light-source rig file (TOML)")
    p.add_argument("--progress", choices=("auto", "bar", "json", "none"), default="none")


def run(args, progress) -> int:
    import json

    if args.from_model and args.to_model:
        raise BadInput("--from-model and --to-model: give one of them")
    if args.from_model:
        if args.rays < 1:
            raise BadInput(f"--rays = {args.rays}: expected an integer >= 1")
        result = export_model(args.from_model, args.file, args.rays, args.seed)
    elif args.to_model:
        if not args.rig:
            raise BadInput("--to-model needs --rig RIG.toml (the filter grid to bin the rays in)")
        from ...rigfile import load_rig

        rig = load_rig(args.rig)
        if rig.get("kind") != "light_source":
            raise BadInput(f"{args.rig}: kind = {rig.get('kind')!r}; allowed: 'light_source'")
        res = ray_file_to_model(args.file, rig, args.to_model)
        result = {"model": str(args.to_model), "total_power_w": res["total_power_w"]}
    else:
        rays = read_tm25(args.file)
        result = summary(rays)
        if args.plot:
            result["plot"] = str(plot_rays(rays, args.plot))
    progress.done(result)
    if getattr(progress, "mode", "none") != "json":
        if args.json:
            print(json.dumps(result, indent=1, default=float))
        elif args.from_model:
            print(
                f"{result['out']}: {result['rays']:,} rays, {result['written_power_w']:.6g} W; "
                f"negative power removed {100 * result['negative_power_fraction']:.3g} %, "
                f"far field rel. rms {100 * result['far_field_rel_rms']:.3g} % "
                f"(noise {100 * result['far_field_noise_rel_rms']:.3g} %)"
            )
        elif args.to_model:
            print(f"model: {result['model']}")
        else:
            bb = result["bounding_box_mm"]
            print(
                f"{result['file']}: TM-25 version {result['header']['version']}, "
                f"{result['n_rays']:,} rays, {result['total_flux']:.6g} {result['flux_unit']}, "
                f"starts in [{', '.join(f'{a:.3g}..{b:.3g}' for a, b in zip(bb['min_mm'], bb['max_mm'], strict=True))}] mm, "
                f"peak intensity {result['far_field_peak_intensity']:.6g} "
                f"{result['far_field_peak_intensity_unit']}"
            )
    return 0


TM25_VERB = RigVerb(
    name="tm25",
    help="read an IES TM-25 ray file (--json, --plot), write a model as one (--from-model) or "
    "bin one into a model folder (--to-model)",
    description='IES TM-25 ray files (docs/light-source.md, "TM-25 ray files").',
    add_arguments=add_arguments,
    run=run,
    api=read_tm25,
)

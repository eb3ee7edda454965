"""Road profiles: the `RoadProfile` type, file loaders and writers, and the shipped-road registry.

A profile is an elevation (m) on a uniform distance grid (m). It is read from

* CSV or text: a header ``distance_m,elevation_m`` (other unit suffixes such as
  ``distance_ft,elevation_in`` are understood) or two unlabelled columns separated by commas,
  semicolons, tabs or spaces; ``#`` starts a comment line;
* Parquet: columns ``distance_<unit>`` and ``elevation_<unit>``; files written here also carry
  the profile's name, exact spacing and metadata in the schema metadata;
* ERD (the UMTRI text format written by profilers and read by ProVAL): ``ERDFILEV2.00``, a line
  ``nchan, nrecords, ..., ..., ..., sample_interval, ...``, keyword lines (``TITLE``,
  ``UNITSNAM``, ``XUNITS``, ...), ``END``, then the records (one value per channel).

Non-uniform spacing is resampled by linear interpolation, with a note in the metadata. A bad
file raises `InputError` naming the file and the line (or column, or row).

Shipped roads live in the repository's top-level ``roads/`` directory (override with the
environment variable ``TRUCKRIDE_ROADS_DIR``) and are referred to by name.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from truckride_sweep.errors import InputError

#: Length units understood in file headers and in the ``units`` option (metres per unit).
LENGTH_UNITS_M: dict[str, float] = {
    "m": 1.0,
    "mm": 1e-3,
    "cm": 1e-2,
    "km": 1e3,
    "in": 0.0254,
    "ft": 0.3048,
    "mi": 1609.344,
}
ROAD_SUFFIXES = (".parquet", ".csv", ".txt", ".erd")
#: The synthetic roads of MODEL.md section 5, listed first.
SYNTHETIC_ROAD_NAMES = ("smooth", "medium", "rough")
PARQUET_META_KEY = b"truckride_sweep.road"
#: Relative tolerance below which a grid counts as uniform (text files print rounded distances).
UNIFORM_RTOL = 1e-6


# --------------------------------------------------------------------------- the type
@dataclass(frozen=True, eq=False)
class RoadProfile:
    """Elevation on a uniform distance grid.

    Parameters
    ----------
    name : str
        Short name (a shipped road's name, or the file stem).
    spacing_m : float
        Grid spacing (m), > 0.
    elevation_m : numpy.ndarray
        Elevations (m), float64, at least 2, all finite. Stored read-only.
    start_m : float
        Distance of the first sample (m).
    metadata : dict
        Provenance: source file, format, units, notes (e.g. resampling), generator settings.
    """

    name: str
    spacing_m: float
    elevation_m: np.ndarray
    start_m: float = 0.0
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        z = self.elevation_m
        if not (isinstance(z, np.ndarray) and z.dtype == np.float64 and not z.flags.writeable):
            z = np.array(z, dtype=np.float64)
            z.setflags(write=False)
        if z.ndim != 1 or z.size < 2:
            raise InputError(f"road '{self.name}' needs a 1-D elevation array of 2 or more points.")
        if not np.all(np.isfinite(z)):
            bad = int(np.flatnonzero(~np.isfinite(z))[0])
            raise InputError(f"road '{self.name}' point {bad}: elevation is not finite.")
        spacing = float(self.spacing_m)
        if not (math.isfinite(spacing) and spacing > 0):
            raise InputError(f"road '{self.name}': spacing_m must be positive, not {spacing!r}.")
        object.__setattr__(self, "elevation_m", z)
        object.__setattr__(self, "spacing_m", spacing)
        object.__setattr__(self, "start_m", float(self.start_m))
        object.__setattr__(self, "metadata", dict(self.metadata))

    @property
    def n_points(self) -> int:
        """Number of samples."""
        return int(self.elevation_m.size)

    @property
    def length_m(self) -> float:
        """Length (m) = (n_points - 1) * spacing_m."""
        return (self.n_points - 1) * self.spacing_m

    @property
    def distance_m(self) -> np.ndarray:
        """Distances of the samples (m), read-only."""
        x = self.start_m + self.spacing_m * np.arange(self.n_points, dtype=np.float64)
        x.setflags(write=False)
        return x

    def replace(self, **changes: Any) -> RoadProfile:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def __repr__(self) -> str:
        return (
            f"RoadProfile(name={self.name!r}, spacing_m={self.spacing_m!r}, "
            f"n_points={self.n_points}, length_m={self.length_m:g}, start_m={self.start_m!r})"
        )


# --------------------------------------------------------------------------- units
def parse_units(units: str | None, where: str = "units") -> tuple[str, str] | None:
    """Parse a units option: ``"mm"`` (elevation unit, distance in m) or ``"ft/in"``.

    Returns ``(distance_unit, elevation_unit)`` or None for no option.
    """
    if units is None:
        return None
    text = str(units).strip().lower()
    parts = [p.strip() for p in text.split("/")] if "/" in text else ["m", text]
    if len(parts) != 2 or not all(parts):
        raise InputError(
            f"{where} {units!r} is not understood; give the elevation unit (e.g. 'mm') or "
            "'distance/elevation' (e.g. 'ft/in')."
        )
    for p in parts:
        if p not in LENGTH_UNITS_M:
            raise InputError(
                f"{where} {units!r}: unknown unit {p!r}; use one of {', '.join(LENGTH_UNITS_M)}."
            )
    return parts[0], parts[1]


def _unit_factor(unit: str, where: str) -> float:
    u = unit.strip().lower()
    if u not in LENGTH_UNITS_M:
        raise InputError(f"{where}: unknown unit {unit!r}; use one of {', '.join(LENGTH_UNITS_M)}.")
    return LENGTH_UNITS_M[u]


# --------------------------------------------------------------------------- assembly
def _profile_from_samples(
    path: Path,
    distance: np.ndarray,
    elevation: np.ndarray,
    *,
    dist_unit: str,
    elev_unit: str,
    fmt: str,
    rows: np.ndarray | None = None,
    row_word: str = "line",
    extra_meta: dict | None = None,
) -> RoadProfile:
    """Check samples read from a file, convert units, put them on a uniform grid."""
    fname = path.name
    if distance.size == 0:
        raise InputError(f"road file {fname} has no data rows; it needs distance and elevation.")
    if distance.size < 2:
        raise InputError(f"road file {fname} has only one data row; a profile needs at least two.")
    rows = np.arange(1, distance.size + 1) if rows is None else rows
    for values, what in ((distance, "distance"), (elevation, "elevation")):
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            kind = "NaN or empty" if np.isnan(values[i]) else "infinite"
            raise InputError(
                f"road file {fname} {row_word} {rows[i]}: {what} is {kind}; remove or fill the gap."
            )
    steps = np.diff(distance)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise InputError(
            f"road file {fname} {row_word} {rows[i]}: distance {distance[i]:g} is not greater "
            f"than the previous {distance[i - 1]:g}; sort the rows and remove duplicates."
        )
    x = distance * _unit_factor(dist_unit, f"road file {fname}")
    z = elevation * _unit_factor(elev_unit, f"road file {fname}")
    n = x.size
    spacing = float((x[-1] - x[0]) / (n - 1))
    steps_m = np.diff(x)
    meta: dict[str, Any] = {
        "kind": "file",
        "source_file": str(path),
        "format": fmt,
        "units": f"{dist_unit}/{elev_unit}",
    }
    if extra_meta:
        meta.update(extra_meta)
    if np.max(np.abs(steps_m - spacing)) <= UNIFORM_RTOL * spacing:
        spacing = float(f"{spacing:.12g}")  # undo the rounding of printed distances
    else:
        new_spacing = float(f"{float(np.median(steps_m)):.12g}")
        n_new = int(math.floor((x[-1] - x[0]) / new_spacing * (1 + 1e-12))) + 1
        grid = x[0] + new_spacing * np.arange(n_new)
        z = np.interp(grid, x, z)
        meta["notes"] = [
            f"resampled: the file's spacing varied from {steps_m.min():.6g} to "
            f"{steps_m.max():.6g} m; linear interpolation onto a uniform {new_spacing:g} m grid"
        ]
        spacing = new_spacing
        if z.size < 2:
            raise InputError(f"road file {fname} is too short to resample onto a uniform grid.")
    name = str(meta.pop("name", None) or path.stem)
    return RoadProfile(name, spacing, z, float(x[0]), meta)


def _header_units(names: list[str], fname: str, line: int) -> tuple[int, int, str, str]:
    """Find distance_<u>/elevation_<u> in a header; return column indices and units."""
    found: dict[str, tuple[int, str]] = {}
    for col, raw in enumerate(names, start=1):
        m = re.fullmatch(r"(distance|elevation)(?:[_ ]?\(?\s*([a-z]+)\s*\)?)?", raw.strip().lower())
        if not m:
            raise InputError(
                f"road file {fname} line {line} column {col}: unexpected column {raw.strip()!r}; "
                "the header must be distance_m,elevation_m (or other units, e.g. distance_ft)."
            )
        if m.group(1) in found:
            raise InputError(f"road file {fname} line {line}: column {m.group(1)!r} appears twice.")
        found[m.group(1)] = (col - 1, m.group(2) or "")
    if len(found) != 2:
        raise InputError(
            f"road file {fname} line {line}: the header needs both distance and elevation columns."
        )
    (di, du), (ei, eu) = found["distance"], found["elevation"]
    for unit, col in ((du, di), (eu, ei)):
        if unit and unit not in LENGTH_UNITS_M:
            raise InputError(
                f"road file {fname} line {line} column {col + 1}: unknown unit {unit!r}; "
                f"use one of {', '.join(LENGTH_UNITS_M)}."
            )
    return di, ei, du, eu


def _resolve_units(
    fname: str, header: tuple[str, str], option: tuple[str, str] | None
) -> tuple[str, str]:
    du, eu = header
    if option is None:
        return du or "m", eu or "m"
    if (du and du != option[0]) or (eu and eu != option[1]):
        raise InputError(
            f"road file {fname}: its header gives units {du or 'm'}/{eu or 'm'} but "
            f"units={option[0]}/{option[1]} was asked; drop the option or fix the header."
        )
    return option


# --------------------------------------------------------------------------- CSV / text
def _split(line: str, delimiter: str | None) -> list[str]:
    return line.split(delimiter) if delimiter else line.split()


def read_road_csv(path: str | Path, *, units: str | None = None) -> RoadProfile:
    """Read a two-column CSV or whitespace text profile (see the module docstring)."""
    path = Path(path)
    fname = path.name
    option = parse_units(units)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"road file {fname} is not a text file; expected CSV.") from None
    delimiter: str | None = None
    header_units = ("", "")
    di, ei = 0, 1
    first = True
    dist: list[float] = []
    elev: list[float] = []
    rows: list[int] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if first:
            first = False
            delimiter = next((d for d in (",", ";", "\t") if d in line), None)
            fields = [f.strip() for f in _split(line, delimiter)]
            if fields and not _looks_numeric(fields[0]):
                if len(fields) != 2:
                    raise InputError(
                        f"road file {fname} line {lineno}: the header has {len(fields)} columns; "
                        "expected 2 (distance_m,elevation_m)."
                    )
                di, ei, du, eu = _header_units(fields, fname, lineno)
                header_units = (du, eu)
                continue
        fields = [f.strip() for f in _split(line, delimiter)]
        if len(fields) != 2:
            raise InputError(
                f"road file {fname} line {lineno}: found {len(fields)} values; expected 2 "
                "(distance, elevation)."
            )
        values = []
        for col, f in enumerate(fields, start=1):
            try:
                values.append(float(f) if f else math.nan)
            except ValueError:
                raise InputError(
                    f"road file {fname} line {lineno} column {col}: {f!r} is not a number."
                ) from None
        dist.append(values[di])
        elev.append(values[ei])
        rows.append(lineno)
    du, eu = _resolve_units(fname, header_units, option)
    return _profile_from_samples(
        path,
        np.array(dist, dtype=np.float64),
        np.array(elev, dtype=np.float64),
        dist_unit=du,
        elev_unit=eu,
        fmt="csv",
        rows=np.array(rows),
    )


def _looks_numeric(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return token.lower() in ("", "nan")
    return True


def _atomic_write(path: Path, writer) -> Path:
    """Write through a temporary file in the same directory, then rename over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        writer(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files; roads are meant to be shared
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_road_csv(profile: RoadProfile, path: str | Path) -> Path:
    """Write ``distance_m,elevation_m`` CSV with shortest round-trip float text (lossless)."""
    x = profile.distance_m.tolist()
    z = profile.elevation_m.tolist()

    def writer(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write("distance_m,elevation_m\n")
            fh.writelines(f"{xi!r},{zi!r}\n" for xi, zi in zip(x, z, strict=True))

    return _atomic_write(Path(path), writer)


# --------------------------------------------------------------------------- Parquet
def read_road_parquet(path: str | Path, *, units: str | None = None) -> RoadProfile:
    """Read a Parquet profile (columns ``distance_<unit>`` and ``elevation_<unit>``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    fname = path.name
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise InputError(f"road file {fname} is not a readable Parquet file ({exc}).") from None
    names = list(table.column_names)
    if len(names) != 2:
        raise InputError(
            f"road file {fname} has columns {names}; expected exactly distance_m and elevation_m."
        )
    di, ei, du, eu = _header_units(names, fname, 1)
    du, eu = _resolve_units(fname, (du, eu), parse_units(units))
    meta_raw = (table.schema.metadata or {}).get(PARQUET_META_KEY)
    cols = []
    for idx in (di, ei):
        col = table.column(idx)
        if not pa.types.is_floating(col.type) and not pa.types.is_integer(col.type):
            raise InputError(
                f"road file {fname} column {names[idx]!r} has type {col.type}; it must be numeric."
            )
        if col.null_count:
            row = int(np.flatnonzero(np.asarray(col.is_null()))[0]) + 1
            raise InputError(
                f"road file {fname} row {row}: {names[idx]} is missing; remove or fill the gap."
            )
        cols.append(col.to_numpy().astype(np.float64))
    distance, elevation = cols
    if meta_raw is not None and (du, eu) == ("m", "m"):
        info = json.loads(meta_raw)
        spacing, start = float(info["spacing_m"]), float(info["start_m"])
        expected = start + spacing * np.arange(distance.size)
        if distance.size >= 2 and np.allclose(distance, expected, rtol=0, atol=1e-9 * spacing):
            meta = dict(info.get("metadata", {}))
            meta.update(source_file=str(path), format="parquet")
            bad = np.flatnonzero(~np.isfinite(elevation))
            if bad.size:
                raise InputError(
                    f"road file {fname} row {int(bad[0]) + 1}: elevation is not finite; "
                    "remove or fill the gap."
                )
            return RoadProfile(str(info.get("name") or path.stem), spacing, elevation, start, meta)
    return _profile_from_samples(
        path, distance, elevation, dist_unit=du, elev_unit=eu, fmt="parquet", row_word="row"
    )


def write_road_parquet(profile: RoadProfile, path: str | Path) -> Path:
    """Write a Parquet profile: float64 ``distance_m`` and exact ``elevation_m``, with metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    info = {
        "name": profile.name,
        "spacing_m": profile.spacing_m,
        "start_m": profile.start_m,
        "metadata": _jsonable(profile.metadata),
    }
    table = pa.table(
        {
            "distance_m": pa.array(np.asarray(profile.distance_m), type=pa.float64()),
            "elevation_m": pa.array(np.asarray(profile.elevation_m), type=pa.float64()),
        }
    )
    table = table.replace_schema_metadata({PARQUET_META_KEY: json.dumps(info).encode()})
    return _atomic_write(Path(path), lambda tmp: pq.write_table(table, tmp))


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float | int | str | bool) or obj is None:
        return obj
    return str(obj)


# --------------------------------------------------------------------------- ERD
def read_road_erd(path: str | Path, *, units: str | None = None, channel: int = 0) -> RoadProfile:
    """Read an ERD text profile; elevation from ``channel`` (0 = first), distance implied.

    Line 2 is read for the number of channels (field 1), of records (field 2) and the sample
    interval (field 6, in XUNITS); the other fields are not needed for text data. The
    distance of record i is ``i * interval``. Units come from UNITSNAM and XUNITS; a file
    without them needs the ``units`` option (default metres).
    """
    path = Path(path)
    fname = path.name
    option = parse_units(units)
    try:
        lines = path.read_text(encoding="latin-1").splitlines()
    except OSError as exc:
        raise InputError(f"road file {fname} cannot be read ({exc}).") from None
    if not lines or not lines[0].strip().upper().startswith("ERDFILEV2"):
        raise InputError(f"road file {fname} line 1: expected 'ERDFILEV2.00' (an ERD file).")
    if len(lines) < 3:
        raise InputError(f"road file {fname} ends after line {len(lines)}; the ERD header is cut.")
    fields = [f.strip() for f in lines[1].split(",") if f.strip()]
    try:
        nchan, nrec, interval = int(fields[0]), int(fields[1]), float(fields[5])
    except (IndexError, ValueError):
        raise InputError(
            f"road file {fname} line 2: expected 'nchan, nrecords, _, _, _, interval, ...', "
            f"got {lines[1].strip()!r}."
        ) from None
    if nchan < 1 or nrec < 0 or not (interval > 0 and math.isfinite(interval)):
        raise InputError(
            f"road file {fname} line 2: channels ({nchan}), records ({nrec}) and sample "
            f"interval ({interval}) must be positive."
        )
    if not 0 <= channel < nchan:
        raise InputError(f"road file {fname} has {nchan} channels; channel {channel} is not one.")
    keywords: dict[str, tuple[str, int]] = {}
    end_line = None
    for i in range(2, len(lines)):
        raw = lines[i].rstrip()
        if raw.strip().upper() == "END":
            end_line = i
            break
        key = raw[:8].strip().upper()
        if key:
            keywords.setdefault(key, (raw[8:], i + 1))
    if end_line is None:
        raise InputError(f"road file {fname} has no END line closing its header.")
    if path.with_name(path.name + ".bin").exists() or path.with_suffix(".bin").exists():
        raise InputError(f"road file {fname} has binary data (.bin), which is not supported.")
    xunit, elev_units = "", ""
    if "XUNITS" in keywords:
        xunit = keywords["XUNITS"][0].strip().lower()
        if xunit not in LENGTH_UNITS_M:
            raise InputError(
                f"road file {fname} line {keywords['XUNITS'][1]}: unknown distance unit "
                f"{xunit!r}; use one of {', '.join(LENGTH_UNITS_M)}."
            )
    if "UNITSNAM" in keywords:
        tokens = keywords["UNITSNAM"][0].split()
        if len(tokens) > channel:
            elev_units = tokens[channel].lower()
            if elev_units not in LENGTH_UNITS_M:
                raise InputError(
                    f"road file {fname} line {keywords['UNITSNAM'][1]}: unknown elevation unit "
                    f"{tokens[channel]!r}; use one of {', '.join(LENGTH_UNITS_M)}."
                )
    du, eu = _resolve_units(fname, (xunit, elev_units), option)
    values: list[float] = []
    value_lines: list[int] = []
    for i in range(end_line + 1, len(lines)):
        for tok in lines[i].replace(",", " ").split():
            try:
                values.append(float(tok))
            except ValueError:
                raise InputError(
                    f"road file {fname} line {i + 1}: {tok!r} is not a number."
                ) from None
            value_lines.append(i + 1)
    if len(values) != nchan * nrec:
        raise InputError(
            f"road file {fname}: line 2 announces {nchan} channels x {nrec} records = "
            f"{nchan * nrec} values, but the data has {len(values)}."
        )
    data = np.array(values, dtype=np.float64).reshape(nrec, nchan)
    rows = np.array(value_lines, dtype=np.int64).reshape(nrec, nchan)[:, channel]
    title = keywords.get("TITLE", ("", 0))[0].strip()
    extra = {"erd_title": title, "erd_channel": channel} if title else {"erd_channel": channel}
    return _profile_from_samples(
        path,
        interval * np.arange(nrec, dtype=np.float64),
        data[:, channel],
        dist_unit=du,
        elev_unit=eu,
        fmt="erd",
        rows=rows,
        extra_meta=extra,
    )


def write_road_erd(profile: RoadProfile, path: str | Path) -> Path:
    """Write a one-channel ERD text file (metres), readable by `read_road_erd`.

    Line 2 is ``1, n, -1, 1, 5, interval, -1,`` as in LTPP ERD exports; the distance is
    implied by the sample interval and restarts at 0 (the profile's ``start_m`` is noted in
    the title).
    """
    title = f"{profile.name} (start {profile.start_m!r} m)"

    def writer(tmp: str) -> None:
        with open(tmp, "w", encoding="latin-1", newline="\n") as fh:
            fh.write("ERDFILEV2.00\n")
            fh.write(f"{1:5d},{profile.n_points:7d},{-1:7d},{1:7d},{5:7d},")
            fh.write(f" {profile.spacing_m!r},{-1:7d},\n")
            fh.write(f"{'TITLE':<8}{title}\n")
            fh.write(f"{'SHORTNAM':<8}Elev\n{'LONGNAME':<8}Elevation\n")
            fh.write(f"{'UNITSNAM':<8}m\n{'XUNITS':<8}m\n{'XLABEL':<8}Distance\nEND\n")
            fh.writelines(f"{v!r}\n" for v in profile.elevation_m.tolist())

    return _atomic_write(Path(path), writer)


# --------------------------------------------------------------------------- dispatch
_READERS = {
    ".csv": read_road_csv,
    ".txt": read_road_csv,
    ".parquet": read_road_parquet,
    ".erd": read_road_erd,
}


def read_road_file(path: str | Path, *, units: str | None = None) -> RoadProfile:
    """Read a profile file, choosing the reader by its suffix (.csv/.txt/.parquet/.erd)."""
    path = Path(path)
    reader = _READERS.get(path.suffix.lower())
    if reader is None:
        raise InputError(
            f"road file {path.name}: unknown format {path.suffix or '(no suffix)'!r}; "
            "use .csv, .txt, .parquet or .erd."
        )
    if not path.is_file():
        raise InputError(f"road file {path} does not exist; check the path.")
    return reader(path, units=units)


def write_road(profile: RoadProfile, path: str | Path) -> Path:
    """Write a profile; the format follows the suffix (.csv, .parquet or .erd)."""
    path = Path(path)
    writers = {".csv": write_road_csv, ".parquet": write_road_parquet, ".erd": write_road_erd}
    writer = writers.get(path.suffix.lower())
    if writer is None:
        raise InputError(
            f"cannot write {path.name}: unknown format {path.suffix!r}; use .csv, .parquet or .erd."
        )
    return writer(profile, path)


# --------------------------------------------------------------------------- registry
def roads_dir() -> Path:
    """Directory of the shipped roads.

    ``TRUCKRIDE_ROADS_DIR`` if set; else the repository's ``roads/`` (an editable install);
    else the copy a regular install puts under ``<prefix>/share/truckride-sweep/roads``.
    """
    env = os.environ.get("TRUCKRIDE_ROADS_DIR")
    if env:
        return Path(env).expanduser().resolve()
    import truckride_sweep

    repo = Path(truckride_sweep.__file__).resolve().parents[1] / "roads"
    if repo.is_dir():
        return repo
    installed = Path(sys.prefix) / "share" / "truckride-sweep" / "roads"
    return installed if installed.is_dir() else repo


def _shipped_file(name: str) -> Path | None:
    base = roads_dir()
    for suffix in ROAD_SUFFIXES:
        candidate = base / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def shipped_road_names() -> list[str]:
    """Names of the shipped roads: smooth, medium, rough first, then the others sorted."""
    base = roads_dir()
    if not base.is_dir():
        return []
    names = {p.stem for p in base.iterdir() if p.suffix.lower() in ROAD_SUFFIXES and p.is_file()}
    first = [n for n in SYNTHETIC_ROAD_NAMES if n in names]
    return first + sorted(names - set(first))


def shipped_road_info(name: str) -> dict[str, Any]:
    """The sidecar ``roads/<name>.json`` of a shipped road (provenance, generation settings)."""
    sidecar = roads_dir() / f"{name}.json"
    if not sidecar.is_file():
        raise InputError(f"shipped road {name!r} has no sidecar {sidecar.name} in {roads_dir()}.")
    return json.loads(sidecar.read_text(encoding="utf-8"))


@functools.lru_cache(maxsize=64)
def _load_cached(path_str: str, mtime_ns: int, size: int, units: str | None) -> RoadProfile:
    path = Path(path_str)
    profile = read_road_file(path, units=units)
    sidecar = path.with_suffix(".json")
    if path.parent == roads_dir() and sidecar.is_file():
        info = json.loads(sidecar.read_text(encoding="utf-8"))
        meta = {**profile.metadata, **info, "shipped": True}
        profile = RoadProfile(
            path.stem, profile.spacing_m, profile.elevation_m, profile.start_m, meta
        )
    return profile


def load_road(name_or_path: str | Path | RoadProfile, *, units: str | None = None) -> RoadProfile:
    """Load a shipped road by name, or a profile file by path.

    Parameters
    ----------
    name_or_path : str, Path or RoadProfile
        A shipped name (see `shipped_road_names`) or a path to a .csv/.txt/.parquet/.erd
        file. A RoadProfile is returned unchanged.
    units : str, optional
        Units of a file whose header does not state them: the elevation unit (``"mm"``) or
        ``"distance/elevation"`` (``"ft/in"``). Default metres.

    Returns
    -------
    RoadProfile
        Read-only arrays; repeated calls on an unchanged file come from a cache.
    """
    if isinstance(name_or_path, RoadProfile):
        return name_or_path
    if not isinstance(name_or_path, str | os.PathLike):
        raise InputError(f"road must be a name or a file path, not {type(name_or_path).__name__}.")
    text = os.fspath(name_or_path)
    path: Path | None = None
    if isinstance(name_or_path, str) and "/" not in text and "\\" not in text and text:
        path = _shipped_file(text)
    if path is None:
        path = Path(text).expanduser()
        if not path.is_file():
            if path.suffix.lower() in ROAD_SUFFIXES or os.sep in text:
                raise InputError(f"road file {text} does not exist; check the path.")
            names = ", ".join(shipped_road_names()) or "none found"
            raise InputError(
                f"road {text!r} is neither a shipped road ({names}) nor an existing file."
            )
    path = path.resolve()
    stat = path.stat()
    units_key = None if units is None else str(units).strip().lower()
    cached = _load_cached(str(path), stat.st_mtime_ns, stat.st_size, units_key)
    return dataclasses.replace(cached, metadata=copy.deepcopy(cached.metadata))


# --------------------------------------------------------------------------- synthetic roads
#: Generation settings of the shipped synthetic roads (MODEL.md section 5): thesis Table 3.3
#: RI and Table 3.4 lengths; ISO 8608 w = 2 over 0.011-2.83 cycles/m, 0.05 m spacing.
SHIPPED_SYNTHETIC_SPECS: dict[str, dict[str, Any]] = {
    "smooth": {"target_ri_mkm": 1.59, "length_m": 747.6, "seed": 860801},
    "medium": {"target_ri_mkm": 4.37, "length_m": 747.0, "seed": 860802},
    "rough": {"target_ri_mkm": 5.94, "length_m": 447.0, "seed": 860803},
}
SHIPPED_SPACING_M = 0.05
#: Gd(n0) used to synthesise before scaling to the target RI (class A geometric mean).
SHIPPED_SEED_GD_N0_M3 = 16e-6


def _synthesize_shipped(name: str, spec: dict[str, Any]) -> RoadProfile:
    from truckride_sweep import roughness as rough

    base = rough.synthesize_iso8608(
        length_m=float(spec["length_m"]),
        seed=int(spec["seed"]),
        gd_n0_m3=float(spec["synthesis_gd_n0_m3"]),
        spacing_m=float(spec["spacing_m"]),
        waviness=float(spec["waviness"]),
        n_min_cpm=float(spec["n_min_cpm"]),
        n_max_cpm=float(spec["n_max_cpm"]),
        name=name,
    )
    return rough.scale_to_ri(base, float(spec["target_ri_mkm"]))


def regenerate_shipped_road(name: str) -> RoadProfile:
    """Rebuild a shipped synthetic road from its sidecar ``roads/<name>.json``."""
    info = shipped_road_info(name)
    if info.get("kind") != "iso8608-synthetic":
        raise InputError(f"shipped road {name!r} is measured data, not a synthetic road.")
    return _synthesize_shipped(name, info["generation"])


def write_shipped_synthetic_roads(directory: str | Path | None = None) -> list[Path]:
    """(Re)build smooth/medium/rough as ``<name>.parquet`` plus a ``<name>.json`` sidecar."""
    import hashlib

    from truckride_sweep import roughness as rough

    directory = Path(directory) if directory is not None else roads_dir()
    written = []
    for name, base_spec in SHIPPED_SYNTHETIC_SPECS.items():
        spec = {
            **base_spec,
            "spacing_m": SHIPPED_SPACING_M,
            "synthesis_gd_n0_m3": SHIPPED_SEED_GD_N0_M3,
            "waviness": rough.ISO8608_WAVINESS,
            "n_min_cpm": rough.ISO8608_N_MIN_CPM,
            "n_max_cpm": rough.ISO8608_N_MAX_CPM,
        }
        profile = _synthesize_shipped(name, spec)
        summary = rough.road_summary(profile)
        sidecar = {
            "name": name,
            "kind": "iso8608-synthetic",
            "description": (
                f"Random ISO 8608 profile (w = 2, {spec['n_min_cpm']}-{spec['n_max_cpm']} "
                f"cycles/m) scaled to the thesis's RI {spec['target_ri_mkm']} m/km (Table 3.3), "
                f"length {spec['length_m']} m (Table 3.4); stands in for the unpublished Ottawa "
                "highway profiles."
            ),
            "generation": spec,
            "regenerate": "truckride_sweep.road.regenerate_shipped_road(name)",
            "gd_n0_m3": float(profile.metadata["gd_n0_m3"]),
            "iso_class_of_gd_n0": rough.iso8608_class(float(profile.metadata["gd_n0_m3"])),
            "scale_factor": float(profile.metadata["scale_factor"]),
            "ri_mkm": summary["ri_mkm"],
            "iri_mkm": summary["iri_mkm"],
            "welch_fit_gd_n0_m3": summary["gd_n0_m3"],
            "n_points": profile.n_points,
            "elevation_sha256": hashlib.sha256(profile.elevation_m.tobytes()).hexdigest(),
            "numpy_version": np.__version__,
            "licence": "CC0-1.0 (generated by truckride-sweep)",
        }
        meta = {**profile.metadata, **{k: v for k, v in sidecar.items() if k != "generation"}}
        profile = profile.replace(metadata=meta)
        written.append(write_road_parquet(profile, directory / f"{name}.parquet"))
        side_path = directory / f"{name}.json"
        _atomic_write(
            side_path,
            lambda tmp, s=sidecar: Path(tmp).write_text(
                json.dumps(s, indent=2) + "\n", encoding="utf-8"
            ),
        )
        written.append(side_path)
    _load_cached.cache_clear()
    return written

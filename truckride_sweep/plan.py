"""Sweep specs: loading, validation and expansion into jobs with stable ids.

A sweep spec is a TOML file written by hand (see the README, "Sweeps")::

    name = "unbalance-speed"
    [simulation]            # dt_s, duration_s, run_in_s, taper_m, tire_model, psd, ...
    [vehicle]               # preset = "thesis-truck" and any Vehicle field as an override
    [grid]                  # crossed axes: every combination; a scalar is a fixed value
    speed_kmh = [60, 80, 100]
    [[grid.zip]]            # axes that vary together: one crossed axis
    me_f_kgm = [0.0, 0.2]
    me_r_kgm = [0.0, 0.4]

    [replicates]            # repeat every grid point with random phases / road realizations
    n = 20
    seed = 2026
    road = true
    unbalance_phase_f_deg = [0, 90]
    [design]                # or: a Sobol / Morris / Latin-hypercube sample instead of a grid
    method = "sobol"
    n = 256
    [design.ranges]
    speed_kmh = [60, 100]

(see `truckride_sweep.replicates` for how the draws are made).

A spec may also ``include = ["other.toml", ...]``: its jobs are then the union of the included
specs' jobs (and of its own grid, if it has one). Each spec file is a *group*; a job that
belongs to several groups is run once.

Every job is a flat dict of plain values. Its id is a short SHA-256 of the canonical JSON of
everything that determines its numbers: the excitation and simulation settings, every resolved
vehicle parameter, the road's name and content hash, and `MODEL_VERSION`. The same job therefore
has the same id in any sweep, on any machine, and a results directory can be resumed safely.

This module orchestrates only: the physics (and its own validation) lives in
`truckride_sweep.simulate`; here the spec's keys and types are checked so that an error can
name the key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from truckride_sweep import MODEL_VERSION
from truckride_sweep.errors import InputError
from truckride_sweep.replicates import (
    ROAD_FACTOR,
    DesignSpec,
    ReplicateSpec,
    design_matrix,
    parse_design,
    parse_replicates,
    realization_index,
    realize_road,
    replicate_draws,
    road_reference,
    road_seed,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Excitation axes (keyword arguments of `simulate`) and what their values must be.
EXCITATION_AXES: dict[str, str] = {
    "me_f_kgm": "nonneg",
    "me_r_kgm": "nonneg",
    "unbalance_phase_f_deg": "finite",
    "unbalance_phase_r_deg": "finite",
    "runout_f_m": "nonneg",
    "runout_r_m": "nonneg",
    "runout_phase_f_deg": "finite",
    "runout_phase_r_deg": "finite",
}

#: Every axis name a `[grid]` may use (plus ``vehicle.<field>``), with its kind.
AXES: dict[str, str] = {
    "speed_kmh": "positive",
    "road": "road",
    **EXCITATION_AXES,
    "tire_model": "tire_model",
    "dt_s": "positive",
}

#: Keys of `[simulation]` with their defaults (MODEL.md sections 5 and 6).
SIMULATION_DEFAULTS: dict[str, Any] = {
    "dt_s": 1e-3,
    "duration_s": None,  # the window runs until the front wheel reaches the end of the road
    "run_in_s": 3.0,
    "taper_m": 20.0,
    "tire_model": "footprint",
    "psd": False,
    "psd_resolution_hz": 0.25,
    "psd_max_frequency_hz": 50.0,  # keeps PSD tables small; covers 2x wheel frequency at 100 km/h
    "driver_offset_m": None,  # also ride measures at a point this far ahead of the CG
}
_SIMULATION_KINDS = {
    "dt_s": "positive",
    "duration_s": "positive",
    "run_in_s": "nonneg",
    "taper_m": "nonneg",
    "tire_model": "tire_model",
    "psd": "bool",
    "psd_resolution_hz": "positive",
    "psd_max_frequency_hz": "positive",
    "driver_offset_m": "finite",
}
TIRE_MODELS = ("footprint", "point")
_TOP_KEYS = ("name", "description", "simulation", "vehicle", "grid", "include", "replicates",
             "design")
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

#: Column order of the job parameters in plan and results tables.
PARAM_COLUMNS: tuple[str, ...] = (
    "speed_kmh",
    "road",
    *EXCITATION_AXES,
    "tire_model",
    "dt_s",
    "duration_s",
    "run_in_s",
    "taper_m",
    "driver_offset_m",
)

#: Columns of every job row after the parameters: the replicate index (-1 outside replicates),
#: the seed of the road realization (-1: the road as given) and the synthetic road reference
#: (JSON, empty for the road as given). The job id does not hash them: the road's content hash
#: already tells realizations apart, and the phases drawn are parameters.
RANDOM_COLUMNS: tuple[str, ...] = ("replicate", "road_seed", "road_ref")

#: Rough cost model of one job, used only for the run-time estimate printed by `sweep plan`:
#: seconds per RK4 step of the kernel, plus seconds per recorded sample for the measures and a
#: fixed cost per job (benchmarks/bench_kernel.py and bench_sweep.py on the 2-core development
#: machine: 0.29 and 0.06 us per step, 1.5 ms of measures per 30 000 samples).
S_PER_STEP = {"footprint": 0.3e-6, "point": 0.07e-6}
S_PER_SAMPLE_MEASURES = 0.06e-6
S_PER_JOB = 1e-3


@dataclass(frozen=True)
class SweepSpec:
    """A parsed and type-checked sweep spec (one TOML file, plus the specs it includes)."""

    name: str
    description: str
    source: str
    text: str
    base_dir: Path
    simulation: dict[str, Any]
    vehicle_preset: str
    vehicle_overrides: dict[str, float]
    #: Crossed axes in spec order; each item is a tuple of axis names that vary together
    #: (one name for a plain axis, several for a zip group) and the list of their value tuples.
    axes: tuple[tuple[tuple[str, ...], tuple[tuple[Any, ...], ...]], ...]
    has_grid: bool
    includes: tuple[SweepSpec, ...] = ()
    replicates: ReplicateSpec | None = None
    design: DesignSpec | None = None

    @property
    def psd(self) -> bool:
        """Whether PSDs are stored (true if this spec or any included spec asks for them)."""
        return bool(self.simulation["psd"]) or any(s.psd for s in self.includes)

    def psd_settings(self) -> tuple[float, float] | None:
        """None if no PSDs are stored, else (resolution_hz, max_frequency_hz).

        An including spec's own settings win; else the first included spec storing PSDs.
        """
        if self.simulation["psd"]:
            return (float(self.simulation["psd_resolution_hz"]),
                    float(self.simulation["psd_max_frequency_hz"]))
        for inc in self.includes:
            s = inc.psd_settings()
            if s is not None:
                return s
        return None

    def varying_axes(self) -> list[str]:
        """Names of this spec's own axes with more than one value, in spec order."""
        return [n for names, values in self.axes if len(values) > 1 for n in names]

    def all_texts(self) -> dict[str, str]:
        """Source text of this spec and of every spec it includes, keyed by source."""
        out = {self.source: self.text}
        for inc in self.includes:
            out.update(inc.all_texts())
        return out


@dataclass
class Plan:
    """The expanded, validated jobs of a sweep.

    Attributes
    ----------
    spec : SweepSpec
        The spec the plan came from.
    jobs : pandas.DataFrame
        One row per job, in expansion order: ``job_id``, ``groups`` (comma-separated names of
        the spec groups the job belongs to), the parameters of `PARAM_COLUMNS`, ``road_sha256``,
        ``vehicle_preset``, ``vehicle.<field>`` for every vehicle parameter, and
        ``simulated_s`` (run-in plus resolved window).
    roads : dict
        `RoadProfile` of every road file used, keyed by its content hash (``road_sha256``).
        Road realizations are not in it: workers regenerate them from ``road_ref``.
    groups : dict
        Per group name: description, the axes it sweeps, its replicates and design.
    design : pandas.DataFrame or None
        For specs with a ``[design]``: one row per design point, ``group``, ``design_index``
        (SALib's row order), ``job_id`` and the sampled value of every factor (the raw value
        for ``road_realization``). Several points may share a job (identical parameters).
    """

    spec: SweepSpec
    jobs: pd.DataFrame
    roads: dict[str, Any]
    groups: dict[str, dict[str, Any]] = field(default_factory=dict)
    design: pd.DataFrame | None = None

    @property
    def n_jobs(self) -> int:
        """Number of distinct jobs."""
        return len(self.jobs)

    def axes(self) -> list[str]:
        """Every axis swept by any group, in first-seen order."""
        seen: list[str] = []
        for g in self.groups.values():
            seen.extend(a for a in g["axes"] if a not in seen)
        return seen

    def job_dicts(self) -> list[dict[str, Any]]:
        """Jobs as plain dicts (numpy scalars converted to Python values)."""
        records = self.jobs.to_dict(orient="records")
        return [{k: _plain(v) for k, v in r.items()} for r in records]

    def estimate_runtime_s(self, n_workers: int = 1) -> float:
        """Rough wall-clock estimate of running every job on `n_workers` workers."""
        return estimate_runtime_s(self.jobs, n_workers)


# --------------------------------------------------------------------------- loading
def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep spec file.

    Raises
    ------
    InputError
        If the file is missing or not valid TOML, or any key is unknown, of the wrong type or
        not physical; the message names the file and the key.
    """
    return _load_spec(Path(path), stack=())


def _load_spec(path: Path, stack: tuple[Path, ...]) -> SweepSpec:
    resolved = path.resolve()
    if resolved in stack:
        raise InputError(f"{path}: include cycle ({' -> '.join(p.name for p in stack)}); "
                         "remove the include that points back.")
    if not path.is_file():
        raise InputError(f"sweep spec {path} not found; check the path.")
    text = path.read_text(encoding="utf-8")
    return parse_spec(text, source=str(path), base_dir=path.parent, _stack=(*stack, resolved))


def parse_spec(
    text: str,
    *,
    source: str = "<spec>",
    base_dir: str | Path = ".",
    _stack: tuple[Path, ...] = (),
) -> SweepSpec:
    """Parse and check the text of a sweep spec (see the module docstring for the format).

    Parameters
    ----------
    text : str
        TOML text.
    source : str
        Name used in error messages (usually the file path).
    base_dir : path
        Directory that relative road paths and includes are resolved against.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: not valid TOML ({exc}); fix the syntax.") from None
    base = Path(base_dir)

    def err(msg: str) -> InputError:
        return InputError(f"{source}: {msg}")

    for key in data:
        if key not in _TOP_KEYS:
            raise err(f"unknown key {key!r}; valid top-level keys are {', '.join(_TOP_KEYS)}.")
    name = data.get("name")
    if name is None:
        raise err("key 'name' is missing; add name = \"my-sweep\" (results go to results/<name>/).")
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise err(f"name = {name!r} must be a string of letters, digits, '-', '_' or '.'.")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise err("description must be a string.")

    # [simulation]
    sim_in = data.get("simulation", {})
    if not isinstance(sim_in, dict):
        raise err("simulation must be a table ([simulation]).")
    simulation = dict(SIMULATION_DEFAULTS)
    for key, value in sim_in.items():
        if key not in _SIMULATION_KINDS:
            raise err(f"unknown key simulation.{key}; valid keys are "
                      f"{', '.join(_SIMULATION_KINDS)}.")
        simulation[key] = _check_value(f"simulation.{key}", value, _SIMULATION_KINDS[key], err)

    # [vehicle]
    veh_in = data.get("vehicle", {})
    if not isinstance(veh_in, dict):
        raise err("vehicle must be a table ([vehicle]).")
    from truckride_sweep.vehicle import PRESETS, parameter_names

    vehicle_fields = parameter_names()
    preset = veh_in.get("preset", "thesis-truck")
    if not isinstance(preset, str) or preset not in PRESETS:
        raise err(f"vehicle.preset = {preset!r} is unknown; available presets: "
                  f"{', '.join(sorted(PRESETS))}.")
    overrides: dict[str, float] = {}
    for key, value in veh_in.items():
        if key == "preset":
            continue
        if key not in vehicle_fields:
            raise err(f"unknown key vehicle.{key}; valid vehicle parameters are "
                      f"{', '.join(vehicle_fields)}.")
        overrides[key] = _check_value(f"vehicle.{key}", value, "positive", err)

    # [grid]
    grid_in = data.get("grid")
    has_grid = grid_in is not None
    axes: list[tuple[tuple[str, ...], tuple[tuple[Any, ...], ...]]] = []
    used: set[str] = set()
    if grid_in is not None:
        if not isinstance(grid_in, dict):
            raise err("grid must be a table ([grid]).")
        for key, value in grid_in.items():
            if key == "zip":
                if isinstance(value, dict):
                    value = [value]
                if not isinstance(value, list) or not all(isinstance(z, dict) for z in value):
                    raise err("grid.zip must be one or more tables ([[grid.zip]]).")
                for i, group in enumerate(value):
                    axes.append(_zip_group(f"grid.zip[{i}]", group, vehicle_fields, used, err))
            elif key == "vehicle" and isinstance(value, dict):
                for vkey, vvalue in value.items():
                    axes.append(_axis(f"vehicle.{vkey}", vvalue, vehicle_fields, used, err))
            else:
                axes.append(_axis(key, value, vehicle_fields, used, err))
    for name_ in used:
        if name_ in sim_in:
            raise err(f"{name_} is given both in [simulation] and in [grid]; give it once.")
        if name_.startswith("vehicle.") and name_[8:] in overrides:
            raise err(f"{name_} is given both in [vehicle] and in [grid]; give it once.")

    # [replicates] and [design]
    replicates = None
    if "replicates" in data:
        replicates = parse_replicates(data["replicates"], err)
        for key in replicates.phases:
            if key in used:
                raise err(f"{key} is drawn in [replicates] and given in [grid]; give it in one "
                          "place.")
    design = None
    if "design" in data:
        if replicates is not None:
            raise err("a spec cannot have both [replicates] and [design]; in a design, make "
                      "the phases factors in [design.ranges] and the road one with "
                      "design.road_realizations = 16.")
        if grid_in is None:
            raise err("[design] needs a [grid] giving the fixed values (at least road).")

        def design_axis_kind(key: str, where: str) -> str:
            if key in used:
                raise err(f"{key} is given both in [grid] and in [design.ranges]; give it once.")
            if key in sim_in:
                raise err(f"{key} is given both in [simulation] and in [design.ranges]; give it "
                          "once.")
            if key.startswith("vehicle.") and key[8:] in overrides:
                raise err(f"{key} is given both in [vehicle] and in [design.ranges]; give it "
                          "once.")
            try:
                return _axis_kind(key, vehicle_fields, err)
            except InputError:
                raise err(f"unknown axis {where}; valid axes are "
                          f"{', '.join(a for a in AXES if a not in ('road', 'tire_model'))} "
                          "and vehicle.<parameter>.") from None

        design = parse_design(data["design"], err, design_axis_kind)
        multi = [n for names, values in axes if len(values) > 1 for n in names]
        if multi:
            raise err(f"grid.{multi[0]} has several values, but a spec with [design] takes "
                      "fixed values in [grid]; give one value, or move it to [design.ranges].")

    # include
    inc_in = data.get("include", [])
    if isinstance(inc_in, str):
        inc_in = [inc_in]
    if not isinstance(inc_in, list) or not all(isinstance(s, str) for s in inc_in):
        raise err("include must be a list of spec file paths.")
    includes = []
    for inc in inc_in:
        inc_path = Path(inc) if Path(inc).is_absolute() else base / inc
        if not inc_path.is_file():
            raise err(f"include {inc!r}: file {inc_path} not found; check the path.")
        includes.append(_load_spec(inc_path, stack=_stack))
    if not has_grid and not includes:
        raise err("the spec has no [grid] and no include; add a [grid] with at least one axis.")

    return SweepSpec(
        name=name,
        description=description,
        source=source,
        text=text,
        base_dir=base,
        simulation=simulation,
        vehicle_preset=preset,
        vehicle_overrides=overrides,
        axes=tuple(axes),
        has_grid=has_grid,
        includes=tuple(includes),
        replicates=replicates,
        design=design,
    )


def _axis_kind(key: str, vehicle_fields: tuple[str, ...], err) -> str:
    if key in AXES:
        return AXES[key]
    if key.startswith("vehicle."):
        if key[8:] in vehicle_fields:
            return "positive"
        raise err(f"unknown axis grid.{key}; valid vehicle parameters are "
                  f"{', '.join(vehicle_fields)}.")
    raise err(f"unknown axis grid.{key}; valid axes are {', '.join(AXES)} and "
              "vehicle.<parameter>.")


def _axis(key, value, vehicle_fields, used, err):
    kind = _axis_kind(key, vehicle_fields, err)
    if key in used:
        raise err(f"axis {key} is given twice in [grid]; give it once.")
    used.add(key)
    values = _axis_values(f"grid.{key}", value, kind, err)
    return (key,), tuple((v,) for v in values)


def _zip_group(where, group, vehicle_fields, used, err):
    if not group:
        raise err(f"{where} is empty; list at least one axis in it.")
    names: list[str] = []
    columns: list[list[Any]] = []
    items = []
    for key, value in group.items():
        if key == "vehicle" and isinstance(value, dict):  # dotted keys vehicle.<field> = [...]
            items.extend((f"vehicle.{k}", v) for k, v in value.items())
        else:
            items.append((key, value))
    for key, value in items:
        kind = _axis_kind(key, vehicle_fields, err)
        if key in used:
            raise err(f"axis {key} is given twice in [grid]; give it once.")
        used.add(key)
        if not isinstance(value, list):
            raise err(f"{where}.{key} must be a list (zipped axes vary together).")
        names.append(key)
        columns.append(_axis_values(f"{where}.{key}", value, kind, err, unique=False))
    lengths = {n: len(c) for n, c in zip(names, columns, strict=True)}
    if len(set(lengths.values())) > 1:
        detail = ", ".join(f"{n} has {k}" for n, k in lengths.items())
        raise err(f"{where}: zipped axes must have the same length ({detail}); "
                  "give every axis in the group as many values.")
    rows = tuple(zip(*columns, strict=True))
    if len(set(rows)) != len(rows):
        raise err(f"{where} repeats a combination of values; list each combination once.")
    return tuple(names), rows


def _axis_values(where: str, value: Any, kind: str, err, unique: bool = True) -> list[Any]:
    values = value if isinstance(value, list) else [value]
    if not values:
        raise err(f"{where} is an empty list; give at least one value.")
    out = [_check_value(f"{where}[{i}]" if isinstance(value, list) else where, v, kind, err)
           for i, v in enumerate(values)]
    if unique and len(set(out)) != len(out):
        raise err(f"{where} repeats a value; list each value once.")
    return out


def _check_value(where: str, v: Any, kind: str, err) -> Any:
    if kind == "bool":
        if not isinstance(v, bool):
            raise err(f"{where} must be true or false, got {v!r}.")
        return v
    if kind == "tire_model":
        if v not in TIRE_MODELS:
            raise err(f"{where} = {v!r} is not a tire model; use 'footprint' or 'point'.")
        return v
    if kind == "road":
        if not isinstance(v, str) or not v.strip():
            raise err(f"{where} must be a road name (e.g. 'smooth') or a file path, got {v!r}.")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise err(f"{where} must be a number, got {v!r}.")
    x = float(v)
    if not math.isfinite(x):
        raise err(f"{where} = {v!r} must be finite.")
    if kind == "positive" and x <= 0.0:
        raise err(f"{where} = {v!r} is not physical; it must be positive.")
    if kind == "nonneg" and x < 0.0:
        raise err(f"{where} = {v!r} is not physical; it must be zero or positive.")
    return x


# --------------------------------------------------------------------------- expansion
def expand(spec: SweepSpec) -> list[dict[str, Any]]:
    """Expand a spec (and its includes) into raw job dicts, one per grid point.

    The dicts hold the parameters of `PARAM_COLUMNS`, the vehicle preset and overrides, the
    road as written with the directory it is relative to, and the group name. Jobs are not
    deduplicated and not validated here (see `make_plan`).
    """
    jobs: list[dict[str, Any]] = []
    for inc in spec.includes:
        jobs.extend(expand(inc))
    if not spec.has_grid:
        return jobs
    base: dict[str, Any] = {
        "speed_kmh": None,
        "road": None,
        **dict.fromkeys(EXCITATION_AXES, 0.0),
        "tire_model": spec.simulation["tire_model"],
        "dt_s": float(spec.simulation["dt_s"]),
        "duration_s": spec.simulation["duration_s"],
        "run_in_s": float(spec.simulation["run_in_s"]),
        "taper_m": float(spec.simulation["taper_m"]),
        "driver_offset_m": spec.simulation["driver_offset_m"],
    }
    names = [n for names_, _ in spec.axes for n in names_]
    sampled = list(spec.design.ranges) if spec.design is not None else []
    for req in ("speed_kmh", "road"):
        if req not in names and req not in sampled:
            raise InputError(f"{spec.source}: grid.{req} is missing; every sweep must give it "
                             f"(a scalar for a fixed value).")
    for combo in itertools.product(*(values for _, values in spec.axes)):
        job = dict(base)
        overrides = dict(spec.vehicle_overrides)
        for (axis_names, _), value_tuple in zip(spec.axes, combo, strict=True):
            for n, v in zip(axis_names, value_tuple, strict=True):
                if n.startswith("vehicle."):
                    overrides[n[8:]] = v
                else:
                    job[n] = v
        job["_road_dir"] = spec.base_dir
        job["_group"] = spec.name
        job["_replicate"] = -1
        job["_road_seed"] = None
        if spec.design is not None:
            jobs.extend(_design_jobs(spec, job, overrides))
        elif spec.replicates is not None:
            for r in range(spec.replicates.n):
                draws = replicate_draws(spec.replicates, r)
                rjob = {**job, **{k: v for k, v in draws.items() if k != "road_seed"},
                        "_replicate": r, "_road_seed": draws["road_seed"]}
                rjob["_vehicle"] = (spec.vehicle_preset, tuple(sorted(overrides.items())))
                jobs.append(rjob)
        else:
            job["_vehicle"] = (spec.vehicle_preset, tuple(sorted(overrides.items())))
            jobs.append(job)
    return jobs


def _design_jobs(spec: SweepSpec, base: dict[str, Any], overrides: dict[str, float]):
    """One raw job per row of the spec's design matrix (SALib's order)."""
    design = spec.design
    x = design_matrix(design)
    factors = design.factors()
    out = []
    for i, row in enumerate(x):
        job = dict(base)
        ov = dict(overrides)
        for name, value in zip(factors, row.tolist(), strict=True):
            if name == ROAD_FACTOR:
                k = realization_index(value, design.road_realizations)
                job["_road_seed"] = road_seed(design.seed, k)
            elif name.startswith("vehicle."):
                ov[name[8:]] = float(value)
            else:
                job[name] = float(value)
        job["_vehicle"] = (spec.vehicle_preset, tuple(sorted(ov.items())))
        job["_design"] = (i, dict(zip(factors, row.tolist(), strict=True)))
        out.append(job)
    return out


def make_plan(spec: SweepSpec, *, check_runs: bool = True) -> Plan:
    """Expand a spec into validated, deduplicated jobs with stable ids.

    Every road is loaded once, every vehicle is built once, and every distinct
    (vehicle, road, speed, time step, window) is checked with `simulate.validate_run`, so that
    a road too short for a speed is an error here rather than a failed job later.

    Raises
    ------
    InputError
        Naming the spec, the key and the offending values.
    """
    from truckride_sweep.vehicle import get_preset, parameter_names

    raw = expand(spec)
    if not raw:
        raise InputError(f"{spec.source}: the sweep has no jobs; give every axis a value.")
    vehicles: dict[tuple, Any] = {}
    roads_by_ref: dict[tuple[str, str], tuple[str, Any]] = {}
    roads: dict[str, Any] = {}
    spans: dict[tuple, Any] = {}
    rows: dict[str, dict[str, Any]] = {}
    group_members: dict[str, list[str]] = {}
    design_rows: list[dict[str, Any]] = []
    fields = parameter_names()
    for job in raw:
        vkey = job.pop("_vehicle")
        if vkey not in vehicles:
            preset, overrides = vkey
            try:
                vehicles[vkey] = get_preset(preset, **dict(overrides))
            except InputError as exc:
                keys = ", ".join(f"vehicle.{k}={v:g}" for k, v in overrides) or preset
                raise InputError(f"{spec.source}: vehicle ({keys}): {exc}") from None
        vehicle = vehicles[vkey]
        road_dir = job.pop("_road_dir")
        group = job.pop("_group")
        replicate = job.pop("_replicate")
        seed = job.pop("_road_seed")
        design_point = job.pop("_design", None)
        ref = (job["road"], str(road_dir), seed)
        if ref not in roads_by_ref:
            if seed is None:
                profile = _load_road(job["road"], road_dir, spec.source)
                road_ref = ""
                roads.setdefault(road_sha256(profile), profile)
            else:
                try:
                    road_ref = road_reference(job["road"], seed)
                except InputError as exc:
                    raise InputError(f"{spec.source}: {exc}") from None
                profile = realize_road(road_ref)
            roads_by_ref[ref] = (road_sha256(profile), profile, road_ref)
        sha, profile, road_ref = roads_by_ref[ref]
        row = {k: job[k] for k in PARAM_COLUMNS}
        row["replicate"] = int(replicate)
        row["road_seed"] = -1 if seed is None else int(seed)
        row["road_ref"] = road_ref
        row["road_sha256"] = sha
        row["vehicle_preset"] = vkey[0]
        for f in fields:
            row[f"vehicle.{f}"] = float(getattr(vehicle, f))
        jid = job_id(row)
        if jid not in rows:
            span_key = (vkey, sha, row["speed_kmh"], row["dt_s"], row["duration_s"],
                        row["run_in_s"])
            if span_key not in spans:
                spans[span_key] = _validate_run(vehicle, profile, row, spec.source, check_runs)
            row["simulated_s"] = spans[span_key]
            rows[jid] = {"job_id": jid, "groups": [], **row}
        if group not in rows[jid]["groups"]:
            rows[jid]["groups"].append(group)
        group_members.setdefault(group, []).append(jid)
        if design_point is not None:
            design_rows.append({"group": group, "design_index": design_point[0], "job_id": jid,
                                **design_point[1]})
    for r in rows.values():
        r["groups"] = ",".join(r["groups"])
    df = pd.DataFrame(list(rows.values()))
    df["duration_s"] = df["duration_s"].astype("float64")
    df["replicate"] = df["replicate"].astype("int64")
    df["road_seed"] = df["road_seed"].astype("int64")
    design = pd.DataFrame(design_rows) if design_rows else None
    return Plan(spec=spec, jobs=df, roads=roads, groups=_group_info(spec), design=design)


def _group_info(spec: SweepSpec) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for inc in spec.includes:
        for k, v in _group_info(inc).items():
            out.setdefault(k, v)
    if spec.has_grid:
        if spec.name in out:
            raise InputError(f"{spec.source}: two included specs are both named {spec.name!r}; "
                             "give every spec a distinct name.")
        out[spec.name] = {
            "description": spec.description,
            "axes": spec.varying_axes(),
            "zips": [list(n) for n, _ in spec.axes if len(n) > 1],
            "source": spec.source,
            "replicates": None if spec.replicates is None else spec.replicates.to_dict(),
            "design": None if spec.design is None else spec.design.to_dict(),
        }
    return out


def _load_road(name: str, base_dir: Path, source: str):
    from truckride_sweep.road import load_road, shipped_road_names

    shipped = shipped_road_names()
    if name in shipped:
        target: str | Path = name
    else:
        p = Path(name)
        target = p if p.is_absolute() else base_dir / p
        if not Path(target).is_file():
            raise InputError(
                f"{source}: road {name!r} is neither a shipped road ({', '.join(shipped)}) "
                f"nor a file (looked for {target}); check the name or path."
            )
    try:
        return load_road(target)
    except InputError as exc:
        raise InputError(f"{source}: road {name!r}: {exc}") from None


def _validate_run(vehicle, profile, row, source: str, check: bool) -> float:
    """Check that the run fits on the road; return the simulated time (run-in + window)."""
    if not check:
        dur = row["duration_s"]
        return float("nan") if dur is None else row["run_in_s"] + dur
    from truckride_sweep.simulate import validate_run

    try:
        span = validate_run(vehicle, profile, speed_kmh=row["speed_kmh"], dt_s=row["dt_s"],
                            duration_s=row["duration_s"], run_in_s=row["run_in_s"])
    except InputError as exc:
        raise InputError(
            f"{source}: job speed_kmh={row['speed_kmh']:g}, road={row['road']!r}: {exc}"
        ) from None
    return float(row["run_in_s"] + span.duration_s)


# --------------------------------------------------------------------------- identity
def road_sha256(profile) -> str:
    """Short content hash of a road profile (grid spacing, start and elevations)."""
    h = hashlib.sha256()
    h.update(repr((float(profile.spacing_m), float(profile.start_m))).encode())
    h.update(np.ascontiguousarray(profile.elevation_m, dtype="<f8").tobytes())
    return h.hexdigest()[:16]


def job_id(row: dict[str, Any]) -> str:
    """Stable id of a job: 16 hex digits of the SHA-256 of its canonical JSON.

    The hash covers `MODEL_VERSION`, every parameter of `PARAM_COLUMNS`, the road's name and
    content hash and every ``vehicle.<field>`` value; it ignores the preset's label, the group
    and anything about how results are stored.
    """
    payload = {"model_version": MODEL_VERSION}
    for k in PARAM_COLUMNS:
        payload[k] = _plain(row[k])
    payload["road_sha256"] = row["road_sha256"]
    for k, v in row.items():
        if k.startswith("vehicle."):
            payload[k] = float(v)
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _plain(v: Any) -> Any:
    """Python scalar for a numpy/pandas scalar; NaN (a missing duration) becomes None."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and math.isnan(v):
        return None
    return v


# --------------------------------------------------------------------------- estimate
def estimate_runtime_s(jobs: pd.DataFrame, n_workers: int = 1) -> float:
    """Rough wall-clock seconds to run `jobs` on `n_workers` (see `S_PER_STEP`)."""
    if len(jobs) == 0:
        return 0.0
    steps = jobs["simulated_s"].fillna(0.0) / jobs["dt_s"]
    per_step = jobs["tire_model"].map(S_PER_STEP).fillna(S_PER_STEP["footprint"])
    seconds = steps * (per_step + S_PER_SAMPLE_MEASURES) + S_PER_JOB
    return float(seconds.sum()) / max(1, n_workers)


def format_plan(plan: Plan, n_workers: int = 1) -> str:
    """Human summary of a plan: job count, axes with their values, run-time estimate."""
    lines = [f"sweep {plan.spec.name!r}: {plan.n_jobs} jobs"]
    if plan.spec.description:
        lines.append(f"  {plan.spec.description}")
    for gname, g in plan.groups.items():
        n = int(plan.jobs["groups"].str.split(",").map(lambda gs, g=gname: g in gs).sum())
        if len(plan.groups) > 1:
            lines.append(f"group {gname}: {n} jobs, axes: {', '.join(g['axes']) or '(none)'}")
    lines.append("axes:")
    for axis in plan.axes() or []:
        col = axis if axis in plan.jobs.columns else axis
        values = pd.unique(plan.jobs[col])
        shown = ", ".join(_fmt(v) for v in values[:12]) + (" ..." if len(values) > 12 else "")
        lines.append(f"  {axis} ({len(values)}): {shown}")
    if not plan.axes():
        lines[-1] = "axes: (none)"
    rep_lines, des_lines = [], []
    for gname, g in plan.groups.items():
        prefix = f"  {gname}: " if len(plan.groups) > 1 else "  "
        rep = g.get("replicates")
        if rep:
            drawn = ", ".join((["road realization"] if rep["road"] else [])
                              + [f"{k} in [{lo:g}, {hi:g}]"
                                 for k, (lo, hi) in rep["phases"].items()])
            rep_lines.append(f"{prefix}{rep['n']} per grid point, seed {rep['seed']}; "
                             f"random: {drawn or 'nothing'} (the same draws at every grid "
                             "point)")
        des = g.get("design")
        if des:
            n_distinct = (plan.design[plan.design["group"] == gname]["job_id"].nunique()
                          if plan.design is not None else 0)
            factors = [f"{k} [{lo:g}, {hi:g}]" for k, (lo, hi) in des["ranges"].items()]
            if des["road_realizations"]:
                factors.append(f"road_realization (1 of {des['road_realizations']})")
            des_lines.append(f"{prefix}{des['method']}, n = {des['n']}, seed {des['seed']}: "
                             f"{des['n_points']} points ({n_distinct} distinct jobs) over "
                             f"{len(factors)} factors: {', '.join(factors)}")
    if rep_lines:
        lines.extend(["replicates:", *rep_lines])
    if des_lines:
        lines.extend(["design:", *des_lines])
    est = plan.estimate_runtime_s(n_workers)
    lines.append(f"estimated run time: {_fmt_duration(est)} on {n_workers} worker(s) "
                 "(rough; excludes start-up and compilation)")
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, (float, np.floating)) else str(v)


def _fmt_duration(s: float) -> str:
    if s < 120:
        return f"{s:.1f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"

"""Plans: a spec expanded into jobs, one flat row of plain values each, with a stable id.

The id is 16 hex digits of the SHA-256 of the canonical JSON of everything that determines a
job's numbers: its run parameters, every resolved vehicle parameter, the road's content hash,
`MODEL_VERSION` and, only when forces along the road are stored, their bin length. The same
job has the same id in any sweep on any machine, so a results directory can be resumed safely,
and a job in several groups (spec files) runs once. Every distinct time step is checked by
`model.stepguard` before anything runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from truckride_sweep import MODEL_VERSION
from truckride_sweep.core.errors import InputError
from truckride_sweep.measures.filters import check_time_step
from truckride_sweep.measures.metrics import TRUCK_WEIGHTINGS
from truckride_sweep.measures.spatial import MIN_BINS
from truckride_sweep.model.excitations import (
    EXCITATIONS,
    axle_names,
    canonical_name,
    is_excitation,
    resolve_wheel_excitations,
)
from truckride_sweep.model.simulate import RUN_DEFAULTS, RUN_PARAMETERS, validate_run
from truckride_sweep.model.stepguard import check_step
from truckride_sweep.model.vehicle import Vehicle, load_vehicle
from truckride_sweep.roads.shipped import load_road, shipped_road_names
from truckride_sweep.sweep.designs import ROAD_FACTOR, design_matrix, realization_index
from truckride_sweep.sweep.replicates import (
    realize_road,
    replicate_draws,
    road_reference,
    road_seed,
)
from truckride_sweep.sweep.spec import SweepSpec

#: Column order of the job parameters in plan and results tables: the run parameters of
#: `simulate` (`model.simulate.RUN_PARAMETERS`), from which `execute.run_job` calls it.
PARAM_COLUMNS: tuple[str, ...] = RUN_PARAMETERS

#: Columns of every job row after the parameters: the replicate index (-1 outside replicates),
#: the seed of the road realization (-1: the road as given) and the synthetic road reference
#: (JSON, empty for the road as given). The job id does not hash them: the road's content hash
#: already tells realizations apart, and the phases drawn are parameters.
RANDOM_COLUMNS: tuple[str, ...] = ("replicate", "road_seed", "road_ref")

#: Rough cost model of one job, used only for the run-time estimate of `sweep plan` and the
#: automatic batch size: kernel seconds per RK4 step and tire set (the contact search and the
#: force elements scale with the axles), per step for the measures, and per job (simulate's
#: set-up and the sweep's bookkeeping). The general kernel's figures of
#: benchmarks/bench_kernel.py on the 2-core development machine (README, "Benchmarks"; the
#: specialised kernel is faster): thesis truck (2 tire sets) 0.49-0.54 and 0.21-0.24 us per
#: step on the foot-print and point tires, the streamed measures 0.02 us more, five-axle
#: tractor-semitrailer 1.38-1.48 us foot-print; a sweep job's Python and its share of its
#: part's writing about 0.5 ms. An estimate twice too long, as the figures of an older kernel
#: were, halves the automatic batches (`execute.default_batch_size`) and doubles the parts
#: written, read back and scanned: 3 % of a 600-job sweep of 13 ms jobs, measured.
S_PER_STEP_PER_SET = {"footprint": 0.27e-6, "point": 0.11e-6}
S_PER_SAMPLE_MEASURES = 0.02e-6
S_PER_JOB = 0.5e-3


@dataclass
class Plan:
    """The expanded, validated jobs of a sweep.

    Attributes
    ----------
    spec : SweepSpec
        The spec the plan came from.
    jobs : pandas.DataFrame
        One row per job, in expansion order: ``job_id``, ``groups`` (list of the names of
        the spec groups the job belongs to), the parameters of `PARAM_COLUMNS`, ``road_sha256``,
        ``vehicle_preset``, ``vehicle.<field>`` for every vehicle parameter, ``spatial_bin_m``
        when the sweep stores forces along the road, and ``simulated_s`` (run-in plus resolved
        window).
    roads : dict
        `RoadProfile` of every road file used, keyed by its content hash (``road_sha256``).
        Road realizations are not in it: workers regenerate them from ``road_ref``.
    groups : dict
        Per group name: description, the axes it sweeps, its replicates and design.
    design : pandas.DataFrame or None
        For specs with a ``[design]``: one row per design point, ``group``, ``design_index``
        (SALib's row order), ``job_id`` and the sampled value of every factor (the raw value
        for ``road_realization``). Several points may share a job (identical parameters).
    warnings : list of str
        Step warnings of `model.stepguard.check_step` (a dt too coarse for 1 % accuracy), each
        once; ``sweep plan`` and ``sweep run`` print them and the results metadata keeps them.
    """

    spec: SweepSpec
    jobs: pd.DataFrame
    roads: dict[str, Any]
    groups: dict[str, dict[str, Any]] = field(default_factory=dict)
    design: pd.DataFrame | None = None
    warnings: list[str] = field(default_factory=list)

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


def in_group(table: pd.DataFrame, group: str) -> pd.Series:
    """Boolean mask of the rows of a plan or results table that belong to `group` (the
    ``groups`` column holds the list of a job's groups)."""
    return table["groups"].map(lambda gs: group in list(gs))


def crossed_factors(axes: list[str], zips: list[list[str]]) -> list[tuple[str, ...]]:
    """A group's axes as crossed factors: the axes of a zip group form one factor."""
    out: list[tuple[str, ...]] = []
    for a in axes:
        z = next((tuple(n for n in zz if n in axes) for zz in zips if a in zz), (a,))
        if z not in out:
            out.append(z)
    return out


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
        **{k: RUN_DEFAULTS[k] for k in EXCITATIONS},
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
                rjob["_vehicle"] = (spec.vehicle_preset, tuple(sorted(overrides.items())),
                                    spec.simulation["plane"])
                jobs.append(rjob)
        else:
            job["_vehicle"] = (spec.vehicle_preset, tuple(sorted(overrides.items())),
                               spec.simulation["plane"])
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
        job["_vehicle"] = (spec.vehicle_preset, tuple(sorted(ov.items())),
                           spec.simulation["plane"])
        job["_design"] = (i, dict(zip(factors, row.tolist(), strict=True)))
        out.append(job)
    return out


def make_plan(spec: SweepSpec, *, check_runs: bool = True) -> Plan:
    """Expand a spec into validated, deduplicated jobs with stable ids.

    Every road is loaded once, every vehicle is built once, and every distinct
    (vehicle, road, speed, time step, window) is checked with `simulate.validate_run`, so that
    a road too short for a speed is an error here rather than a failed job later. Every
    distinct (vehicle, tire model, time step, road spacing) is checked at its highest speed by
    `stepguard.check_step`: an unstable step or a PSD band above the Nyquist frequency is an
    error, an inaccurate one a warning (`Plan.warnings`); then a step too coarse for the
    weighting filters of the measures (`filters.check_time_step`, dt_s above 1/220 s) is an
    error.

    Raises
    ------
    InputError
        Naming the spec, the key and the offending values.
    """
    raw = expand(spec)
    if not raw:
        raise InputError(f"{spec.source}: the sweep has no jobs; give every axis a value.")
    builder = _RowBuilder(spec, check_runs)
    rows: dict[str, dict[str, Any]] = {}
    design_rows: list[dict[str, Any]] = []
    for job in raw:
        group = job.pop("_group")
        design_point = job.pop("_design", None)
        row = builder.row(job)
        jid = row["job_id"]
        if jid not in rows:
            row["simulated_s"] = builder.simulated_s(row)
            rows[jid] = row
        if group not in rows[jid]["groups"]:
            rows[jid]["groups"].append(group)
        if design_point is not None:
            design_rows.append({"group": group, "design_index": design_point[0], "job_id": jid,
                                **design_point[1]})
    df = pd.DataFrame(list(rows.values()))
    df["duration_s"] = df["duration_s"].astype("float64")
    df["replicate"] = df["replicate"].astype("int64")
    df["road_seed"] = df["road_seed"].astype("int64")
    design = pd.DataFrame(design_rows) if design_rows else None
    return Plan(spec=spec, jobs=df, roads=builder.roads, groups=_group_info(spec), design=design,
                warnings=builder.check_steps())


class _RowBuilder:
    """Turns raw jobs into plan rows, building each vehicle and road (realization) once."""

    def __init__(self, spec: SweepSpec, check_runs: bool):
        self.spec = spec
        self.check_runs = check_runs
        self.vehicles: dict[tuple, Vehicle] = {}
        self.by_ref: dict[tuple, tuple[str, Any, str, str | None]] = {}
        self.roads: dict[str, Any] = {}
        self.spans: dict[tuple, float] = {}
        self.shipped_by_sha: dict[str, str] | None = None
        #: (vehicle key, tire model, dt_s, road spacing) -> (highest speed, a job of it)
        self.steps: dict[tuple, tuple[float, dict[str, Any]]] = {}

    def vehicle(self, vkey: tuple) -> Vehicle:
        if vkey not in self.vehicles:
            preset, overrides, plane = vkey
            try:
                v = load_vehicle(preset, **dict(overrides))
                self.vehicles[vkey] = v if plane is None else v.with_plane(plane)
            except InputError as exc:
                keys = ", ".join(f"vehicle.{k}={v:g}" for k, v in overrides) or preset
                raise InputError(f"{self.spec.source}: vehicle ({keys}): {exc}") from None
        return self.vehicles[vkey]

    def road(self, name: str, road_dir: Path, seed: int | None
             ) -> tuple[str, Any, str, str | None]:
        """(content hash, profile, synthetic road reference or "", shipped name or None) of a
        job's road. A file with the content of a shipped road counts as that road."""
        ref = (name, str(road_dir), seed)
        if ref not in self.by_ref:
            shipped = name if name in shipped_road_names() else None
            if seed is None:
                profile = _load_road(name, road_dir, self.spec.source)
                road_ref = ""
                sha = road_sha256(profile)
                self.roads.setdefault(sha, profile)
                if shipped is None:
                    shipped = self.shipped_name_of(sha)
            else:
                try:
                    road_ref = road_reference(name, seed)
                except InputError as exc:
                    raise InputError(f"{self.spec.source}: {exc}") from None
                profile = realize_road(road_ref)
            self.by_ref[ref] = (road_sha256(profile), profile, road_ref, shipped)
        return self.by_ref[ref]

    def shipped_name_of(self, sha: str) -> str | None:
        """The shipped road with content hash `sha`, if any (the shipped roads are hashed on
        the first road file met)."""
        if self.shipped_by_sha is None:
            self.shipped_by_sha = {}
            for n in shipped_road_names():
                try:
                    self.shipped_by_sha.setdefault(road_sha256(load_road(n)), n)
                except InputError:
                    continue
        return self.shipped_by_sha.get(sha)

    def row(self, job: dict[str, Any]) -> dict[str, Any]:
        vkey = job["_vehicle"]
        bin_m = self.spec.spatial_bin_m()
        vehicle = self.vehicle(vkey)
        seed = job["_road_seed"]
        sha, profile, road_ref, shipped = self.road(job["road"], job["_road_dir"], seed)
        row: dict[str, Any] = {k: job[k] for k in PARAM_COLUMNS}
        try:
            row.update(job_excitations(job, vehicle))
        except InputError as exc:
            raise InputError(f"{self.spec.source}: {exc}") from None
        if shipped is not None:
            row["road"] = shipped
        row["replicate"] = int(job["_replicate"])
        row["road_seed"] = -1 if seed is None else int(seed)
        row["road_ref"] = road_ref
        row["road_sha256"] = sha
        row["vehicle_preset"] = vkey[0]
        if vkey[2] is not None or vehicle.plane != "pitch":
            # Only a plan that names a plane, or a 3-D vehicle, has the column (so that
            # pitch-plane plans keep their tables); only "3d" enters the job id.
            row["plane"] = vehicle.plane
        for f, v in vehicle.parameter_columns().items():
            row[f"vehicle.{f}"] = float(v)
        if bin_m is not None:
            row["spatial_bin_m"] = bin_m
        row["_span"] = (vkey, profile)
        step = (vkey, row["tire_model"], float(row["dt_s"]), float(profile.spacing_m))
        if step not in self.steps or row["speed_kmh"] > self.steps[step][0]:
            self.steps[step] = (float(row["speed_kmh"]), row)
        return {"job_id": job_id(row, named_road=shipped is not None), "groups": [], **row}

    def check_steps(self) -> list[str]:
        """`stepguard.check_step` for every distinct step case, at its highest speed; the
        warnings, each once."""
        if not self.check_runs:
            return []
        psd = self.spec.psd_settings()
        out: list[str] = []
        for (vkey, tire, dt, spacing), (speed, row) in self.steps.items():
            try:
                check = check_step(self.vehicles[vkey], dt_s=dt, tire_model=tire,
                                   speed_kmh=speed, road_spacing_m=spacing,
                                   psd_max_frequency_hz=None if psd is None else psd[1])
                check_time_step(TRUCK_WEIGHTINGS, dt)
            except InputError as exc:
                vehicle = "".join(f", vehicle.{k}={v:g}" for k, v in vkey[1])
                raise InputError(f"{self.spec.source}: job dt_s={dt:g}, tire_model={tire!r}, "
                                 f"speed_kmh={speed:g}, road={row['road']!r}{vehicle}: "
                                 f"{exc}") from None
            out.extend(w for w in check.warnings if w not in out)
        return out

    def simulated_s(self, row: dict[str, Any]) -> float:
        """Run-in plus resolved window of a row (checked against its road once per case)."""
        vkey, profile = row.pop("_span")
        key = (vkey, row["road_sha256"], row["speed_kmh"], row["dt_s"], row["duration_s"],
               row["run_in_s"])
        if key not in self.spans:
            self.spans[key] = _validate_run(self.vehicles[vkey], profile, row, self.spec.source,
                                            self.check_runs)
            if self.check_runs and "spatial_bin_m" in row:
                _check_spatial(self.vehicles[vkey], row, self.spans[key], self.spec.source)
        return self.spans[key]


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
            "fleet": None if spec.fleet_weights is None else {
                "weights": {k: [list(p) for p in v] for k, v in spec.fleet_weights.items()}},
        }
    return out


def _load_road(name: str, base_dir: Path, source: str):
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
    try:
        span = validate_run(vehicle, profile, speed_kmh=row["speed_kmh"], dt_s=row["dt_s"],
                            duration_s=row["duration_s"], run_in_s=row["run_in_s"])
    except InputError as exc:
        raise InputError(
            f"{source}: job speed_kmh={row['speed_kmh']:g}, road={row['road']!r}: {exc}"
        ) from None
    return float(row["run_in_s"] + span.duration_s)


def _check_spatial(vehicle: Vehicle, row: dict[str, Any], simulated_s: float,
                   source: str) -> None:
    """Forces along the road need bins of several steps of travel, and a window that puts at
    least `MIN_BINS` whole bins under every axle (the road under the rear axle from the start
    of the window to the front axle's at its end)."""
    b = float(row["spatial_bin_m"])
    v = float(row["speed_kmh"]) / 3.6
    dt = float(row["dt_s"])
    job = f"{source}: job speed_kmh={row['speed_kmh']:g}, road={row['road']!r}"
    if b < 2.0 * v * dt:
        raise InputError(f"{job}: simulation.spatial_bin_m = {b:g} m is shorter than two time "
                         f"steps of travel ({2 * v * dt:.4g} m); use longer bins or a smaller "
                         "dt_s.")
    covered = v * (simulated_s - float(row["run_in_s"])) - vehicle.axle_span_m
    n_bins = int(math.floor(covered / b + 1e-9)) - 1
    if n_bins < MIN_BINS:
        raise InputError(
            f"{job}: the metric window puts {max(covered, 0.0):.1f} m of road under every axle, "
            f"{max(n_bins, 0)} whole bins of {b:g} m, and forces along the road need at least "
            f"{MIN_BINS}; use a longer road or duration_s, or shorter bins.")


# --------------------------------------------------------------------------- identity
def job_excitations(job: dict[str, Any], vehicle: Vehicle) -> dict[str, float | None]:
    """The excitation columns of a job for its vehicle.

    A 3-D vehicle has the per-wheel columns of all its wheels (``me_axle{k}_left_kgm`` ...,
    docs/model.md section 11.3) and None in the thesis ones. A two-axle vehicle keeps the
    thesis columns (`EXCITATIONS`, ``_f`` = axle 1, ``_r`` =
    axle 2; a per-axle name given instead, e.g. ``me_axle2_kgm``, is stored as its alias), so
    that the thesis study's job ids do not change. Any other vehicle has the per-axle columns
    of all its axles (``me_axle{k}_kgm`` ...; missing ones zero) and None in the thesis ones.

    Raises
    ------
    InputError
        A ``_f``/``_r`` name with a non-zero value on a vehicle that is not two-axle, or an
        axle the vehicle does not have.
    """
    given = {k: v for k, v in job.items() if is_excitation(k) and v is not None}
    n, two = vehicle.n_axles, vehicle.two_axle
    if vehicle.plane == "3d":
        # Every wheel's columns (`resolve_wheel_excitations`: an axle value halved for the
        # unbalance, a left value copied to the right one); the axle columns empty.
        out = dict.fromkeys(EXCITATIONS)
        given = {k: v for k, v in given.items() if not (k in EXCITATIONS and float(v) == 0.0)}
        out.update(resolve_wheel_excitations(given, n, two, vehicle.name))
        return out
    if two:
        out: dict[str, float | None] = {k: float(given.get(k, 0.0)) for k in EXCITATIONS}
        alias_of = {canonical_name(a, 2, True): a for a in EXCITATIONS}
        for k, v in given.items():
            if k not in EXCITATIONS:
                out[alias_of[canonical_name(k, 2, True, vehicle.name)]] = float(v)
        return out
    out = dict.fromkeys(EXCITATIONS)
    out.update(dict.fromkeys(axle_names(n), 0.0))
    for k, v in given.items():
        if k in EXCITATIONS and float(v) == 0.0:
            continue
        out[canonical_name(k, n, False, vehicle.name)] = float(v)
    return out


def simulate_kwargs(job: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of `simulate` of a plan row (its `PARAM_COLUMNS` but the road,
    and its per-axle excitation columns; None excitations left out)."""
    out = {k: job[k] for k in PARAM_COLUMNS if k != "road"}
    for k, v in job.items():
        if is_excitation(k):
            if v is None or (isinstance(v, float) and math.isnan(v)):
                out.pop(k, None)
            else:
                out[k] = v
    return out


def road_sha256(profile) -> str:
    """Short content hash of a road profile (grid spacing, start and the elevations of every
    track): `RoadProfile.content_sha256`."""
    return profile.content_sha256()


def job_id(row: dict[str, Any], *, named_road: bool = True) -> str:
    """Stable id of a job: 16 hex digits of the SHA-256 of its canonical JSON.

    The hash covers `MODEL_VERSION`, every parameter of `PARAM_COLUMNS` (``taper_m``, the
    road's preparation, among them), the road's content hash and every ``vehicle.<field>``
    value; it ignores the preset's label, the group and anything about how results are stored.
    A shipped road (`named_road`) is also hashed by its name, as it always was; a road file
    only by its content (``road`` is null), so that the same file reached by two paths is one
    job. A row with ``spatial_bin_m`` (forces along the road stored) hashes it too, and a 3-D
    row its plane; a row without either has the id it always had.
    """
    payload = {"model_version": MODEL_VERSION}
    for k in PARAM_COLUMNS:
        payload[k] = _plain(row[k])
    if not named_road:
        payload["road"] = None
    payload["road_sha256"] = row["road_sha256"]
    for k, v in row.items():
        if k.startswith("vehicle."):
            payload[k] = float(v)
        elif k not in EXCITATIONS and is_excitation(k) and v is not None and not (
                isinstance(v, float) and math.isnan(v)):
            payload[k] = float(v)
    if row.get("spatial_bin_m") is not None:
        payload["spatial_bin_m"] = float(row["spatial_bin_m"])
    if row.get("plane") == "3d":
        payload["plane"] = "3d"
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
@lru_cache(maxsize=64)
def _tire_sets(preset: str) -> float:
    """Tire sets the kernel evaluates per step for a vehicle preset or file (one per axle in
    the pitch plane); 2 if it cannot be read here (the estimate is only rough)."""
    try:
        return float(load_vehicle(preset).n_axles)
    except (InputError, OSError):  # an estimate must not fail the plan
        return 2.0


def estimate_runtime_s(jobs: pd.DataFrame, n_workers: int = 1) -> float:
    """Rough wall-clock seconds to run `jobs` on `n_workers` (see `S_PER_STEP_PER_SET`)."""
    if len(jobs) == 0:
        return 0.0
    steps = jobs["simulated_s"].fillna(0.0) / jobs["dt_s"]
    per_set = (jobs["tire_model"].map(S_PER_STEP_PER_SET)
               .fillna(S_PER_STEP_PER_SET["footprint"]))
    if "vehicle_preset" in jobs:
        sets = jobs["vehicle_preset"].map(_tire_sets).fillna(2.0)
        if "plane" in jobs:
            # 3-D: a tire set per side.
            sets = sets * np.where(jobs["plane"] == "3d", 2.0, 1.0)
    else:
        sets = 2.0
    seconds = steps * (per_set * sets + S_PER_SAMPLE_MEASURES) + S_PER_JOB
    return float(seconds.sum()) / max(1, n_workers)


def format_plan(plan: Plan, n_workers: int = 1) -> str:
    """Human summary of a plan: job count, axes with their values, run-time estimate."""
    lines = [f"sweep {plan.spec.name!r}: {plan.n_jobs} jobs"]
    if plan.spec.description:
        lines.append(f"  {plan.spec.description}")
    for gname, g in plan.groups.items():
        n = int(in_group(plan.jobs, gname).sum())
        if len(plan.groups) > 1:
            lines.append(f"group {gname}: {n} jobs, axes: {', '.join(g['axes']) or '(none)'}")
    lines.append("axes:")
    for axis in plan.axes() or []:
        values = pd.unique(plan.jobs[axis])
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
    if "spatial_bin_m" in plan.jobs.columns:
        fleets = [g for g, info in plan.groups.items() if info.get("fleet")]
        lines.append(f"forces along the road: bins of {plan.jobs['spatial_bin_m'].iloc[0]:g} m "
                     "(spatial.parquet)" + (f"; fleet weights in {', '.join(fleets)}"
                                            if fleets else ""))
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

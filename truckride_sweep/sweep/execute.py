"""Running a sweep: batches of jobs over joblib (loky, threading or dask), each finished
batch committed at once under ``DIR/parts/`` (`sweep.parts`), resume by skipping the jobs whose
verified results are on disk, and consolidation into ``metrics.parquet``, ``psd.parquet`` and
``spatial.parquet`` in plan order (so the result does not depend on the backend or the number
of workers). A run holds the folder's lock (`core.lock`) throughout and stops cleanly on SIGINT
or SIGTERM.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from truckride_sweep.core.atomic import atomic_write
from truckride_sweep.core.checks import check_choice, check_int
from truckride_sweep.core.errors import (
    InputError,
    SimulationError,
    TruckrideError,
    interruption,
)
from truckride_sweep.core.lock import LOCK_FILES, FolderLock
from truckride_sweep.core.outdir import check_output_dir, os_error_cause, remove_created
from truckride_sweep.measures.metrics import MEASURES, describe_measure, measure_names
from truckride_sweep.measures.spatial import (
    WHEEL_PATHS,
    job_spatial,
    spatial_measure_names,
    spatial_measures_doc,
)
from truckride_sweep.model.simulate import simulate_many
from truckride_sweep.model.specialise import is_compiled, structure_for
from truckride_sweep.model.vehicle import load_vehicle
from truckride_sweep.sweep.interrupts import (
    RunInterrupted,
    check_stop,
    current_signal,
    deferred,
    ignore_sigint_in_worker,
    signal_name,
    stop_on_signals,
    stop_requested,
)
from truckride_sweep.sweep.parts import (
    DamagedPart,
    PartsScan,
    commit_batch,
    handle_damage,
    read_part,
    rows_table,
    scan_parts,
)
from truckride_sweep.sweep.plan import Plan, road_sha256, simulate_kwargs
from truckride_sweep.sweep.replicates import realize_road
from truckride_sweep.sweep.results import (
    DESIGN_FILE,
    METRICS_FILE,
    PARTS_DIR,
    PLAN_FILE,
    PSD_FILE,
    SPATIAL_FILE,
    base_metadata,
    with_metadata,
    write_table,
)
from truckride_sweep.sweep.warmup import warm_specialised

BACKENDS = ("loky", "threading", "dask")
PSD_SCHEMA = pa.schema(
    [("job_id", pa.string()), ("channel", pa.string()), ("frequency_hz", pa.float64()),
     ("psd", pa.float64())]
)
#: Per-axle (pitch plane) and per-wheel (3-D) ratio columns of the spatial measures.
_AXLE_RATIO = re.compile(r"aggregate_p95_ratio_axle\d+(_left|_right)?")
#: Forces along the road (docs/spatial.md); ``wheel`` (the wheel path) is null in the pitch
#: plane.
SPATIAL_SCHEMA = pa.schema(
    [("job_id", pa.string()), ("axle", pa.string()), ("wheel", pa.string()),
     ("x_m", pa.float64()), ("force_n", pa.float64())]
)
#: Rounds of verify-run-verify before giving up on parts that keep failing verification.
MAX_ROUNDS = 4


@dataclass(frozen=True)
class RunSummary:
    """What `run_sweep` did.

    ``n_kept_aside`` counts the finished jobs found in ``parts/`` that the plan does not ask
    for (from an earlier plan): kept there, not reported. ``notices`` are the lines shown
    while running (quarantined parts, a lock taken over, stale files removed); ``warnings``
    the plan's step warnings.
    """

    out_dir: Path
    n_jobs: int
    n_skipped: int
    n_run: int
    n_failed: int
    wall_s: float
    metrics_path: Path
    psd_path: Path | None
    n_kept_aside: int = 0
    notices: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()


class WriteFailed(TruckrideError):
    """Results could not be written mid-run (a disk that fills): the parts committed so far
    are intact and the same command finishes the run. ``n_done`` of ``n_jobs`` are done."""

    def __init__(self, message: str, n_done: int, n_jobs: int):
        super().__init__(message)
        self.n_done = n_done
        self.n_jobs = n_jobs


# --------------------------------------------------------------------------- one job
def run_job(
    job: dict[str, Any], roads: dict[str, Any], *, psd: bool = False,
    psd_resolution_hz: float = 0.25, psd_max_frequency_hz: float | None = 50.0,
) -> tuple[dict[str, Any], pd.DataFrame | None]:
    """Simulate one job and return its results row (and its PSDs if asked); `job_tables`
    also returns its forces along the road."""
    row, psd_df, _ = job_tables(job, roads, psd=psd, psd_resolution_hz=psd_resolution_hz,
                                psd_max_frequency_hz=psd_max_frequency_hz)
    return row, psd_df


def job_tables(
    job: dict[str, Any], roads: dict[str, Any], *, psd: bool = False,
    psd_resolution_hz: float = 0.25, psd_max_frequency_hz: float | None = 50.0,
) -> tuple[dict[str, Any], pd.DataFrame | None, pd.DataFrame | None]:
    """Simulate one job: its results row, its PSDs if asked, and its forces along the road
    when the job has a ``spatial_bin_m`` (`batch_tables` of the one job)."""
    return batch_tables([job], roads, psd=psd, psd_resolution_hz=psd_resolution_hz,
                        psd_max_frequency_hz=psd_max_frequency_hz)[0][:3]


def batch_tables(
    jobs: list[dict[str, Any]], roads: dict[str, Any], *, psd: bool = False,
    psd_resolution_hz: float = 0.25, psd_max_frequency_hz: float | None = 50.0,
) -> list[tuple[dict[str, Any], pd.DataFrame | None, pd.DataFrame | None, float]]:
    """Simulate jobs together (`simulate_many`): for each, its results row, its PSDs if
    asked, its forces along the road when the job has a ``spatial_bin_m``
    (`measures.spatial.job_spatial`, whose measures join the row), and the seconds of its
    kernel call (0 for a failed job; a timing for the run's metadata, not a result).

    A row holds ``job_id``, ``status`` (``"ok"`` or ``"failed"``), ``error`` (empty, or the
    reason of the failure) and, for a successful job, every measure of
    `SimulationResult.measures` (and its PSDs, the driver's included when the job has a
    driver offset); `simulate` takes `plan.simulate_kwargs`. Without PSDs no channel is
    recorded (``record=False``): the measures are streamed, and memory does not grow with the
    job's duration. A job that fails (an `InputError`, a `SimulationError` or any unexpected
    exception, reported with its type) is returned as failed instead of raising, so that the
    sweep goes on; an interrupt (also as the `SystemError` numba makes of it,
    `core.errors.interruption`) is raised, never recorded. Forces along the road need the
    recorded tire forces: such a job records its channels.
    """
    runs: list[dict[str, Any] | Exception] = []
    for job in jobs:
        try:
            runs.append({
                "vehicle": job_vehicle(job), "road": job_road(job, roads),
                "record": psd or job.get("spatial_bin_m") is not None,
                "kernel_variant": job.get("kernel_variant", "general"),
                **simulate_kwargs(job)})
        except Exception as exc:  # noqa: BLE001 - a sweep must survive any single job
            runs.append(exc)
    results = iter(simulate_many([r for r in runs if not isinstance(r, Exception)]))
    out = []
    for job, run in zip(jobs, runs, strict=True):
        result = run if isinstance(run, Exception) else next(results)
        if not isinstance(result, Exception):
            try:
                out.append((*_job_outputs(job, result, psd, psd_resolution_hz,
                                          psd_max_frequency_hz), result.kernel_s))
                continue
            except Exception as exc:  # noqa: BLE001 - a sweep must survive any single job
                result = exc
        out.append((_failed_row(job, result), None, None, 0.0))
    return out


def _failed_row(job: dict[str, Any], exc: Exception) -> dict[str, Any]:
    """The row of a failed job: an `InputError` or `SimulationError` by its message, anything
    else with its type; an interrupt (a Ctrl-C numba wrapped in a compiled call) is raised,
    not recorded."""
    if (stop := interruption(exc)) is not None:
        raise stop from None
    error = str(exc) if isinstance(exc, (InputError, SimulationError)) else \
        f"{type(exc).__name__}: {exc}"
    return {"job_id": job["job_id"], "status": "failed", "error": error}


def _job_outputs(job: dict[str, Any], result, psd: bool, psd_resolution_hz: float,
                 psd_max_frequency_hz: float | None):
    """A successful simulation's row, PSD table and spatial table (`batch_tables`)."""
    measures = result.measures()
    psd_df = spatial_df = None
    if psd:
        psd_df = result.psd(resolution_hz=psd_resolution_hz,
                            max_frequency_hz=psd_max_frequency_hz)
        psd_df = psd_df.loc[:, ["channel", "frequency_hz", "psd"]].copy()
        psd_df.insert(0, "job_id", job["job_id"])
    if (bin_m := job.get("spatial_bin_m")) is not None:
        positions, forces, static, axles, wheels = result.wheel_tracks()
        table, spatial_measures = job_spatial(positions, forces, static, float(bin_m),
                                              axles=axles, wheels=wheels)
        measures.update(spatial_measures)
        spatial_df = pd.DataFrame({"job_id": job["job_id"], **table})
    return {"job_id": job["job_id"], "status": "ok", "error": "", **measures}, psd_df, \
        spatial_df


def job_road(job: dict[str, Any], roads: dict[str, Any]):
    """The `RoadProfile` of a job: from `roads` by content hash, else regenerated from the
    job's synthetic road reference ``road_ref`` (cached per process).

    Raises
    ------
    SimulationError
        If a regenerated realization does not have the content hash the plan recorded (a
        different numpy changed the random numbers): the job would not be the job planned.
    """
    sha = job["road_sha256"]
    if sha in roads:
        return roads[sha]
    ref = job.get("road_ref") or ""
    if not ref:
        return roads[sha]  # a KeyError: the caller did not pass the job's road
    profile = realize_road(ref)
    if road_sha256(profile) != sha:
        raise SimulationError(
            f"road realization {ref} regenerates with content hash {road_sha256(profile)}, "
            f"not the planned {sha}; re-plan the sweep with this installation."
        )
    return profile


def job_vehicle(job: dict[str, Any]):
    """The `Vehicle` of a job, from its preset and its resolved ``vehicle.<field>`` values
    (built once per distinct vehicle in a process: a sweep has few)."""
    # A sweep of several vehicles has the union of their columns: a field another vehicle has
    # is empty (None or NaN) in this job's row.
    fields = tuple((k[8:], float(v)) for k, v in job.items() if k.startswith("vehicle.")
                   and v is not None and not (isinstance(v, float) and math.isnan(v)))
    plane = job.get("plane")
    return _vehicle(job["vehicle_preset"], fields, plane if isinstance(plane, str) else None)


#: Kernel choices of a run (`run_sweep`'s ``kernel``): the general kernel for every job, the
#: kernel specialised to each vehicle structure (`model.specialise`), or ``"auto"``.
KERNEL_CHOICES = ("auto", "general", "specialised")
#: ``"auto"`` specialises a structure whose jobs of this run take at least this many RK4 steps
#: (about 6,000 jobs of 33 simulated seconds at 1 kHz): there the 12-25 % saved per step
#: (foot-print tires) outweighs the compilation (4-46 s, once per machine). A structure
#: compiled here before (`specialise.is_compiled`) is specialised at any size: loading it
#: costs nothing.
SPECIALISE_MIN_STEPS = 2e8


def job_steps(job: dict[str, Any]) -> float:
    """RK4 steps of a planned job: its simulated seconds (run-in included) over its time step
    (0 for a job that does not say how long it runs)."""
    return float(job.get("simulated_s") or 0.0) / float(job["dt_s"])


def assign_kernels(jobs: list[dict[str, Any]], roads: dict[str, Any], choice: str, *,
                   min_steps: float = SPECIALISE_MIN_STEPS) -> tuple[list[dict[str, Any]], list]:
    """The jobs, those to run on a specialised kernel marked ``kernel_variant``, and the
    ``(structure, vehicle, road, simulate keywords)`` of a short run of each structure still
    to compile (`warmup.warm_specialised`).

    Both kernels give the same results bit for bit (tests/test_specialise.py), so the choice
    changes the speed only, never a job's id or its numbers. A job whose vehicle cannot be
    built stays on the general kernel (it fails there, with its reason).
    """
    if choice == "general" or not jobs:
        return jobs, []
    by_structure: dict[tuple, list[int]] = {}
    for i, job in enumerate(jobs):
        try:
            structure = structure_for(job_vehicle(job), job["tire_model"])
        except (InputError, ValueError, KeyError):
            continue
        by_structure.setdefault(structure, []).append(i)
    out = list(jobs)
    to_compile = []
    for structure, members in by_structure.items():
        compiled = is_compiled(structure)
        steps = sum(job_steps(jobs[i]) for i in members)
        if choice == "specialised" or compiled or steps >= min_steps:
            for i in members:
                out[i] = {**jobs[i], "kernel_variant": "specialised"}
            if not compiled:
                first = jobs[members[0]]
                try:
                    road = job_road(first, roads)
                except InputError:
                    continue
                # the first job's own settings, shortened: its stream layout (a driver channel)
                # is part of the compiled kernel
                kwargs = {**simulate_kwargs(first), "duration_s": 0.2, "run_in_s": 0.1}
                to_compile.append((structure, job_vehicle(first), road, kwargs))
    return out, to_compile


@lru_cache(maxsize=256)
def _vehicle(preset: str, fields: tuple[tuple[str, float], ...], plane: str | None = None):
    v = load_vehicle(preset, **dict(fields))
    return v if plane is None else v.with_plane(plane)


#: Most RK4 steps of the jobs a worker simulates together (`batch_tables`): 0.1 s of the
#: thesis truck's kernel (0.9 s of a five-axle 3-D one), so that a stop signal waits little,
#: and recorded channels (PSD or spatial jobs) are held for a few jobs at once only.
PHASE_STEPS = 250_000


def phase_chunks(jobs: list[dict[str, Any]], max_steps: float = PHASE_STEPS):
    """The jobs of a batch in consecutive groups of at most `max_steps` RK4 steps (a longer
    job alone), in their order."""
    chunk: list[dict[str, Any]] = []
    steps = 0.0
    for job in jobs:
        try:
            n = job_steps(job)
        except (KeyError, TypeError, ValueError, ZeroDivisionError):
            n = max_steps  # a job without a known length goes alone (it fails in its run)
        if chunk and steps + n > max_steps:
            yield chunk
            chunk, steps = [], 0.0
        chunk.append(job)
        steps += n
    if chunk:
        yield chunk


def run_batch(
    jobs: list[dict[str, Any]], roads: dict[str, Any], psd: tuple[float, float | None] | None,
    main_pid: int | None = None,
) -> tuple[list[dict[str, Any]], pa.Table | None, pa.Table | None, float, float]:
    """Run a batch of jobs; return their rows, their PSDs as one table, their forces along the
    road as one table (None when not stored), the seconds taken and the seconds of those in
    the jobs' kernel calls.

    `psd` is None (no PSDs) or (resolution_hz, max_frequency_hz). `main_pid` is the pid of the
    run's main process: a worker process ignores SIGINT (the main process stops the run). A
    stop signal abandons the batch between two groups of its jobs (`phase_chunks`,
    `interrupts.check_stop`).
    """
    if main_pid is not None:
        ignore_sigint_in_worker(main_pid)
    t0 = time.perf_counter()
    rows, psds, spatials = [], [], []
    kernel_s = 0.0
    for chunk in phase_chunks(jobs):
        check_stop()
        with deferred():
            if psd is None:
                outs = batch_tables(chunk, roads)
            else:
                outs = batch_tables(chunk, roads, psd=True, psd_resolution_hz=psd[0],
                                    psd_max_frequency_hz=psd[1])
        for row, p, s, k in outs:
            rows.append(row)
            kernel_s += k
            if p is not None:
                psds.append(pa.Table.from_pandas(p, schema=PSD_SCHEMA, preserve_index=False))
            if s is not None:
                spatials.append(pa.Table.from_pandas(s, schema=SPATIAL_SCHEMA,
                                                     preserve_index=False))
    table = pa.concat_tables(psds) if psds else None
    spatial = None
    if any(j.get("spatial_bin_m") is not None for j in jobs):
        # a batch of failed jobs still has its (empty) spatial part: parts are alike
        spatial = pa.concat_tables(spatials) if spatials else SPATIAL_SCHEMA.empty_table()
    return rows, table, spatial, time.perf_counter() - t0, kernel_s


# --------------------------------------------------------------------------- the sweep
#: Aim of the automatic batch size: about this many seconds of work per task. A part costs
#: the run about 12 ms (written and hashed, scanned and read back, its rows collected;
#: measured on bench_sweep's jobs), so 0.6 % of a task; a kill loses at most this much work
#: per worker, and a stop signal waits only for the group of jobs running (`phase_chunks`).
TASK_TARGET_S = 2.0


def default_batch_size(n_pending: int, n_workers: int, job_s: float | None = None) -> int:
    """Jobs per task: at least four tasks per worker (load balance), and about
    `TASK_TARGET_S` of work per task given the estimated seconds per job `job_s` (at most 32
    jobs when no estimate is given)."""
    per_worker = max(1, n_pending // (4 * max(1, n_workers)))
    cap = 32 if not job_s or job_s <= 0 else max(1, int(TASK_TARGET_S / job_s))
    return max(1, min(per_worker, cap))


#: The smallest task of a run's tail (`task_batches`), as a fraction of the full size: a
#: quarter of a second of work on `TASK_TARGET_S` tasks, of which a part's 12 ms is 5 %.
TAIL_MIN_FRACTION = 1 / 8


def task_batches(jobs: list[dict[str, Any]], size: int, n_workers: int, *,
                 shrink: bool = True) -> list[list[dict[str, Any]]]:
    """The jobs in consecutive tasks of `size` jobs, in their order; on several workers
    (`shrink`), the tasks of the run's tail shrinking.

    Tasks go to the workers as they come free, so on equal tasks the run ends when the worker
    that took the last one finishes it, the others idle meanwhile: on average half a task each
    (1 s of a worker's time on 2 s tasks, 4-5 % of a 1,200-job benchmark sweep on two
    workers). Guided self-scheduling shortens that wait: a task holds at most a 1 / (2
    n_workers) share of the jobs still to hand out, and at least `TAIL_MIN_FRACTION` of
    `size`, so the last tasks are short and the workers finish within one of them.
    """
    if not shrink or n_workers <= 1:
        return [jobs[i:i + size] for i in range(0, len(jobs), size)]
    least = max(1, int(size * TAIL_MIN_FRACTION))
    out, i = [], 0
    while i < len(jobs):
        share = -(-(len(jobs) - i) // (2 * n_workers))  # ceiling
        b = min(size, max(least, share))
        out.append(jobs[i:i + b])
        i += b
    return out


@dataclass
class _Progress:
    """Jobs of the plan done so far (for the messages of an interrupted or failed run)."""

    n_jobs: int
    n_done: int = 0


def run_sweep(
    plan: Plan,
    out_dir: str | Path,
    *,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    batch_size: int | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    wait: bool = False,
    notify: Callable[[str], None] | None = None,
    command: str = "",
    warm_up: Callable[[], object] | None = None,
    kernel: str = "auto",
) -> RunSummary:
    """Run every job of `plan` that has no verified result in `out_dir` yet, then consolidate.

    Parameters
    ----------
    plan : Plan
        From `plan.make_plan`.
    out_dir : path
        Results directory (created if needed; checked first, `core.outdir.check_output_dir`).
    n_jobs : int
        Workers (processes for loky, threads for threading, workers of the local cluster for
        dask); -1 for one per core.
    backend : {"loky", "threading", "dask"}
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://host:8786``); without it the dask backend
        starts a local cluster.
    batch_size : int, optional
        Jobs per task; default `default_batch_size`.
    progress : bool
        Show a progress bar on stderr.
    retry_failed : bool
        Run again the jobs recorded as failed (normally they count as done).
    wait : bool
        If another process holds the folder's lock, wait for it instead of failing.
    notify : callable, optional
        Called with each notice line as it happens (quarantined parts, waiting for the lock).
    command : str
        The command line, recorded with the lock for the message of a second process.
    warm_up : callable, optional
        Called once the folder's lock is held, before any job runs (`warmup.warm_kernel`): a
        run refused for a locked folder says so at once instead of compiling first.
    kernel : {"auto", "general", "specialised"}
        The kernel of the jobs (`assign_kernels`; default ``"auto"``: specialised where that
        pays). The results are the same bit for bit; the specialised kernels are compiled in
        this process first (`warmup.warm_specialised`).

    Raises
    ------
    InputError
        Bad options, an output folder that cannot hold results, a folder locked by another
        process (`core.lock.FolderLocked`).
    RunInterrupted
        SIGINT or SIGTERM: the batches in flight are abandoned, finished ones are kept.
    WriteFailed
        Writing failed mid-run (a full disk); the parts so far are kept.
    """
    check_choice(backend, "backend", BACKENDS)
    check_choice(kernel, "kernel", KERNEL_CHOICES)
    if scheduler is not None and backend != "dask":
        raise InputError("a scheduler address needs the dask backend.")
    if n_jobs == 0 or n_jobs < -1:
        raise InputError(f"n_jobs = {n_jobs} is not a number of workers; give a positive number "
                         "or -1.")
    if batch_size is not None:
        check_int(batch_size, "batch_size", 1)
    t_start = time.time()
    out = Path(out_dir)
    notices: list[str] = []

    def note(line: str) -> None:
        notices.append(line)
        if notify is not None:
            notify(line)

    with output_lock(out, wait=wait, notify=note,
                     command=command or f"sweep run {plan.spec.source}"):
        if warm_up is not None:
            warm_up()
        with stop_on_signals():
            return _run_locked(plan, out, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                               batch_size=batch_size, progress=progress,
                               retry_failed=retry_failed, note=note, notices=notices,
                               t_start=t_start, kernel=kernel)


@contextlib.contextmanager
def output_lock(out: Path, *, wait: bool = False, notify: Callable[[str], None] | None = None,
                command: str = ""):
    """Check that `out` can hold results, create it, and hold its lock for the block.

    If the block fails and this call created the folder, nothing is left behind in it but
    what the block wrote (a folder holding only the lock is removed).
    """
    created = check_output_dir(out)
    lock = FolderLock(out, wait=wait, command=command, notify=notify)
    try:
        lock.acquire()
    except BaseException:
        remove_created(created)
        raise
    try:
        yield lock
    except BaseException:
        lock.release()
        if created and {p.name for p in out.iterdir()} <= set(LOCK_FILES):
            for name in LOCK_FILES:
                with contextlib.suppress(OSError):
                    (out / name).unlink()
            remove_created(created)
        raise
    lock.release()


def _run_locked(plan: Plan, out: Path, *, n_jobs, backend, scheduler, batch_size, progress,
                retry_failed, note, notices, t_start, kernel="auto") -> RunSummary:
    parts = out / PARTS_DIR
    psd = plan.spec.psd_settings()
    psd_key = "" if psd is None else f"{psd[0]:g}/{psd[1]:g}"
    plan_ids = set(plan.jobs["job_id"])
    all_jobs = plan.job_dicts()
    plan_meta = _plan_metadata(plan)
    track = _Progress(n_jobs=len(all_jobs))
    run_s = kernel_s = 0.0
    n_run = 0
    n_skipped = 0
    n_workers_used = 0
    b_used = 0
    retry_before: int | None = None
    parallel_kwargs = None
    n_specialised = 0
    try:
        with contextlib.ExitStack() as stack:
            for round_ in range(MAX_ROUNDS):
                scan = scan_parts(parts)
                for line in scan.notices:
                    note(line)
                if round_ == 0 and retry_failed:
                    retry_before = scan.next_seq
                done = _done_rows(scan, plan_ids, psd_key, retry_before)
                pending = [j for j in all_jobs if j["job_id"] not in done.index]
                track.n_done = len(all_jobs) - len(pending)
                # the kernels first: a kernel that cannot be written or compiled stops the run
                # before anything is written in the results folder
                pending, to_compile = assign_kernels(pending, plan.roads, kernel)
                warm_specialised(to_compile, note)
                n_specialised += sum(1 for j in pending if "kernel_variant" in j)
                if pending and parallel_kwargs is None:
                    # connect to the backend before writing anything, so that a bad address
                    # leaves no half-made results directory
                    parallel_kwargs, n_workers_used = stack.enter_context(
                        _backend(backend, n_jobs, scheduler, plan.roads))
                if round_ == 0:
                    n_skipped = len(all_jobs) - len(pending)
                    parts.mkdir(parents=True, exist_ok=True)
                    _write_plan_outputs(plan, out, plan_meta, note, results_stale=bool(pending))
                if not pending:
                    timings = {
                        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z",
                                                 time.localtime(t_start)),
                        "wall_s": round(time.time() - t_start, 3),
                        "job_cpu_s_this_run": round(run_s, 3),
                        "job_kernel_s_this_run": round(kernel_s, 3),
                        "jobs_run": n_run,
                        "jobs_skipped": n_skipped,
                        "backend": backend,
                        "scheduler": scheduler,
                        "n_workers": n_workers_used,
                        "batch_size": b_used,
                        "retry_failed": retry_failed,
                        "kernel": kernel,
                        "jobs_on_specialised_kernels": n_specialised,
                    }
                    try:
                        metrics_path, psd_path, n_failed = consolidate(
                            plan, out, plan_meta, timings, psd_key, scan, done, note)
                    except DamagedPart as exc:
                        note(handle_damage(parts, exc))
                        continue
                    break
                job_s = plan.estimate_runtime_s(1) / max(1, plan.n_jobs)
                b_used = batch_size or default_batch_size(len(pending), n_workers_used, job_s)
                # a batch size the caller chose is kept to the last task
                batches = task_batches(pending, b_used, n_workers_used,
                                       shrink=batch_size is None)
                spent_s, in_kernels_s = _run_batches(
                    batches, plan.roads, psd, psd_key, parts, scan.next_seq, parallel_kwargs,
                    progress, len(pending), track)
                run_s += spent_s
                kernel_s += in_kernels_s
                n_run += len(pending)
            else:
                raise InputError(
                    f"the parts in {parts} failed verification {MAX_ROUNDS} times in a row; "
                    "the disk may be failing: check it, or choose another folder."
                )
    except RunInterrupted as exc:
        raise RunInterrupted(
            exc.signum,
            f"interrupted by {signal_name(exc.signum)}: {track.n_done} of {track.n_jobs} jobs "
            f"are done and kept in {parts}",
        ) from None
    except OSError as exc:
        where = exc.filename or out
        raise WriteFailed(
            f"cannot write {where}: {os_error_cause(exc)}; the {track.n_done} of {track.n_jobs} "
            f"jobs done so far are kept in {parts}",
            track.n_done, track.n_jobs,
        ) from None
    n_aside = _n_kept_aside(scan, plan_ids)
    if n_aside:
        note(f"note: {n_aside} finished job(s) of an earlier plan are kept in {parts} and not "
             "reported (a plan that asks for them again reuses them).")
    return RunSummary(
        out_dir=out, n_jobs=len(all_jobs), n_skipped=n_skipped, n_run=n_run,
        n_failed=n_failed, wall_s=time.time() - t_start, metrics_path=metrics_path,
        psd_path=psd_path, n_kept_aside=n_aside, notices=tuple(notices),
        warnings=tuple(plan.warnings),
    )


@contextlib.contextmanager
def _backend(backend: str, n_jobs: int, scheduler: str | None, roads: dict[str, Any]):
    """Yield the keyword arguments of `joblib.Parallel` and the number of workers."""
    import joblib

    if backend != "dask":
        n = joblib.effective_n_jobs(n_jobs) if n_jobs == -1 else n_jobs
        yield {"n_jobs": n, "backend": backend}, n
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError(
            "the dask backend needs dask.distributed; install it with "
            "pip install 'truckride-sweep[dask]'."
        ) from None
    with contextlib.ExitStack() as stack:
        if scheduler:
            try:
                client = stack.enter_context(Client(scheduler, timeout="20s"))
            except OSError as exc:
                raise InputError(
                    f"cannot reach the dask scheduler at {scheduler} ({exc}); check the address."
                ) from None
            n = max(1, sum(w.get("nthreads", 1)
                           for w in client.scheduler_info()["workers"].values()))
        else:
            n = joblib.effective_n_jobs(-1) if n_jobs == -1 else n_jobs
            cluster = stack.enter_context(
                LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                             dashboard_address=None, silence_logs=40)
            )
            stack.enter_context(Client(cluster))
        # `scatter` ships the roads to every worker once; tasks then refer to them by future.
        stack.enter_context(joblib.parallel_config(backend="dask", scatter=[roads]))
        yield {"n_jobs": -1}, n


def write_plan_files(plan: Plan, out: Path, plan_meta: dict[str, Any] | None = None) -> Path:
    """Write ``plan.parquet`` (and ``design.parquet`` for a design, removing a design of an
    earlier plan otherwise) into `out`."""
    meta = plan_meta if plan_meta is not None else _plan_metadata(plan)
    if plan.design is not None:
        write_table(plan.design, out / DESIGN_FILE, meta)
    else:
        (out / DESIGN_FILE).unlink(missing_ok=True)
    return write_table(plan.jobs, out / PLAN_FILE, meta)


def write_plan(plan: Plan, out_dir: str | Path, *, wait: bool = False,
               notify: Callable[[str], None] | None = None, command: str = "") -> Path:
    """`sweep plan`: check the folder, take its lock, write the plan files; return the path of
    ``plan.parquet``. A note says when the folder holds results of another plan."""
    out = Path(out_dir)
    with output_lock(out, wait=wait, notify=notify,
                     command=command or f"sweep plan {plan.spec.source}"):
        try:
            path = write_plan_files(plan, out)
        except OSError as exc:
            raise InputError(f"cannot write {exc.filename or out}: {os_error_cause(exc)}; "
                             "choose a folder on a writable disk.") from None
    if notify is not None and _results_of_other_plan(out, plan):
        notify(f"note: {out / METRICS_FILE} holds the results of another plan; "
               "`sweep run` will rebuild it for this one.")
    return path


def _results_of_other_plan(out: Path, plan: Plan) -> bool:
    path = out / METRICS_FILE
    if not path.is_file():
        return False
    try:
        ids = pq.read_table(path, columns=["job_id"]).column("job_id").to_pylist()
    except (OSError, pa.ArrowException, KeyError):
        return True
    return ids != list(plan.jobs["job_id"])


def _write_plan_outputs(plan: Plan, out: Path, plan_meta, note, *, results_stale: bool) -> None:
    """Write the plan files; with jobs to run, remove final tables that do not belong to this
    plan yet (they are rebuilt at the end), so that an interrupted run never leaves results
    of another plan beside this ``plan.parquet``."""
    if results_stale:
        for name in (METRICS_FILE, PSD_FILE, SPATIAL_FILE):
            (out / name).unlink(missing_ok=True)
    write_plan_files(plan, out, plan_meta)


def _run_batches(batches, roads, psd, psd_key, parts: Path, seq: int, parallel_kwargs,
                 progress: bool, n_pending: int, track: _Progress) -> tuple[float, float]:
    """Run the batches and commit each as it finishes; return the job seconds spent and the
    seconds of those in the kernels.

    A stop signal abandons the batches in flight (`RunInterrupted`); the finished ones are
    committed already. A commit is never cut by a signal (`interrupts.deferred`).
    """
    from joblib import Parallel, delayed
    from tqdm import tqdm

    job_s = kernel_s = 0.0
    main_pid = os.getpid()
    tasks = (delayed(run_batch)(batch, roads, psd, main_pid) for batch in batches)
    results = Parallel(return_as="generator_unordered", batch_size=1, **parallel_kwargs)(tasks)
    try:
        with tqdm(total=n_pending, unit="job", file=sys.stderr, disable=not progress,
                  dynamic_ncols=True, smoothing=0.1) as bar:
            for rows, psd_table, spatial_table, seconds, in_kernels in results:
                with deferred():
                    commit_batch(parts, seq, rows_table(rows, psd_key=psd_key), psd_table,
                                 spatial_table)
                    seq += 1
                    job_s += seconds
                    kernel_s += in_kernels
                    track.n_done += len(rows)
                bar.update(len(rows))
    except BaseException as exc:
        signum = _stop_behind(exc)
        if signum is None:
            raise
        raise RunInterrupted(signum) from None
    finally:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # joblib's note on the cancelled tasks
            results.close()
    return job_s, kernel_s


def _stop_behind(exc: BaseException) -> int | None:
    """The stop signal behind an exception out of the pool, or None (a real error).

    A signal sent to the whole process group may kill worker processes before the main
    process's handler has run; then the pool reports dead workers first, and the signal is
    noted a moment later.
    """
    if isinstance(exc, RunInterrupted):
        return exc.signum
    if interruption(exc) is not None or stop_requested():
        return current_signal()
    if type(exc).__name__ in ("TerminatedWorkerError", "BrokenProcessPool"):
        try:
            time.sleep(0.5)
        except RunInterrupted as late:
            return late.signum
        if stop_requested():
            return current_signal()
    return None


def _done_rows(scan: PartsScan, plan_ids: set[str], psd_key: str,
               retry_before: int | None = None) -> pd.DataFrame:
    """Latest usable result row of every planned job in the verified parts, by job id.

    A successful job counts as done only if it was run with the PSD setting asked for now (or
    PSDs are not asked for); a failed job counts as done (it would fail again) unless it was
    recorded before seq `retry_before` (``--retry-failed``).
    """
    frames = [df.assign(_seq=seq) for seq, df in sorted(scan.metrics.items())]
    if not frames:
        return pd.DataFrame(columns=["job_id", "_seq"]).set_index("job_id")
    df = pd.concat(frames, ignore_index=True)
    df = df[df["job_id"].isin(plan_ids)]
    if psd_key:
        df = df[(df["status"] != "ok") | (df["psd_key"] == psd_key)]
    if retry_before is not None:
        df = df[(df["status"] == "ok") | (df["_seq"] >= retry_before)]
    df = df.sort_values("_seq", kind="stable").drop_duplicates("job_id", keep="last")
    return df.set_index("job_id")


def _n_kept_aside(scan: PartsScan, plan_ids: set[str]) -> int:
    """Distinct finished jobs in the verified parts that the plan does not ask for."""
    ids: set[str] = set()
    for df in scan.metrics.values():
        ids.update(df["job_id"])
    return len(ids - plan_ids)


# --------------------------------------------------------------------------- consolidation
def consolidate(
    plan: Plan, out: Path, plan_meta: dict[str, Any], timings: dict[str, Any], psd_key: str,
    scan: PartsScan, done: pd.DataFrame, note: Callable[[str], None] | None = None,
) -> tuple[Path, Path | None, int]:
    """Write ``metrics.parquet`` (and ``psd.parquet``, ``spatial.parquet``) from the verified
    parts, in plan order.

    Without PSDs (forces along the road) in the plan, a ``psd.parquet`` (``spatial.parquet``)
    of an earlier plan is removed. PSD and spatial parts are checked against their commit
    record as they are read (`parts.read_part`).

    Raises
    ------
    parts.DamagedPart
        A PSD or spatial part changed since it was verified; nothing is written.
    """
    parts = out / PARTS_DIR
    missing = [j for j in plan.jobs["job_id"] if j not in done.index]
    if missing:
        raise InputError(f"{len(missing)} jobs have no result in {parts}; run the sweep again.")
    results = done.reindex(plan.jobs["job_id"])
    driver = "driver_offset_m" in plan.jobs and bool(plan.jobs["driver_offset_m"].notna().any())
    measure_cols = measure_names(driver=driver)
    spatial = "spatial_bin_m" in plan.jobs.columns
    described = dict(MEASURES)
    if spatial:
        # A sweep of several vehicles: the columns of the one with the most axles, in the
        # pitch plane and (per wheel path) in 3-D.
        per_row = [c for c in results.columns if _AXLE_RATIO.fullmatch(c)]
        n_axles = sum(1 for c in per_row if not c.endswith(WHEEL_PATHS))
        n_axles_3d = sum(1 for c in per_row if c.endswith(f"_{WHEEL_PATHS[0]}"))
        # (no job done in either plane: the pitch plane's vehicle-level columns)
        kinds = ([(n_axles, None)] if n_axles or not n_axles_3d else []) + (
            [(n_axles_3d, WHEEL_PATHS)] if n_axles_3d else [])
        for n, wheels in kinds:
            measure_cols += [c for c in spatial_measure_names(n, wheels)
                             if c not in measure_cols]
            described.update(spatial_measures_doc(n, wheels))
    extra = sorted(c for c in results.columns
                   if c not in measure_cols and c not in ("status", "error", "psd_key", "_seq"))
    jobs = plan.jobs.drop(columns=["simulated_s"]).reset_index(drop=True)
    cols: dict[str, Any] = {"status": results["status"].to_numpy(),
                            "error": results["error"].fillna("").to_numpy()}
    for c in measure_cols + extra:
        if c in results.columns:
            cols[c] = results[c].to_numpy()
        else:
            cols[c] = None if c == "comfort_band" else float("nan")
    # One concatenation: a vehicle with many axles has many measure columns.
    metrics = pd.concat([jobs, pd.DataFrame(cols, index=jobs.index)], axis=1)
    n_failed = int((metrics["status"] != "ok").sum())
    described = {c: described[c] for c in measure_cols}
    described.update({c: describe_measure(c) for c in extra if describe_measure(c)})
    meta = {**plan_meta, "timings": timings, "n_ok": len(metrics) - n_failed,
            "n_failed": n_failed, "measures": described}

    psd_path = None
    seq_of = results["_seq"].astype(int)
    ok_ids = list(metrics["job_id"][metrics["status"].to_numpy() == "ok"])
    if psd_key:
        psd_path = _consolidate_part("psd", PSD_SCHEMA, parts, scan, ok_ids, seq_of,
                                     out / PSD_FILE, {**meta, "psd_settings": psd_key})
    elif (out / PSD_FILE).exists():
        (out / PSD_FILE).unlink()
        if note is not None:
            note(f"note: removed {out / PSD_FILE}: this plan stores no PSDs.")
    if spatial:
        bins = sorted(set(plan.jobs["spatial_bin_m"].astype(float)))
        _consolidate_part("spatial", SPATIAL_SCHEMA, parts, scan, ok_ids, seq_of,
                          out / SPATIAL_FILE, {**meta, "spatial_bin_m": bins[0]})
    elif (out / SPATIAL_FILE).exists():
        (out / SPATIAL_FILE).unlink()
        if note is not None:
            note(f"note: removed {out / SPATIAL_FILE}: this plan stores no forces along the "
                 "road.")
    metrics_path = write_table(metrics, out / METRICS_FILE, meta)
    return metrics_path, psd_path, n_failed


def _consolidate_part(kind: str, part_schema: pa.Schema, parts: Path, scan: PartsScan,
                      job_ids: list[str], seq_of: pd.Series, path: Path, meta: dict[str, Any],
                      chunk: int = 64) -> Path:
    """Stream the parts of `kind` (``psd`` or ``spatial``) into one file in plan order, a
    chunk of jobs at a time.

    Memory stays bounded by the size of a chunk (and of the few parts it touches), whatever the
    number of jobs. Batches are dispatched in plan order, so a chunk touches few parts.
    """
    import numpy as np
    import pyarrow.compute as pc

    schema = with_metadata(part_schema.empty_table(), meta).schema
    cache: dict[int, pa.Table] = {}

    def write(tmp: str) -> None:
        nonlocal cache
        with pq.ParquetWriter(tmp, schema) as writer:
            for i in range(0, len(job_ids), chunk):
                ids = job_ids[i:i + chunk]
                by_seq: dict[int, list[str]] = {}
                for j in ids:
                    by_seq.setdefault(int(seq_of[j]), []).append(j)
                cache = {s: cache[s] if s in cache else
                         read_part(parts, scan.commits[s], kind).select(part_schema.names)
                         for s in by_seq}
                # a job re-run later keeps only the rows of the part its metrics came from
                table = pa.concat_tables([
                    cache[s].filter(pc.is_in(cache[s]["job_id"], value_set=pa.array(wanted)))
                    for s, wanted in by_seq.items()
                ])
                order = {j: k for k, j in enumerate(ids)}
                rank = np.array([order[j] for j in table["job_id"].to_pylist()], dtype=np.int64)
                table = table.take(pa.array(np.argsort(rank, kind="stable")))
                writer.write_table(table.cast(schema))

    return atomic_write(path, write)


def _plan_metadata(plan: Plan) -> dict[str, Any]:
    return {
        **base_metadata(),
        "sweep": plan.spec.name,
        "description": plan.spec.description,
        "spec_source": plan.spec.source,
        "spec_texts": plan.spec.all_texts(),
        "groups": plan.groups,
        "axes": plan.axes(),
        "n_jobs": plan.n_jobs,
        "psd": plan.spec.psd,
        "step_warnings": list(plan.warnings),
    }


def resolve_out_dir(spec_name: str, out: str | Path | None) -> Path:
    """`out` if given, else ``results/<name>`` under the current directory."""
    return Path(out) if out is not None else Path("results") / spec_name

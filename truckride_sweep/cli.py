"""The `sweep` command line: thin typer commands that parse arguments and call the library.

Every command turns an `InputError` (or a file-system error) into one sentence on stderr and
exit code 2, with no traceback; `sweep run` exits 130 when interrupted and 1 when the disk fails
mid-run, saying how to resume. The library itself never imports typer.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import typer

from truckride_sweep.core.errors import InputError
from truckride_sweep.roads.roughness import ISO8608_N_MAX_CPM, ISO8608_N_MIN_CPM, ISO8608_WAVINESS
from truckride_sweep.roads.synthesis import DEFAULT_SPACING_M

F = TypeVar("F", bound=Callable[..., Any])

app = typer.Typer(
    name="sweep",
    help="Batch ride and road-damage sweeps of trucks (any axles, tandem suspensions, "
    "tractor-semitrailers) on adaptive foot-print tires.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
roads_app = typer.Typer(help="List, inspect and generate road profiles.", no_args_is_help=True)
app.add_typer(roads_app, name="roads")
vehicles_app = typer.Typer(help="List and inspect vehicle presets and files.",
                           no_args_is_help=True)
app.add_typer(vehicles_app, name="vehicles")


def fail(message: str) -> None:
    """Print one plain sentence on stderr and exit with code 2."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code=2)


def handle_errors(func: F) -> F:
    """Decorator: report `InputError`, a missing file or another file-system error as one
    sentence with exit code 2."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from truckride_sweep.core.outdir import os_error_cause

        try:
            return func(*args, **kwargs)
        except InputError as exc:
            fail(str(exc))
        except FileNotFoundError as exc:
            fail(f"file not found: {exc.filename or exc}; check the path.")
        except OSError as exc:
            fail(f"cannot use {exc.filename or 'a file'}: {os_error_cause(exc)}.")

    return wrapper  # type: ignore[return-value]


def say(line: str) -> None:
    """A notice or warning line, on stderr."""
    typer.echo(line, err=True)


# --------------------------------------------------------------------------- modes
@app.command("modes")
@handle_errors
def modes_cmd(
    vehicle_name: str = typer.Option(
        "thesis-truck", "--vehicle", "--preset", help="Vehicle preset name or vehicle file."
    ),
    set_: list[str] = typer.Option(
        [], "--set", help="Override a vehicle parameter, e.g. --set k_susp_f_npm=300e3 or "
        "--set axle3.suspension.k_npm=9e5."
    ),
    tire: str = typer.Option(
        "both", help="Tire stiffness used: 'linear' (k_t), 'footprint' (tangent) or 'both'."
    ),
) -> None:
    """Print the natural frequencies and mode shapes of a vehicle's linearised model."""
    from truckride_sweep.model.modes import TIRE_STIFFNESS, format_modes_table, modal_analysis
    from truckride_sweep.model.vehicle import load_vehicle

    vehicle = load_vehicle(vehicle_name, **parse_assignments(set_))
    if tire != "both" and tire not in TIRE_STIFFNESS:
        raise InputError(f"--tire must be {', '.join(repr(k) for k in TIRE_STIFFNESS)} or "
                         f"'both', not {tire!r}.")
    kinds = list(TIRE_STIFFNESS) if tire == "both" else [tire]
    for kind in kinds:
        typer.echo(format_modes_table(modal_analysis(vehicle, tire_stiffness=kind)))
        typer.echo("")


# --------------------------------------------------------------------------- vehicles
@vehicles_app.command("list")
@handle_errors
def vehicles_list_cmd() -> None:
    """List the shipped vehicle presets: axles, total mass, description."""
    from truckride_sweep.model.describe import format_preset_list

    typer.echo(format_preset_list())


@vehicles_app.command("show")
@handle_errors
def vehicles_show_cmd(
    vehicle_name: str = typer.Argument(..., help="A preset name or a vehicle file."),
    set_: list[str] = typer.Option([], "--set", help="Override a vehicle parameter."),
) -> None:
    """Show one vehicle: masses, coordinates, static axle loads, group LSC and modes."""
    from truckride_sweep.model.describe import format_vehicle
    from truckride_sweep.model.vehicle import load_vehicle

    typer.echo(format_vehicle(load_vehicle(vehicle_name, **parse_assignments(set_))))


def parse_assignments(items: list[str]) -> dict[str, float]:
    """Parse `name=value` pairs given on the command line into floats."""
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise InputError(f"--set expects name=value, got {item!r}.")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise InputError(f"--set {name.strip()} needs a number, got {value!r}.") from None
    return out


# --------------------------------------------------------------------------- roads
# (commands of the `sweep roads` sub-app live in this section)


@roads_app.command("list")
@handle_errors
def roads_list_cmd() -> None:
    """List the shipped roads: length, spacing, RI, IRI and ISO 8608 class (a row per track
    for a multi-track road)."""
    from truckride_sweep.roads.roughness import format_summary_table, track_summaries
    from truckride_sweep.roads.shipped import load_road, shipped_road_names

    names = shipped_road_names()
    if not names:
        raise InputError("no shipped roads found; set TRUCKRIDE_ROADS_DIR to the roads/ folder.")
    typer.echo(format_summary_table([r for n in names for r in track_summaries(load_road(n))]))


TRACK_WIDTH_HELP = ("Track width (m) of a left/right file that does not state it; of an OpenCRG "
                    "file, take the wheel paths at v = -B/2 and +B/2.")


def _offsets(text: str | None, option: str = "--offsets") -> list[float] | None:
    """Comma-separated lateral offsets (m) of the command line option `option`."""
    if text is None:
        return None
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{option} expects comma-separated offsets in m, got {text!r}.") from None


@roads_app.command("show")
@handle_errors
def roads_show_cmd(
    road: str = typer.Argument(..., help="A shipped road name or a profile file."),
    units: str = typer.Option(
        None, help="Units of a file without unit header: 'mm' (elevation) or 'ft/in'."
    ),
    plot: Path | None = typer.Option(
        None, help="Write the PSD figure to this file (PNG, or SVG/PDF by its suffix)."
    ),
    segment_m: float = typer.Option(100.0, help="IRI segment length (m)."),
    track_width_m: float | None = typer.Option(None, help=TRACK_WIDTH_HELP),
    channels: str | None = typer.Option(
        None, help="ERD channel-to-track mapping, e.g. 'left=0,right=1' or '-0.9=1,+0.9=0'."
    ),
    offsets: str | None = typer.Option(
        None, help="OpenCRG wheel paths: lateral offsets (m, positive left), e.g. -0.9,0.9."
    ),
    fill_nan: bool | None = typer.Option(
        None, "--fill-nan/--no-fill-nan",
        help="OpenCRG missing cells: fill (as the C-API) or refuse [as the file says]."
    ),
) -> None:
    """Show one road: summary, IRI per segment, PSD against the ISO 8608 classes (each per
    track for a multi-track road, with the coherence of a two-track road); with --plot, a PSD
    figure."""
    from truckride_sweep.roads.roughness import (
        format_summary_table,
        plot_psd,
        profile_psd,
        track_summaries,
    )
    from truckride_sweep.roads.shipped import load_road

    profile = load_road(road, units=units, track_width_m=track_width_m, channels=channels,
                        offsets_m=_offsets(offsets), fill_nan=fill_nan)
    typer.echo(format_summary_table(track_summaries(profile)))
    for note in profile.metadata.get("notes", []):
        typer.echo(f"note: {note}")
    if profile.is_multitrack:
        ys = ", ".join(f"{y:+g}" for y in profile.track_offsets_m.tolist())
        ref = profile.reference_track
        label = profile.track_labels[ref]
        label = "" if label.startswith("y=") else f"{label}, "
        typer.echo(f"\n{profile.n_tracks} tracks at y = {ys} m (positive left); the reference "
                   f"track (single-track measures, --plot) is {label}y = "
                   f"{profile.track_offsets_m[ref]:+g} m.")
    _show_segments(profile, segment_m)
    for j in _track_order(profile):
        _show_psd(profile.track(j), f" of track {profile.track_labels[j]}"
                  if profile.is_multitrack else "")
    if profile.n_tracks == 2:
        _show_coherence(profile)
    if plot is not None:
        what = " (reference track)" if profile.is_multitrack else ""
        typer.echo(f"\nPSD figure{what}: {plot_psd(profile, plot, psd=profile_psd(profile))}")


def _track_order(profile) -> list[int]:
    """Tracks in the order the tables show them: the reference first, then left to right."""
    ref = profile.reference_track
    return [ref] + [j for j in range(profile.n_tracks - 1, -1, -1) if j != ref]


def _show_segments(profile, segment_m: float) -> None:
    import pandas as pd

    from truckride_sweep.roads.roughness import iri_segments_mkm

    if profile.length_m < 11.0:
        return
    tables = []
    for j in _track_order(profile):
        seg = iri_segments_mkm(profile.track(j), segment_m)
        if profile.is_multitrack:
            seg = seg.rename(columns={"iri_mkm": f"iri_{profile.track_labels[j]}_mkm"})
        tables.append(seg)
    if not len(tables[0]):
        return
    seg = tables[0]
    for t in tables[1:]:
        seg = pd.merge(seg, t, on=["start_m", "end_m"])
    typer.echo(f"\nIRI per {segment_m:g} m segment (m/km):")
    typer.echo(seg.to_string(index=False, float_format=lambda v: f"{v:.3f}"))


def _show_psd(track, what: str) -> None:
    from truckride_sweep.roads.roughness import fit_iso8608, profile_psd, psd_class_table

    psd = profile_psd(track)
    table = psd_class_table(track, psd=psd)
    if not len(table):
        return
    fit = fit_iso8608(psd)
    typer.echo(
        f"\nISO 8608{what} (w = 2 fit over 0.011-2.83 cycles/m): Gd(n0) = "
        f"{float(fit['gd_n0_m3']):.3g} m^3, class {fit['iso_class']}; free fit "
        f"w = {float(fit['waviness_free']):.2f}."
    )
    shown = table[["band_centre_cpm", "n_bins", "psd_mean_m3", "gd_n0_equiv_m3", "iso_class"]]
    typer.echo(shown.to_string(index=False, float_format=lambda v: f"{v:.4g}"))


#: Fewest Welch segments for a coherence estimate worth printing (its bias is about 1/K).
MIN_COHERENCE_SEGMENTS = 4


def _show_coherence(profile) -> None:
    """The two tracks' coherence in octave bands, beside the model they were synthesised with
    (the isotropic one with w = 2 for a road that does not record one)."""
    from truckride_sweep.roads.coherence import DEFAULT_COHERENCE, coherence_table

    meta = profile.metadata
    model = meta.get("coherence") or DEFAULT_COHERENCE
    recorded = "coherence" in meta
    width = float(profile.track_offsets_m[1] - profile.track_offsets_m[0])
    waviness = float(meta.get("waviness", 2.0)) if recorded else 2.0
    scale = float(meta.get("coherence_scale", 1.0)) if recorded else 1.0
    try:
        table = coherence_table(
            profile.tracks_m[1], profile.tracks_m[0], profile.spacing_m, track_width_m=width,
            model=model, waviness=waviness, rho=meta.get("coherence_rho") if recorded else None,
            scale=scale)
    except InputError:
        return
    if not len(table):
        return
    what = f"the {model} model" + ("" if recorded else f" (w = {waviness:g})")
    if scale != 1.0:
        what += f" times {scale:g}"
    segments = int(table["n_segments"].iloc[0])
    if segments < MIN_COHERENCE_SEGMENTS:
        typer.echo(f"\nCoherence of the two tracks: not estimated, the road gives {segments} "
                   f"Welch segment(s) of 100 m and an estimate needs {MIN_COHERENCE_SEGMENTS} "
                   "or more (with one it reads 1 whatever the tracks).")
        return
    typer.echo(
        f"\nCoherence of the two tracks {width:g} m apart (magnitude squared, Welch, {segments} "
        f"segments of 100 m) against {what}{'' if recorded else ', not recorded for this road'}"
        ": msc is measured, model_msc the model's gamma^2, expected_msc what the estimator "
        "reads on average for it (biased up by about 1/segments near 0), sd_msc its spread:"
    )
    typer.echo(table.drop(columns="n_segments").to_string(
        index=False, float_format=lambda v: f"{v:.3g}"))


@roads_app.command("generate")
@handle_errors
def roads_generate_cmd(
    output: str = typer.Option(
        ..., "--output", "-o", help="Output file (.csv, .parquet, .erd; .crg for two tracks)."
    ),
    road_class: str = typer.Option(None, "--class", help="ISO 8608 class A-H (geometric mean)."),
    gd_n0: float = typer.Option(None, "--gd-n0", help="Gd(n0) in m^3 at n0 = 0.1 cycles/m."),
    target_ri: float = typer.Option(None, help="Scale to this thesis RI (m/km)."),
    target_iri: float = typer.Option(None, help="Scale to this IRI (m/km)."),
    length_m: float = typer.Option(500.0, help="Length (m)."),
    spacing_m: float = typer.Option(DEFAULT_SPACING_M, help="Spacing (m)."),
    seed: int = typer.Option(1, help="Random seed (non-negative integer)."),
    waviness: float = typer.Option(ISO8608_WAVINESS, help="ISO 8608 waviness w."),
    n_min_cpm: float = typer.Option(ISO8608_N_MIN_CPM,
                                    help="Lowest synthesised wavenumber (cycles/m)."),
    n_max_cpm: float = typer.Option(ISO8608_N_MAX_CPM,
                                    help="Highest synthesised wavenumber (cycles/m)."),
    name: str = typer.Option(None, help="Road name stored in the file."),
    tracks: int = typer.Option(1, help="1, or 2 for a left and a right track."),
    track_width_m: float = typer.Option(None, help="Two tracks: their lateral distance (m)."),
    coherence: str = typer.Option(
        None, help="Two tracks: coherence model, 'isotropic' [default], 'exponential' or "
        "'constant'."
    ),
    coherence_scale: float = typer.Option(
        None, help="Two tracks: scale c on the coherence, 1 (the model) to 0 (independent)."
    ),
    coherence_rho: float = typer.Option(
        None, help="Two tracks: decay constant of the exponential model."
    ),
    track_offsets_m: str = typer.Option(
        None, help="Several tracks at these lateral offsets (m, positive left, comma-separated; "
        "the first is the one-track road), e.g. 1.0,-1.0,1.0325,-1.0325."
    ),
) -> None:
    """Generate an ISO 8608 random profile, optionally scaled to a target RI or IRI; with
    --tracks 2, a left and a right track with a published coherence between them; with
    --track-offsets-m, a track at each offset with that coherence between every two."""
    from truckride_sweep.roads.io import write_road
    from truckride_sweep.roads.roughness import format_summary_table, track_summaries
    from truckride_sweep.roads.synthesis import synthesize_road

    if target_ri is not None and target_iri is not None:
        raise InputError("give --target-ri or --target-iri, not both.")
    if road_class is not None and gd_n0 is not None:
        raise InputError("give --class or --gd-n0, not both.")
    if road_class is None and gd_n0 is None and target_ri is None and target_iri is None:
        raise InputError("give --class, --gd-n0, --target-ri or --target-iri.")
    settings = {"length_m": length_m, "seed": seed, "road_class": road_class,
                "gd_n0_m3": gd_n0, "spacing_m": spacing_m, "waviness": waviness,
                "n_min_cpm": n_min_cpm, "n_max_cpm": n_max_cpm, "target_ri_mkm": target_ri,
                "target_iri_mkm": target_iri}
    two_track = {"track_width_m": track_width_m, "coherence": coherence,
                 "coherence_scale": coherence_scale, "coherence_rho": coherence_rho}
    if track_offsets_m is not None:
        if tracks != 1 or track_width_m is not None:
            raise InputError("give --track-offsets-m or --tracks 2 with --track-width-m, not "
                             "both.")
        settings.update(track_offsets_m=_offsets(track_offsets_m, "--track-offsets-m"),
                        coherence=coherence,
                        coherence_scale=coherence_scale, coherence_rho=coherence_rho)
    elif tracks == 2:
        settings.update(tracks=2, **two_track)
    elif tracks != 1:
        raise InputError(f"--tracks must be 1 or 2, not {tracks}.")
    elif any(v is not None for v in two_track.values()):
        option = next(k for k, v in two_track.items() if v is not None).replace("_", "-")
        raise InputError(f"--{option} applies to two tracks; add --tracks 2.")
    profile = synthesize_road({k: v for k, v in settings.items() if v is not None}, name=name)
    path = write_road(profile, output)
    typer.echo(format_summary_table(track_summaries(profile)))
    typer.echo(
        f"Gd(n0) = {profile.metadata['gd_n0_m3']:.4g} m^3 (as synthesised); "
        f"written to {path}"
    )
    if profile.n_tracks == 2:
        _show_coherence(profile)


# --------------------------------------------------------------------------- sweeps
# (plan / run / summarize / sensitivity live in this section)

def _plan_for(spec_path: Path):
    from truckride_sweep.sweep.plan import make_plan
    from truckride_sweep.sweep.spec import load_spec

    return make_plan(load_spec(spec_path))


WAIT_HELP = "If another process is using DIR, wait for it instead of stopping."


@app.command("plan")
@handle_errors
def plan_cmd(
    spec: Path = typer.Argument(..., help="Sweep spec (TOML)."),
    out: Path | None = typer.Option(None, "--out", help="Results directory [results/<name>]."),
    jobs: int = typer.Option(0, "-j", "--jobs", help="Workers for the estimate [all cores]."),
    wait: bool = typer.Option(False, "--wait", help=WAIT_HELP),
) -> None:
    """Expand and validate a sweep, write DIR/plan.parquet, print jobs, axes and an estimate."""
    import os

    from truckride_sweep.sweep.execute import resolve_out_dir, write_plan
    from truckride_sweep.sweep.plan import format_plan

    plan = _plan_for(spec)
    for line in plan.warnings:
        say(f"warning: {line}")
    out_dir = resolve_out_dir(plan.spec.name, out)
    path = write_plan(plan, out_dir, wait=wait, notify=say, command=f"sweep plan {spec}")
    typer.echo(format_plan(plan, n_workers=jobs if jobs > 0 else (os.cpu_count() or 1)))
    typer.echo(f"plan written to {path}")


@app.command("run")
@handle_errors
def run_cmd(
    spec: Path = typer.Argument(..., help="Sweep spec (TOML)."),
    out: Path | None = typer.Option(None, "--out", help="Results directory [results/<name>]."),
    jobs: int = typer.Option(-1, "-j", "--jobs", help="Parallel workers; -1 for all cores."),
    backend: str = typer.Option("loky", help="Joblib backend: loky, threading or dask."),
    scheduler: str | None = typer.Option(
        None, help="Dask scheduler address (tcp://host:8786); default: a local cluster."
    ),
    batch_size: int | None = typer.Option(None, help="Jobs per task [automatic]."),
    progress: bool = typer.Option(True, help="Show a progress bar on stderr."),
    retry_failed: bool = typer.Option(
        False, "--retry-failed", help="Run again the jobs recorded as failed."
    ),
    wait: bool = typer.Option(False, "--wait", help=WAIT_HELP),
    kernel: str = typer.Option(
        "auto", help="Kernel: auto (specialised to a vehicle's structure where that pays), "
                     "general or specialised; the results are the same bit for bit."
    ),
) -> None:
    """Run every job of a sweep not already done in DIR; write metrics.parquet (+ psd.parquet).

    Ctrl-C (or SIGTERM) stops it cleanly with exit code 130; the same command finishes it.
    """
    import shlex

    from truckride_sweep.sweep.execute import BACKENDS, WriteFailed, resolve_out_dir, run_sweep
    from truckride_sweep.sweep.interrupts import RunInterrupted
    from truckride_sweep.sweep.warmup import warm_kernel

    try:
        plan = _plan_for(spec)
    except KeyboardInterrupt:
        say("interrupted while planning; nothing was written.")
        raise typer.Exit(code=130) from None
    for line in plan.warnings:
        say(f"warning: {line}")
    out_dir = resolve_out_dir(plan.spec.name, out)
    resume = f"sweep run {shlex.quote(str(spec))} --out {shlex.quote(str(out_dir))}"
    try:
        # compile (or load) the kernel here first, once the folder's lock is held: local
        # workers then load it from numba's cache at once, and the progress bar's rate does
        # not count the compilation
        local = scheduler is None and backend in BACKENDS
        res = run_sweep(plan, out_dir, n_jobs=jobs, backend=backend, scheduler=scheduler,
                        batch_size=batch_size, progress=progress, retry_failed=retry_failed,
                        wait=wait, notify=say, command=f"sweep run {spec}",
                        warm_up=(lambda: warm_kernel(say)) if local else None, kernel=kernel)
    except RunInterrupted as exc:
        say(f"{exc}; to finish, run: {resume}")
        raise typer.Exit(code=130) from None
    except KeyboardInterrupt:  # before the run's own handlers (waiting for the lock)
        say(f"interrupted before any job ran; to run the sweep: {resume}")
        raise typer.Exit(code=130) from None
    except WriteFailed as exc:
        say(f"error: {exc}; to finish, make room and run: {resume}")
        raise typer.Exit(code=1) from None
    typer.echo(
        f"sweep {plan.spec.name!r}: {res.n_jobs} jobs, {res.n_skipped} already done, "
        f"{res.n_run} run, {res.n_failed} failed, {res.wall_s:.1f} s"
    )
    typer.echo(f"metrics: {res.metrics_path}")
    if res.psd_path is not None:
        typer.echo(f"psd: {res.psd_path}")


@app.command("summarize")
@handle_errors
def summarize_cmd(
    results_dir: Path = typer.Argument(..., help="Results directory of a finished sweep."),
    by: str | None = typer.Option(
        None, help="Comma-separated axes to tabulate against, e.g. speed_kmh,road."
    ),
    full: bool = typer.Option(False, "--full", help="Print every table in full."),
    figures: bool = typer.Option(
        False, help="Also write the figures as PNG (the report embeds them: sweep report)."
    ),
    jobs: int = typer.Option(-1, "-j", "--jobs", help="Processes drawing figures; -1: all."),
) -> None:
    """Print an overview of every group (axes, jobs, range and peak of each key measure);
    write the full tables as CSV in DIR/summary."""
    from truckride_sweep.sweep.summarize import format_overview, format_tables, summarize

    axes = [a.strip() for a in by.split(",") if a.strip()] if by else None
    summary = summarize(results_dir, by=axes, figures=figures, n_jobs=jobs)
    typer.echo(format_tables(summary) if full else format_overview(summary))
    what = f"{len(summary.csv_files)} tables (CSV)"
    if figures:
        what += f" and {len(summary.figures)} figures (PNG)"
    hint = "" if full else "; --full prints them all"
    typer.echo(f"\n{what} in {summary.out_dir}{hint}")


@app.command("report")
@handle_errors
def report_cmd(
    results_dir: Path = typer.Argument(..., help="Results directory of a finished sweep."),
    out: Path | None = typer.Option(None, "--out", help="HTML file [DIR/report.html]."),
    jobs: int = typer.Option(-1, "-j", "--jobs", help="Processes drawing figures; -1: all."),
    sensitivity: bool = typer.Option(
        True, help="Include the sensitivity indices of replicated and designed groups."
    ),
    resamples: int = typer.Option(1000, help="Bootstrap resamples, if indices are computed."),
) -> None:
    """Write one self-contained HTML page of the whole sweep (figures embedded; opens from
    the file, without network): what was run, roads, failures and every group."""
    from truckride_sweep.sweep.report import build_report

    rep = build_report(results_dir, out=out, n_jobs=jobs, with_sensitivity=sensitivity,
                       num_resamples=resamples, notify=lambda line: typer.echo(line, err=True))
    for note in rep.notes:
        typer.echo(f"note: {note}")
    typer.echo(f"report: {rep.path} ({rep.n_bytes / 1e6:.1f} MB, {rep.n_figures} figures, "
               f"{rep.build_s:.1f} s)")


@app.command("sensitivity")
@handle_errors
def sensitivity_cmd(
    results_dir: Path = typer.Argument(..., help="Results directory of a finished sweep."),
    measure: str | None = typer.Option(
        None, help="Comma-separated measures to analyse, e.g. dlc_r,rms_bounce_wk_ms2 [all]."
    ),
    figures: bool = typer.Option(True, help="Draw one bar chart per measure."),
    resamples: int = typer.Option(1000, help="Bootstrap resamples of the intervals."),
    conf: float = typer.Option(0.95, help="Confidence level of the intervals."),
    seed: int = typer.Option(0, help="Seed of the bootstrap."),
) -> None:
    """Sobol (or Morris) indices of every measure of a design or replicated sweep."""
    from truckride_sweep.sweep.sensitivity import format_indices, sensitivity

    measures = [m.strip() for m in measure.split(",") if m.strip()] if measure else None
    result = sensitivity(results_dir, measures=measures, figures=figures,
                         num_resamples=resamples, conf_level=conf, seed=seed)
    typer.echo(format_indices(result))
    typer.echo(f"\nindices: {result.out_dir / 'indices.parquet'} (and .csv); "
               f"{len(result.figures)} figures in {result.out_dir}")



def main() -> None:
    """Entry point of the `sweep` console script."""
    app()


if __name__ == "__main__":
    main()

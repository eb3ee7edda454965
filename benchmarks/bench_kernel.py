"""Kernel throughput benchmark (issues 6, 12): cost per RK4 step with and without the streamed
measures, steps per second per core, simulated seconds per wall second, compilation time, and
the scipy baseline side by side.

Case: the thesis truck at 80 km/h over the shipped ``medium`` road (0.05 m spacing), dt = 1 ms,
unbalance and run-out on both axles, foot-print tire (and the point tire for comparison). The
kernel runs bare (a stream layout without channels), with the measures a sweep streams
(weighted bounce and pitch, both tire forces) and with a driver channel too, in turn, many
times: on a shared machine the minimum of each and the median of the paired ratios are given.

The baseline is what a user would otherwise write: the same equations with a plain-Python
right-hand side under ``scipy.integrate.solve_ivp(method="RK45", max_step=dt)``
(``tests/reference_model.py``, written independently of the kernel). Beside it, the release
two-axle kernel on the same case in the same run (``release_baseline.py``: the kernel the
issues' "today's kernel" figures were taken with), the machine factor against the machine of
those figures, and the issues' per-step targets translated to this machine by that factor;
the two-axle vehicle in 3-D (issue 15) is timed too.

Run ``python benchmarks/bench_kernel.py`` (``--quick`` for the short CI version). Figures are
printed as a table and written to ``benchmarks/results/kernel-<host>-<date>.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_roll import ACC_ARG, best_us_per_step, cpu_s  # noqa: E402
from bench_roll import kernel_args as roll_args  # noqa: E402
from release_baseline import REFERENCE_US_PER_STEP, ReleaseKernel, release_cost  # noqa: E402

CASE = dict(
    speed_kmh=80.0,
    dt_s=1e-3,
    me_f_kgm=0.4,
    me_r_kgm=0.8,
    unbalance_phase_r_deg=45.0,
    runout_f_m=1e-3,
    runout_r_m=2e-3,
    runout_phase_r_deg=30.0,
)

_COMPILE_SNIPPET = """
import time, numpy as np
t0 = time.perf_counter()
from truckride_sweep.model.simulate import simulate
from truckride_sweep.roads.profile import RoadProfile
t1 = time.perf_counter()
simulate(None, RoadProfile("flat", 0.05, np.zeros(2001)), speed_kmh=80, duration_s=0.1,
         run_in_s=0.0)
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def compile_times() -> dict[str, float]:
    """First-run (empty numba cache) and cached compilation+first-call time, in fresh processes."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("first_run", "cached"):
            res = subprocess.run(
                [sys.executable, "-c", _COMPILE_SNIPPET], env=env, capture_output=True,
                text=True, check=True,
            )
            imp, first_call = (float(v) for v in res.stdout.split())
            out[f"compile_{label}_s"] = first_call
            out[f"import_{label}_s"] = imp
    return out


#: Streams of the kernel benchmark: none (the bare kernel), the measures of a sweep job, the
#: same with a driver channel (driver offset 3 m).
STREAMS = ("bare", "measures", "driver")


#: Vehicles of the kernel benchmark, side by side: the thesis truck (issue 14: no slower than
#: the release kernel, 10 % allowed; 0.275 us per step on the reference machine) and the
#: five-axle tractor-semitrailer (<= 0.8 us on the reference machine).
VEHICLES = ("thesis-truck", "tractor-semitrailer-5axle")
#: The benchmark's excitations on the five-axle vehicle: unbalance and run-out on the tractor's
#: axles and the first trailer axle.
CASE_5AXLE = dict(me_axle1_kgm=0.4, me_axle2_kgm=0.8, unbalance_phase_axle2_deg=45.0,
                  runout_axle1_m=1e-3, runout_axle3_m=2e-3, runout_phase_axle3_deg=30.0)


def kernel_args(road, tire_model: str, duration_s: float, stream: str = "measures",
                record_every: int = 0, vehicle: str = "thesis-truck"):
    """Arguments of one job's `kernel.integrate` call, as `simulate` builds them
    (`simulate.kernel_call`: road prepared once, nothing recorded by default), with the
    stream `stream` (see `STREAMS`)."""
    from truckride_sweep.model.contact import road_tables
    from truckride_sweep.model.excitations import pack_axle_excitations, resolve_excitations
    from truckride_sweep.model.simulate import kernel_call, prepare_road, validate_run
    from truckride_sweep.model.vehicle import get_preset

    truck = get_preset(vehicle)
    span = validate_run(truck, road, speed_kmh=CASE["speed_kmh"], dt_s=CASE["dt_s"],
                        duration_s=duration_s, run_in_s=3.0)
    z = prepare_road(road.elevation_m, road.spacing_m, 20.0)
    aux = road_tables(z, truck.wheel_radius_m, road.spacing_m)
    z.setflags(write=False)
    aux.setflags(write=False)
    given = ({k: v for k, v in CASE.items() if k not in ("speed_kmh", "dt_s")}
             if truck.two_axle else CASE_5AXLE)
    exc = resolve_excitations(given, truck.n_axles, truck.two_axle)
    ax = pack_axle_excitations(np.array([a.tire.radius_m for a in truck.axles]), exc,
                               span.speed_ms)
    call = kernel_call(truck, z, road.spacing_m, aux, span, ax, tire_model,
                       3.0 if stream == "driver" else None, record_every,
                       stream=stream != "bare")
    return call.args, span


def paired_times(calls: dict, base: str, repeats: int) -> tuple[dict, dict]:
    """CPU time of each call of `calls` (name -> (kernel, args)), run in turn `repeats` times:
    the best time of each and, for every call but `base`, its ratios to the mean of the `base`
    call run just before and after it (robust to the load of a shared machine)."""
    fresh = {name: args[ACC_ARG].copy() for name, (_, args) in calls.items()}

    def timed(name: str) -> float:
        fn, args = calls[name]
        return cpu_s(fn, args, fresh[name])

    others = [name for name in calls if name != base]
    best = dict.fromkeys(calls, float("inf"))
    ratios: dict[str, list[float]] = {name: [] for name in others}
    before = timed(base)
    for _ in range(repeats):
        times = {name: timed(name) for name in others}
        after = timed(base)
        times[base] = after
        for name, t in times.items():
            best[name] = min(best[name], t)
        for name in others:
            ratios[name].append(times[name] / (0.5 * (before + after)))
        before = after
    return best, ratios


def kernel_cost(road, tire_model: str, duration_s: float, repeats: int,
                vehicle: str = "thesis-truck") -> dict[str, dict]:
    """CPU time of one job's kernel call for each stream of `STREAMS` (`paired_times`): per
    stream the best time and the median ratio to the bare kernel run around it."""
    from truckride_sweep.model import kernel

    calls = {}
    for name in STREAMS:
        args, span = kernel_args(road, tire_model, duration_s, name, vehicle=vehicle)
        calls[name] = (kernel.integrate, args)
        kernel.integrate(*args)
    best, ratios = paired_times(calls, "bare", repeats)
    out = {}
    for name in STREAMS:
        us_per_step = best[name] / span.n_steps * 1e6
        out[name] = {
            "n_steps": span.n_steps,
            "wall_s": best[name],
            "us_per_step": us_per_step,
            "steps_per_s": 1e6 / us_per_step,
            "simulated_s_per_wall_s": span.total_s / best[name],
        }
        if name in ratios:
            out[name]["overhead_vs_bare_median"] = float(np.median(ratios[name]) - 1.0)
            out[name]["overhead_vs_bare_of_best"] = best[name] / best["bare"] - 1.0
    return out


def specialised_measures_cost(bare_args, measures_args, repeats: int) -> float:
    """Median cost of the streamed measures on the specialised kernels: the kernel of the
    measures call against the bare call's, timed in turn (`paired_times`); both compiled."""
    from truckride_sweep.model import specialise

    calls = {name: (specialise.specialised_integrate(specialise.structure_of_call(a)), a)
             for name, a in (("bare", bare_args), ("measures", measures_args))}
    _, ratios = paired_times(calls, "bare", repeats)
    return float(np.median(ratios["measures"]) - 1.0)


#: Per-step targets of issues 14 and 15 on the reference machine (us, foot-print tires): the
#: thesis truck (0.25 us + 10 %), the five-axle tractor-semitrailer, the two-axle 3-D model.
TARGETS_US = {"thesis-truck": 0.275, "tractor-semitrailer-5axle": 0.8, "3d-2axle": 0.6}


def roll_cost(duration_s: float, repeats: int) -> dict[str, float]:
    """Best CPU time per RK4 step of the thesis truck in 3-D (foot-print, two tracks of
    ``medium-2t``, streamed measures with a driver channel: `bench_roll.kernel_args`)."""
    args, span = roll_args("3d", "footprint", duration_s, "thesis-truck")
    return {"n_steps": span.n_steps, "us_per_step": best_us_per_step(args, span, repeats)}


def specialised_cost(args, span, repeats: int) -> dict[str, float]:
    """The kernel specialised to the structure of a call (`model.specialise`) beside the
    general kernel on the same call: the first call's time (its compilation, the kernel
    folder being fresh), the best CPU time per RK4 step of each, timed in turn so that both
    see the same load, and the median of the paired ratios."""
    from truckride_sweep.model import kernel, specialise

    fast = specialise.specialised_integrate(specialise.structure_of_call(args))
    fresh = args[ACC_ARG].copy()
    t0 = time.perf_counter()
    fast(*args)
    compile_s = time.perf_counter() - t0
    kernel.integrate(*args)

    def timed(fn) -> float:
        return cpu_s(fn, args, fresh)

    best_g = best_s = float("inf")
    ratios = []
    for _ in range(repeats):
        g = timed(kernel.integrate)
        f = timed(fast)
        best_g, best_s = min(best_g, g), min(best_s, f)
        ratios.append(f / g)
    return {"compile_s": compile_s, "general_us_per_step": best_g / span.n_steps * 1e6,
            "us_per_step": best_s / span.n_steps * 1e6,
            "ratio_vs_general_median": float(np.median(ratios))}


def paired_release(rel: ReleaseKernel, rounds: int, calls: dict) -> dict:
    """Today's kernels against the release kernel, timed in turn: each round runs the release
    kernel once (foot-print, its own process, `release_baseline.ReleaseKernel`), then each of
    `calls` (name -> (kernel, args, n_steps)) once; per call, the median over rounds of its
    cost per step over the release kernel's of the same round, with the issue's target as
    the same ratio (`TARGETS_US` over the release kernel's cost on the reference machine)."""
    if rel.unavailable:
        return {"unavailable": rel.unavailable}
    fresh = {name: args[ACC_ARG].copy() for name, (_, args, _) in calls.items()}
    for fn, args, _ in calls.values():
        fn(*args)
    ratios: dict[str, list[float]] = {name: [] for name in calls}
    best = dict.fromkeys(calls, float("inf"))
    rel_us = []
    for _ in range(rounds):
        r = rel.time("footprint") / rel.n_steps
        rel_us.append(r * 1e6)
        for name, (fn, args, n_steps) in calls.items():
            us = cpu_s(fn, args, fresh[name]) / n_steps
            ratios[name].append(us / r)
            best[name] = min(best[name], us * 1e6)
    # A guest's CPU clock also counts the time the host takes the core away, so on a shared
    # machine single runs carry spikes of tens of per cent: the median of the paired ratios
    # and the ratio of the best runs of the same span are both given.
    out = {"release_us_per_step_median": float(np.median(rel_us)),
           "release_us_per_step_best": float(min(rel_us))}
    for name, vals in ratios.items():
        target_key = ("3d-2axle" if "3d" in name else "tractor-semitrailer-5axle"
                      if "5axle" in name else "thesis-truck")
        out[name] = {"ratio_median": float(np.median(vals)),
                     "ratio_range": [float(min(vals)), float(max(vals))],
                     "us_per_step_best": best[name],
                     "ratio_of_best": best[name] / min(rel_us),
                     "target_ratio": TARGETS_US[target_key] / REFERENCE_US_PER_STEP["footprint"]}
    return out


def cpu_model() -> str:
    """The processor's model name (Linux: /proc/cpuinfo), else what `platform` knows: the
    figures of different processors are not comparable, even at the same clock."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def simulate_cost(road, duration_s: float, repeats: int) -> dict[str, float]:
    """Best-of-`repeats` wall times of one whole job: `simulate` without records (what a sweep
    without PSDs runs: the measures are streamed), with records, then its PSDs."""
    from truckride_sweep.model.simulate import simulate

    keys = ("simulate_no_record_s", "simulate_s", "measures_s", "psd_s")
    best = {k: float("inf") for k in keys}
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(None, road, duration_s=duration_s, record=False, **CASE).measures()
        t1 = time.perf_counter()
        res = simulate(None, road, duration_s=duration_s, **CASE)
        t2 = time.perf_counter()
        res.measures()
        t3 = time.perf_counter()
        res.psd()
        t4 = time.perf_counter()
        for key, dt in zip(keys, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            best[key] = min(best[key], dt)
    best["measures_per_simulate"] = best["measures_s"] / best["simulate_s"]
    best["psd_per_simulate"] = best["psd_s"] / best["simulate_s"]
    return best


def scipy_baseline(road, simulated_s: float) -> dict[str, float]:
    """Plain-Python RHS under solve_ivp(RK45, max_step=dt), per simulated second."""
    from reference_model import reference_simulate

    from truckride_sweep.model.vehicle import get_preset

    truck = get_preset()
    x = np.arange(road.n_points) * road.spacing_m
    t_eval = np.arange(0.0, simulated_s + 1e-12, CASE["dt_s"])
    exc = {k: v for k, v in CASE.items() if k not in ("speed_kmh", "dt_s")}
    t0 = time.perf_counter()
    out = reference_simulate(truck.thesis_parameters(), x, np.asarray(road.elevation_m),
                             CASE["speed_kmh"], t_eval, method="RK45", rtol=1e-3, atol=1e-6,
                             max_step=CASE["dt_s"], split_at_vertices=False, taper_m=20.0,
                             **exc)
    wall = time.perf_counter() - t0
    return {"simulated_s": simulated_s, "wall_s": wall, "wall_per_simulated_s": wall / simulated_s,
            "rhs_evaluations": int(out["n_rhs_evaluations"])}


def write_figures(fig: dict, out_dir: Path, kind: str) -> Path:
    """Write a benchmark's figures as ``<out_dir>/<kind>-<host>-<date>.json`` and say where."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{kind}-{platform.node()}-{time.strftime('%Y%m%d-%H%M%S')}.json"
    path.write_text(json.dumps(fig, indent=2))
    print(f"written {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")
    return path


def against_release(fig: dict, road, duration: float, repeats_kernel: int,
                    quick: bool) -> None:
    """The release kernel's cost and factor, the specialised kernels, and today's kernels
    timed in turn with the release kernel, into `fig`: one release process for all of it (it
    starts and compiles in about 10 s), whose context pins this process to one core
    (`release_baseline.ReleaseKernel`)."""
    with ReleaseKernel(road, CASE, duration) as rel:
        fig["release"] = release_cost(rel, repeats_kernel)
        # The specialised kernels compile in a fresh folder: their first call is their compile.
        kernel_dir = tempfile.mkdtemp(prefix="bench-kernels-")
        os.environ["TRUCKRIDE_KERNEL_CACHE"] = kernel_dir
        special = {
            "thesis_footprint_bare": kernel_args(road, "footprint", duration, "bare"),
            "thesis_footprint_measures": kernel_args(road, "footprint", duration, "measures"),
            "thesis_point_bare": kernel_args(road, "point", duration, "bare"),
            "thesis_point_measures": kernel_args(road, "point", duration, "measures"),
        }
        if not quick:  # four or five sets with the search inlined: 40 s compiles, not for CI
            special["5axle_footprint_measures"] = kernel_args(road, "footprint", duration,
                                                              "measures", vehicle=VEHICLES[1])
            special["3d_footprint_driver"] = roll_args("3d", "footprint", duration, "thesis-truck")
        fig["specialised"] = {name: specialised_cost(a, sp, repeats_kernel)
                              for name, (a, sp) in special.items()}
        fig["specialised_measures_cost"] = {
            kind: specialised_measures_cost(special[f"thesis_{kind}_bare"][0],
                                            special[f"thesis_{kind}_measures"][0],
                                            repeats_kernel)
            for kind in ("footprint", "point")}
        from truckride_sweep.model import kernel as general_kernel
        from truckride_sweep.model import specialise

        paired = {}
        general_only = {"5axle_footprint_measures": kernel_args(road, "footprint", duration,
                                                                "measures", vehicle=VEHICLES[1]),
                        "3d_footprint_driver": roll_args("3d", "footprint", duration,
                                                         "thesis-truck")}
        for label, key in (("thesis", "thesis_footprint_measures"),
                           ("5axle", "5axle_footprint_measures"),
                           ("3d", "3d_footprint_driver")):
            a, sp = special[key] if key in special else general_only[key]
            paired[f"{label} general"] = (general_kernel.integrate, a, sp.n_steps)
            if key in special:
                fast = specialise.specialised_integrate(specialise.structure_of_call(a))
                paired[f"{label} specialised"] = (fast, a, sp.n_steps)
        fig["paired_release"] = paired_release(rel, repeats_kernel, paired)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short version for CI")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ns = ap.parse_args(argv)

    from truckride_sweep import __version__
    from truckride_sweep.roads.shipped import load_road

    road = load_road("medium")
    # 25 s: the five-axle vehicle needs its own length of road after 28 s at 80 km/h on medium
    duration = 10.0 if ns.quick else 25.0
    repeats = 3 if ns.quick else 7
    fig: dict = {
        "benchmark": "kernel",
        "version": __version__,
        "host": platform.node(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "quick": ns.quick,
        "case": {**CASE, "road": "medium", "spacing_m": road.spacing_m, "duration_s": duration},
    }
    fig.update(compile_times())
    repeats_kernel = 5 if ns.quick else 41
    fig["footprint"] = kernel_cost(road, "footprint", duration, repeats_kernel)
    fig["point"] = kernel_cost(road, "point", duration, repeats_kernel)
    fig["footprint_5axle"] = kernel_cost(road, "footprint", duration, repeats_kernel,
                                         vehicle=VEHICLES[1])
    fig["footprint_3d"] = roll_cost(duration, repeats_kernel)
    against_release(fig, road, duration, repeats_kernel, ns.quick)
    fig["job"] = simulate_cost(road, duration, repeats)
    fig["scipy_rk45"] = scipy_baseline(road, 0.25 if ns.quick else 1.0)
    fp_m = fig["footprint"]["measures"]
    kernel_per_sim_s = fp_m["wall_s"] / (fp_m["n_steps"] * CASE["dt_s"])
    fig["speedup_vs_scipy"] = fig["scipy_rk45"]["wall_per_simulated_s"] / kernel_per_sim_s

    fp, pt, sc = fig["footprint"], fig["point"], fig["scipy_rk45"]
    rows = [
        ("compile, first run (s)", f"{fig['compile_first_run_s']:.2f}", ""),
        ("compile, cached (s)", f"{fig['compile_cached_s']:.2f}", ""),
    ]
    for name, label in (("bare", "bare kernel"), ("measures", "with measures"),
                        ("driver", "with measures + driver")):
        rows.append((f"{label}, us / RK4 step", f"{fp[name]['us_per_step']:.3f}",
                     f"{pt[name]['us_per_step']:.3f}"))
    for name in ("measures", "driver"):
        rows.append((f"  {name}: cost vs bare (median)",
                     f"{fp[name]['overhead_vs_bare_median']:+.1%}",
                     f"{pt[name]['overhead_vs_bare_median']:+.1%}"))
    f5 = fig["footprint_5axle"]
    for name, label in (("bare", "5-axle bare kernel"), ("measures", "5-axle with measures")):
        rows.append((f"{label}, us / RK4 step", f"{f5[name]['us_per_step']:.3f}", ""))
    rows.append(("2-axle 3-D with measures, us / RK4 step",
                 f"{fig['footprint_3d']['us_per_step']:.3f}", "two tracks"))
    rel = fig["release"]
    if "unavailable" in rel:
        rows.append(("release kernel", "-", rel["unavailable"][:24]))
    else:
        factor = rel["footprint"]["machine_factor"]
        rows += [
            (f"release kernel ({rel['commit'][:7]}), us / RK4 step",
             f"{rel['footprint']['us_per_step']:.3f}", f"{rel['point']['us_per_step']:.3f}"),
            ("  machine factor vs reference machine", f"{factor:.2f}x",
             f"{rel['point']['machine_factor']:.2f}x"),
            ("thesis truck bare / release kernel",
             f"{fp['bare']['us_per_step'] / rel['footprint']['us_per_step']:.2f}x",
             f"{pt['bare']['us_per_step'] / rel['point']['us_per_step']:.2f}x"),
            ("thesis truck measures / release kernel",
             f"{fp['measures']['us_per_step'] / rel['footprint']['us_per_step']:.2f}x",
             "target <= 1.10x"),
        ]
        for key, got in (("tractor-semitrailer-5axle", f5["measures"]["us_per_step"]),
                         ("3d-2axle", fig["footprint_3d"]["us_per_step"])):
            target = TARGETS_US[key] * factor
            rows.append((f"  {key}: target here (us)", f"{target:.3f}",
                         f"got {got:.3f} ({got / target:.2f}x)"))
    sp = fig["specialised"]
    rows.append(("specialised kernel (model/specialise.py)", "us / step",
                 "vs general, compile"))
    for name, label in (("thesis_footprint_bare", "  thesis foot-print, bare"),
                        ("thesis_footprint_measures", "  thesis foot-print, measures"),
                        ("thesis_point_bare", "  thesis point, bare"),
                        ("thesis_point_measures", "  thesis point, measures"),
                        ("5axle_footprint_measures", "  5-axle foot-print, measures"),
                        ("3d_footprint_driver", "  2-axle 3-D, measures + driver")):
        if name in sp:
            r = sp[name]
            rows.append((label, f"{r['us_per_step']:.3f}",
                         f"{r['ratio_vs_general_median']:.2f}x, {r['compile_s']:.0f} s"))
    for kind in ("footprint", "point"):
        b, m = sp[f"thesis_{kind}_bare"], sp[f"thesis_{kind}_measures"]
        rows.append((f"  measures: cost vs bare, {kind}",
                     f"{fig['specialised_measures_cost'][kind]:+.1%}",
                     f"  median; best of each {m['us_per_step'] / b['us_per_step'] - 1.0:+.1%}"))
    # the specialised kernels against the targets: in the paired rows below
    pr = fig["paired_release"]
    if "unavailable" not in pr:
        rows.append(("against the release kernel, in turn", "median / best",
                     f"target (release {pr['release_us_per_step_best']:.3f} us)"))
        for name, r in pr.items():
            if isinstance(r, dict):
                rows.append((f"  {name}, with measures",
                             f"{r['ratio_median']:.2f} / {r['ratio_of_best']:.2f}x",
                             f"<= {r['target_ratio']:.2f}x ({r['us_per_step_best']:.3f} us)"))
    rows += [
        ("RK4 steps / s / core, with measures", f"{fp_m['steps_per_s']:.3e}",
         f"{pt['measures']['steps_per_s']:.3e}"),
        ("simulated s / wall s, with measures", f"{fp_m['simulated_s_per_wall_s']:.0f}",
         f"{pt['measures']['simulated_s_per_wall_s']:.0f}"),
        (f"one {duration:g}+3 s job, simulate, no records (ms)",
         f"{fig['job']['simulate_no_record_s'] * 1e3:.1f}", ""),
        ("  simulate, with records (ms)", f"{fig['job']['simulate_s'] * 1e3:.1f}", ""),
        ("  its measures (ms)", f"{fig['job']['measures_s'] * 1e3:.3f}",
         f"{fig['job']['measures_per_simulate']:.1%} of simulate"),
        ("  its PSDs, if asked (ms)", f"{fig['job']['psd_s'] * 1e3:.2f}",
         f"{fig['job']['psd_per_simulate']:.0%} of simulate"),
        ("scipy RK45 wall s / simulated s", f"{sc['wall_per_simulated_s']:.2f}",
         f"({sc['rhs_evaluations']} RHS calls for {sc['simulated_s']} s)"),
        ("kernel wall s / simulated s", f"{kernel_per_sim_s:.2e}", ""),
        ("speed-up vs scipy RK45", f"{fig['speedup_vs_scipy']:.0f}x", ""),
    ]
    print(f"kernel benchmark: thesis truck, 80 km/h, medium road (0.05 m), dt 1 ms, unbalance + "
          f"run-out on both axles; {fig['cores']} cores ({fig['cpu']}), best of {repeats}")
    print(f"{'figure':<44}{'foot-print':>14}{'point / note':>24}")
    for name, a, b in rows:
        print(f"{name:<44}{a:>14}{b:>24}")
    write_figures(fig, ns.out, "kernel")
    return fig


if __name__ == "__main__":
    main()

"""Kernel cost per RK4 step of the 3-D (roll) model beside the pitch plane (issue 15).

The thesis truck in the pitch plane on `medium` and in 3-D (its preset's roll data, four tire
sets on the two tracks of `medium-2t`), 80 km/h, dt 1 ms, unbalance and run-out as in
bench_kernel.py (per axle, so each wheel gets half the unbalance in 3-D), the streamed
measures with a driver offset, nothing recorded: the call `simulate` makes. Best of
`--repeats` runs, in thread CPU time. The machine is shared: the figures are indicative.

    python benchmarks/bench_roll.py [--duration 20] [--repeats 5] [--vehicle NAME --road NAME]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from truckride_sweep.model.kernel import ARGS

EXCITATIONS = dict(me_axle1_kgm=0.4, me_axle2_kgm=0.8, unbalance_phase_axle2_deg=45.0,
                   runout_axle1_m=1e-3, runout_axle2_m=2e-3, runout_phase_axle2_deg=30.0)


def kernel_args(plane: str, tire_model: str, duration_s: float, vehicle: str,
                road_name: str | None = None):
    """`kernel.integrate` arguments of one job, as `simulate` builds them."""
    from truckride_sweep.model.assembly import model_of
    from truckride_sweep.model.excitations import (
        pack_axle_excitations,
        pack_wheel_excitations,
        resolve_excitations,
        resolve_wheel_excitations,
    )
    from truckride_sweep.model.simulate import (
        _prepared_road,
        kernel_call,
        prepared_tracks,
        validate_run,
    )
    from truckride_sweep.model.vehicle import get_preset
    from truckride_sweep.roads.shipped import load_road

    truck = get_preset(vehicle).with_plane(plane)
    road = load_road(road_name or ("medium-2t" if plane == "3d" else "medium"))
    span = validate_run(truck, road, speed_kmh=80.0, dt_s=1e-3, duration_s=duration_s,
                        run_in_s=3.0)
    if plane == "3d":
        z, aux = prepared_tracks(road, model_of(truck).track_offsets_m, 20.0,
                                 truck.wheel_radius_m)
        exc = resolve_wheel_excitations(EXCITATIONS, truck.n_axles, truck.two_axle)
        ax = pack_wheel_excitations(model_of(truck).tire_sets, exc, span.speed_ms)
    else:
        z, aux = _prepared_road(road.elevation_m, road.spacing_m, 20.0, truck.wheel_radius_m)
        exc = resolve_excitations(EXCITATIONS, truck.n_axles, truck.two_axle)
        ax = pack_axle_excitations(np.array([a.tire.radius_m for a in truck.axles]), exc,
                                   span.speed_ms)
    call = kernel_call(truck, z, road.spacing_m, aux, span, ax, tire_model, 3.0, 0)
    return call.args, span


#: Index of the stream accumulator in the kernel's arguments (bench_kernel and bench_sweep
#: use it too).
ACC_ARG = ARGS.index("acc")


def cpu_s(fn, args, fresh) -> float:
    """Seconds of this thread's CPU time of one call ``fn(*args)`` of a kernel, its stream
    accumulator first reset to `fresh` (the kernel runs in this thread, single-threaded: on a
    shared machine, time spent descheduled does not count)."""
    args[ACC_ARG][:] = fresh
    t0 = time.thread_time()
    fn(*args)
    return time.thread_time() - t0


def best_us_per_step(args, span, repeats: int) -> float:
    """Best of `repeats` calls of `kernel.integrate(*args)` (each with a fresh stream
    accumulator, `cpu_s`), in microseconds of CPU time per RK4 step."""
    from truckride_sweep.model import kernel

    acc = args[ACC_ARG].copy()
    kernel.integrate(*args)  # compile / load from cache
    best = min(cpu_s(kernel.integrate, args, acc) for _ in range(repeats))
    return best / span.n_steps * 1e6


def main() -> None:

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--vehicle", default="thesis-truck")
    ap.add_argument("--road", default=None,
                    help="one road for both planes (default medium, medium-2t in 3-D); a "
                         "single-track road gives identical tracks (same contact cost)")
    a = ap.parse_args()
    out = {}
    for plane in ("pitch", "3d"):
        for tire in ("footprint", "point"):
            args, span = kernel_args(plane, tire, a.duration, a.vehicle, a.road)
            out[f"{plane}/{tire}"] = {"n_steps": span.n_steps,
                                      "us_per_step": best_us_per_step(args, span, a.repeats)}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

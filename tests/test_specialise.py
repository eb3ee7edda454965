"""The kernels specialised to a vehicle structure (truckride_sweep/model/specialise.py) against
the general kernel: the same floating-point operations in the same order, so every recorded
channel and every streamed measure must be equal bit for bit (tolerance: none), on every law,
group type, tire model and plane; and the sweep's choice between them.

The specialised kernels compile here from nothing (the session's kernel folder is a fresh
temporary one, tests/conftest.py): 10-30 s each, so the structures below are chosen to cover
every code path once (inlined and called contact searches, one-entry and chunked rows, every
element law, gas states and pipes, seat, roll, bare and streamed layouts) rather than every
preset twice.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from conftest import REPO
from test_kernel import _rechunked
from typer.testing import CliRunner

from truckride_sweep.cli import app
from truckride_sweep.measures.stream import stream_layout
from truckride_sweep.model import kernel, specialise
from truckride_sweep.model.assembly import kernel_tables_of
from truckride_sweep.model.contact import road_tables
from truckride_sweep.model.excitations import pack_axle_excitations, resolve_excitations
from truckride_sweep.model.simulate import prepare_road, simulate
from truckride_sweep.model.vehicle import get_preset, load_vehicle, read_vehicle_file
from truckride_sweep.roads.shipped import load_road
from truckride_sweep.sweep.execute import assign_kernels
from truckride_sweep.sweep.plan import make_plan
from truckride_sweep.sweep.spec import parse_spec

DATA = REPO / "tests" / "data" / "vehicles"
BARE = stream_layout((), (), 1000.0)
#: A road with a track under every wheel of the wider vehicles (sweeps/tractor-semitrailer-3d).
MULTI_TRACK = REPO / "sweeps" / "tractor-semitrailer-3d" / "medium-mt.parquet"

#: Excitations on every axle (the pitch-plane names) and, in 3-D, different per wheel with a
#: couple, so that every excitation path of the kernels is exercised.
PITCH_EXC = {"me_axle1_kgm": 0.4, "me_axle2_kgm": 0.8, "unbalance_phase_axle2_deg": 45.0,
             "runout_axle1_m": 1e-3, "runout_axle2_m": 2e-3, "runout_phase_axle2_deg": 30.0}
WHEEL_EXC = {"me_axle1_left_kgm": 0.3, "me_axle1_right_kgm": 0.1,
             "unbalance_phase_axle1_right_deg": 120.0, "me_axle2_kgm": 0.8,
             "unbalance_phase_axle2_deg": 45.0, "runout_axle1_m": 1e-3,
             "runout_axle2_right_m": 1.5e-3, "couple_axle2_left_kgm2": 0.05}

#: (vehicle, plane, tire model, road): what each case covers.
CASES = {
    # foot-print search inlined (two sets), one-entry tire rows, linear elements
    "thesis-footprint": ("thesis-truck", "pitch", "footprint", "medium"),
    # point tire
    "thesis-point": ("thesis-truck", "pitch", "point", "rough"),
    # roll, two tracks, four sets, per-wheel excitations and a couple
    "3d-footprint": (DATA / "two-axle-3d.toml", "3d", "footprint", "medium-2t"),
    # five sets, the contact search called (see the test); progressive springs, fifth wheel,
    # interconnected air tridem (gas states and pipes)
    "semitrailer-footprint": (DATA / "tractor-semitrailer-5axle.toml", "pitch", "footprint",
                              "medium"),
    # leaf springs with friction, walking beam, four-spring rocker, linked air, a seat; roll
    # with ten sets
    "leaf-point": (DATA / "rigid-3axle-leaf.toml", "pitch", "point", "medium"),
    "walking-beam-point": (DATA / "rigid-3axle-walking-beam-spring.toml", "pitch", "point",
                           "medium"),
    "four-spring-point": (DATA / "rigid-3axle-four-spring.toml", "pitch", "point", "medium"),
    "air-linked-3d-point": (DATA / "rigid-3axle-air-linked.toml", "3d", "point", MULTI_TRACK),
    "seat-point": (DATA / "thesis-truck-seat.toml", "pitch", "point", "medium"),
    "semitrailer-3d-point": (DATA / "tractor-semitrailer-5axle.toml", "3d", "point",
                             MULTI_TRACK),
}


def _vehicle(source, plane):
    v = get_preset(source) if isinstance(source, str) else read_vehicle_file(source)
    return v.with_plane(plane)


def _run(case: str, variant: str):
    source, plane, tire, road = CASES[case]
    v = _vehicle(source, plane)
    exc = WHEEL_EXC if plane == "3d" else PITCH_EXC
    return simulate(v, road, speed_kmh=80.0, duration_s=1.5, run_in_s=0.5, tire_model=tire,
                    driver_offset_m=2.5, kernel_variant=variant, **exc)


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_specialised_kernel_equals_the_general_kernel_bit_for_bit(case, monkeypatch, request):
    """Every recorded channel and every measure of a 2 s run (2,000 RK4 steps with unbalance
    and run-out on every axle) is the general kernel's exactly.

    The four foot-print sets of the 3-D case and the semitrailer's five call the contact
    search here instead of inlining it (the thesis case inlines its two; the generated code
    differs only in that name), which saves 60 s of compiling."""
    if case in ("3d-footprint", "semitrailer-footprint"):
        monkeypatch.setattr(specialise, "INLINE_MAX_SETS", 2)
        specialise.structure_for.cache_clear()
        # no structure of this limit outlives the test (the cache would keep it)
        request.addfinalizer(specialise.structure_for.cache_clear)
        assert not specialise.structure_for(_vehicle(*CASES[case][:2]), "footprint")[-1]
    general = _run(case, "general")
    special = _run(case, "specialised")
    for name in ("forces_n", "wheel_forces_n", "sin_alpha", "acc_q", "states"):
        a, b = getattr(general, name), getattr(special, name)
        assert a.shape == b.shape and np.array_equal(a, b), name
    assert general.weighted.keys() == special.weighted.keys()
    for name, w in general.weighted.items():
        assert np.array_equal(w, special.weighted[name]), name
    mg, ms = general.measures(), special.measures()
    assert mg.keys() == ms.keys()
    for name, value in mg.items():
        assert value == ms[name] or (np.isnan(value) and np.isnan(ms[name])), name
    # the run did something: the axle forces (static loads 20-100 kN, DLC about 0.1 on these
    # roads, so a spread of kN) vary by far more than a floor of 100 N that only a run
    # frozen at its static state would not pass
    assert np.ptp(general.forces_n) > 100.0


@pytest.mark.parametrize("case", list(CASES))
def test_integrate_of_loads_the_structure_of_the_call(case, monkeypatch):
    """The structure `integrate_of` loads (the vehicle's cached part, `structure_for`, plus
    the call's stream part, cached by the stream arrays' contents) is the one
    `structure_of_call` reads from the call's own arrays, for every case with a driver offset,
    without one (another stream layout) and with another (another mix): the cache must not
    answer for another stream. The kernel run is the general one: nothing is compiled."""
    seen = []

    def fake_load(structure):
        def run(*args):
            seen.append(structure == specialise.structure_of_call(args))
            return kernel.integrate(*args)
        return run

    monkeypatch.setattr(specialise, "_load", fake_load)
    specialise.structure_for.cache_clear()
    source, plane, tire, road = CASES[case]
    v = _vehicle(source, plane)
    exc = WHEEL_EXC if plane == "3d" else PITCH_EXC
    for offset in (2.5, None, 1.0):
        simulate(v, road, speed_kmh=80.0, duration_s=0.1, run_in_s=0.1, tire_model=tire,
                 driver_offset_m=offset, kernel_variant="specialised", record=False, **exc)
    assert seen == [True, True, True]


@pytest.mark.slow
def test_long_rows_through_the_chunk_tables_in_a_specialised_kernel():
    """Rows spread over more than two chunks (read through the chunk tables in both kernels,
    test_kernel's re-chunked tables): the specialised kernel of that structure equals the
    general kernel on the same tables bit for bit."""
    truck = get_preset("thesis-truck")
    tab = _rechunked(kernel_tables_of(truck))
    road = load_road("rough")
    z = prepare_road(road.elevation_m, road.spacing_m, 20.0)
    aux = road_tables(z, truck.wheel_radius_m, road.spacing_m)
    # read-only as `simulate` hands them over: the general kernel's compiled signature
    z.setflags(write=False)
    aux.setflags(write=False)
    exc = resolve_excitations(PITCH_EXC, truck.n_axles, truck.two_axle)
    speed_ms = 80.0 / 3.6
    ax = pack_axle_excitations(np.array([a.tire.radius_m for a in truck.axles]), exc, speed_ms)
    args = [z, road.spacing_m, aux, tab.n_dof, *tab.arrays(), ax, speed_ms, 25.0, 1e-3, 2000,
            1, kernel.TIRE_POINT, tab.initial_state(), np.full(tab.ts_i.shape[0], np.inf),
            np.full(tab.el_i.shape[0], np.inf), tab.groups, BARE.new_accumulator(), BARE.lay,
            BARE.coef, np.zeros(0), 0]
    structure = specialise.structure_of_call(tuple(args))
    # the structure reads the long rows' values from the chunk table
    assert "cv[" in specialise.rhs_source(structure)
    rec_g = kernel.integrate(*args)[0]
    args[kernel.ARGS.index("acc")] = BARE.new_accumulator()
    rec_s, status, step, _i, _v = specialise.specialised_integrate(structure)(*args)
    assert (status, step) == (kernel.STATUS_OK, 2000)
    assert np.array_equal(rec_g, rec_s)


def test_structure_follows_the_laws_not_the_values():
    """A stiffer spring is the same structure (one compiled kernel serves a sweep over it);
    friction switched off changes the law, so the structure and its module differ."""
    base = read_vehicle_file(DATA / "rigid-3axle-leaf.toml")
    s0 = specialise.structure_for(base, "footprint")
    stiffer = load_vehicle(str(DATA / "rigid-3axle-leaf.toml"), **{"axle1.suspension.k_npm": 4.0e5})
    assert stiffer != base
    assert specialise.structure_for(stiffer, "footprint") == s0
    assert specialise.structure_for(base, "point") != s0
    assert specialise.module_path(specialise.structure_for(base, "point")) != \
        specialise.module_path(s0)
    # the stream layout is part of the whole structure
    bare = s0 + (((0, 0, 0, 0), (), ()),)
    assert "LAY = (0, 0, 0, 0)" in specialise.module_source(bare)


def test_generated_module_is_the_same_in_another_process():
    """The generated source of a structure does not depend on the process (string hashing is
    salted per process, so an iteration over a set or dict of names could reorder it): every
    sweep worker and every later run then finds the same module and its compiled cache."""
    code = (
        "import hashlib, sys\n"
        "from truckride_sweep.model import specialise\n"
        "from truckride_sweep.model.vehicle import read_vehicle_file\n"
        "s = specialise.structure_for(read_vehicle_file(sys.argv[1]), 'footprint')\n"
        "s = s + (((0, 0, 0, 0), (), ()),)\n"
        "print(hashlib.sha256(specialise.module_source(s).encode()).hexdigest())\n")
    source = DATA / "tractor-semitrailer-5axle.toml"
    here = specialise.structure_for(read_vehicle_file(source), "footprint")
    want = hashlib.sha256(specialise.module_source(here + (((0, 0, 0, 0), (), ()),))
                          .encode()).hexdigest()
    for seed in ("1", "2"):
        out = subprocess.run([sys.executable, "-c", code, str(source)], capture_output=True,
                             text=True, check=True,
                             env={**os.environ, "PYTHONHASHSEED": seed}).stdout.strip()
        assert out == want


def _plan(tmp_path, n: int = 2, vehicle: str = "thesis-truck"):
    phases = ", ".join(str(30.0 * i) for i in range(n))
    text = f"""
name = "spec-{n}"
[vehicle]
preset = "{vehicle}"
[simulation]
duration_s = 1.0
run_in_s = 0.5
tire_model = "point"
[grid]
speed_kmh = 80
road = "medium"
me_r_kgm = 0.5
unbalance_phase_r_deg = [{phases}]
"""
    (tmp_path / "s.toml").write_text(text)
    return make_plan(parse_spec(text, source=str(tmp_path / "s.toml"), base_dir=tmp_path))


def test_auto_specialises_what_pays_and_what_is_compiled(tmp_path, monkeypatch):
    """``auto``: a structure is specialised when its jobs take at least `min_steps` RK4 steps
    or its kernel was compiled here before; ``general`` never; ``specialised`` always."""
    monkeypatch.setenv(specialise.CACHE_ENV, str(tmp_path / "kernels"))
    plan = _plan(tmp_path, 3)
    jobs = plan.job_dicts()
    steps = sum(j["simulated_s"] / j["dt_s"] for j in jobs)
    out, todo = assign_kernels(jobs, plan.roads, "auto", min_steps=steps + 1)
    assert not any("kernel_variant" in j for j in out) and todo == []
    out, todo = assign_kernels(jobs, plan.roads, "auto", min_steps=steps)
    assert all(j["kernel_variant"] == "specialised" for j in out)
    assert len(todo) == 1  # one structure, compiled once
    structure = todo[0][0]
    assert not specialise.is_compiled(structure)
    specialise.mark_compiled(structure)
    assert specialise.is_compiled(structure)
    out, todo = assign_kernels(jobs, plan.roads, "auto", min_steps=steps + 1)
    assert all(j["kernel_variant"] == "specialised" for j in out) and todo == []
    out, _ = assign_kernels(jobs, plan.roads, "general", min_steps=0)
    assert out == jobs
    # the job ids do not depend on the kernel
    assert [j["job_id"] for j in out] == [j["job_id"] for j in jobs]


@pytest.mark.slow
def test_sweep_on_either_kernel_writes_the_same_table(tmp_path):
    """`sweep run --kernel specialised` and `--kernel general` write equal metrics (every
    column, every row); the run records which kernel it ran; a wrong choice is exit 2."""
    _plan(tmp_path, 2)  # writes the spec
    runner = CliRunner()
    tables = {}
    for variant in ("general", "specialised"):
        out = tmp_path / variant
        res = runner.invoke(app, ["run", str(tmp_path / "s.toml"), "--out", str(out), "-j", "1",
                                  "--no-progress", "--kernel", variant])
        assert res.exit_code == 0, res.output
        tables[variant] = pd.read_parquet(out / "metrics.parquet")
        meta = json.loads(pq.read_schema(out / "metrics.parquet").metadata[b"truckride_sweep"])
        assert meta["timings"]["kernel"] == variant
        assert meta["timings"]["jobs_on_specialised_kernels"] == (
            2 if variant == "specialised" else 0)
    pd.testing.assert_frame_equal(tables["general"], tables["specialised"])
    res = runner.invoke(app, ["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "x"),
                              "--kernel", "fast"])
    assert res.exit_code == 2
    assert "kernel" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "x").exists()


def test_unwritable_kernel_folder_is_one_sentence_and_writes_no_results(tmp_path, monkeypatch):
    """A kernel folder that cannot be made (a file in the way): `sweep run --kernel
    specialised` says so in one sentence naming the folder and the fix, exits 2, and leaves no
    results folder behind (the kernels are prepared before anything is written)."""
    _plan(tmp_path, 2)
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    monkeypatch.setenv(specialise.CACHE_ENV, str(blocker / "kernels"))
    specialise._load.cache_clear()  # not the kernel an earlier test loaded from elsewhere
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(tmp_path / "s.toml"), "--out", str(out),
                                   "-j", "1", "--no-progress", "--kernel", "specialised"])
    assert res.exit_code == 2, res.output
    assert "cannot write the specialised kernel" in res.output
    assert specialise.CACHE_ENV in res.output and "Traceback" not in res.output
    assert not out.exists(), sorted(p.name for p in out.iterdir())


def test_module_name_follows_the_sources(monkeypatch):
    """A changed generator or source gives the structure another module (numba's cache checks
    only the generated file's time stamp, so a stale kernel must never share a name)."""
    structure = specialise.structure_for(get_preset("thesis-truck"), "point")
    before = specialise.module_path(structure)
    monkeypatch.setattr(specialise, "_GENERATOR_VERSION", specialise._GENERATOR_VERSION + 1)
    specialise._code_stamp.cache_clear()
    try:
        assert specialise.module_path(structure) != before
    finally:
        monkeypatch.undo()
        specialise._code_stamp.cache_clear()
    assert specialise.module_path(structure) == before

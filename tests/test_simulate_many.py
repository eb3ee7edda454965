"""`simulate_many` and the sweep's phased batches (`execute.batch_tables`, `phase_chunks`): the
same numbers as one `simulate` call per run, bit for bit, and each run's failure in its place.

The reference here is `simulate` itself, run one call at a time: the phases only reorder the
Python around the kernel calls, so any difference at all (tolerance: none) is a bug.
"""

from __future__ import annotations

import inspect
import warnings

import numpy as np
import pytest

from truckride_sweep.core.errors import InputError, SimulationError
from truckride_sweep.model.simulate import finish_run, prepare_run, simulate, simulate_many
from truckride_sweep.model.vehicle import get_preset
from truckride_sweep.roads.profile import RoadProfile
from truckride_sweep.roads.shipped import load_road
from truckride_sweep.sweep.execute import PHASE_STEPS, batch_tables, job_tables, phase_chunks
from truckride_sweep.sweep.plan import make_plan
from truckride_sweep.sweep.spec import parse_spec

SHORT = dict(duration_s=1.0, run_in_s=0.5)


def spiked_road() -> RoadProfile:
    """The shipped smooth road with one sample raised by 1000 m at x = 40 m (the kernel stops
    there: tests/test_bounds.py)."""
    base = load_road("smooth")
    z = np.array(base.elevation_m)
    z[800] += 1000.0
    return RoadProfile("spiked", base.spacing_m, z)


def runs() -> list[dict]:
    return [
        dict(road="smooth", speed_kmh=60.0, record=False, **SHORT),
        dict(road="medium", speed_kmh=80.0, tire_model="point", me_r_kgm=0.8,
             runout_r_m=2e-3, **SHORT),
        dict(road="smooth", speed_kmh=-5.0, **SHORT),  # InputError before anything runs
        dict(vehicle=get_preset("rigid-3axle"), road="rough", speed_kmh=90.0, record=False,
             driver_offset_m=1.2, **SHORT),
        dict(road=spiked_road(), speed_kmh=80.0, record=False, **SHORT),  # SimulationError
        dict(road="medium", speed_kmh=70.0, record=False, **SHORT),
    ]


def same(a: dict, b: dict) -> bool:
    """The same keys and values, a NaN equal to a NaN (no tolerance)."""
    def eq(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and x != x and y != y)
    return a.keys() == b.keys() and all(eq(a[k], b[k]) for k in a)


def outcome(fn):
    try:
        return fn()
    except (InputError, SimulationError) as exc:
        return exc


def test_simulate_many_gives_simulate_s_results_and_errors_in_place():
    """Each run's measures (every float equal), recorded channels (array_equal) and parameter
    columns as `simulate` gives them; a run's InputError or SimulationError, with the same
    message, in its place while the others run."""
    many = simulate_many(runs())
    assert len(many) == len(runs())
    for kwargs, got in zip(runs(), many, strict=True):
        one = outcome(lambda kwargs=kwargs: simulate(**kwargs))
        if isinstance(one, Exception):
            assert type(got) is type(one) and str(got) == str(one)
            continue
        assert same(got.measures(), one.measures())
        assert got.params == one.params and got.recorded == one.recorded
        if one.recorded:
            assert np.array_equal(got.forces_n, one.forces_n)
            assert np.array_equal(got.states, one.states)
            for name, w in one.weighted.items():
                assert np.array_equal(got.weighted[name], w)
    assert isinstance(many[2], InputError) and isinstance(many[4], SimulationError)
    assert "above the front wheel centre" in str(many[4])


def test_ctrl_c_during_a_kernel_stops_every_run(monkeypatch):
    """A KeyboardInterrupt inside a kernel comes out of numba's dispatcher as a SystemError
    caused by it: `simulate_many` raises the KeyboardInterrupt (later kernels do not run)
    instead of returning it in the run's place; an ordinary SystemError is returned in its
    place."""
    from truckride_sweep.model import simulate as simulate_module

    calls = []

    def kernel_of(interrupt):
        def run(*args):
            calls.append(interrupt)
            if not interrupt:
                raise SystemError("bad")
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt as exc:
                raise SystemError("returned a result with an exception set") from exc
        return run

    kwargs = dict(road="smooth", speed_kmh=60.0, record=False, **SHORT)
    monkeypatch.setattr(simulate_module, "integrate_of", lambda *a: kernel_of(False))
    out = simulate_many([kwargs, kwargs])
    assert [type(r) for r in out] == [SystemError, SystemError] and calls == [False, False]
    calls.clear()
    monkeypatch.setattr(simulate_module, "integrate_of", lambda *a: kernel_of(True))
    with pytest.raises(KeyboardInterrupt):
        simulate_many([kwargs, kwargs])
    assert calls == [True]


def test_a_prepared_run_is_the_run_of_simulate():
    """`finish_run(prepare_run(...))` is `simulate` (which is that); preparing checks the
    input and runs nothing (the accumulator is untouched until the kernel runs), and a
    prepared run runs once."""
    kwargs = dict(road="medium", speed_kmh=85.0, record=False, me_f_kgm=0.3, **SHORT)
    run = prepare_run(**kwargs)
    before = run.call.acc.copy()
    assert np.array_equal(run.call.acc, before)
    assert finish_run(run).measures() == simulate(**kwargs).measures()
    assert not np.array_equal(run.call.acc, before)
    with pytest.raises(InputError, match="has run already"):
        finish_run(run)  # a second kernel run would add to the first's sums
    with pytest.raises(InputError, match="taper_m"):
        prepare_run(road="smooth", speed_kmh=80.0, taper_m=1e6)


def test_prepare_run_takes_exactly_simulate_s_parameters():
    """The two signatures are written out twice (simulate's is its documentation): the same
    names, kinds and defaults, so that `simulate_many` runs what `simulate` would."""
    a = inspect.signature(prepare_run).parameters
    b = inspect.signature(simulate).parameters
    assert list(a) == list(b)
    assert [(p.kind, p.default) for p in a.values()] == [(p.kind, p.default) for p in b.values()]


def test_warnings_point_at_the_caller_of_simulate():
    """A warning raised while a run is prepared (a 3-D run on a single-track road) names the
    line that called `simulate`, not the model's own code."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulate(road="smooth", speed_kmh=60.0, plane="3d", record=False, **SHORT)
    assert caught and all(w.filename == __file__ for w in caught)


def test_phase_chunks_group_consecutive_jobs_by_steps():
    """Consecutive groups of at most PHASE_STEPS steps, in order, every job once; a job longer
    than that alone; a job without a known length alone."""
    jobs = [{"job_id": i, "simulated_s": s, "dt_s": 1e-3}
            for i, s in enumerate([33.0] * 10 + [600.0, 1.0, 1.0])]
    jobs.append({"job_id": 13, "dt_s": 1e-3, "simulated_s": None})
    jobs.append({"job_id": 14})
    chunks = list(phase_chunks(jobs))
    assert [j["job_id"] for c in chunks for j in c] == list(range(15))
    per = PHASE_STEPS // 33_000
    assert [len(c) for c in chunks[:2]] == [per, 10 - per]
    assert [j["job_id"] for j in chunks[2]] == [10]  # 600 000 steps: alone
    for c in chunks:
        steps = sum((j.get("simulated_s") or 0.0) / j.get("dt_s", 1.0) for j in c)
        assert len(c) == 1 or steps <= PHASE_STEPS
    assert [j["job_id"] for j in chunks[-1]] == [14]
    assert list(phase_chunks([])) == []
    assert [len(c) for c in phase_chunks(jobs[:3], max_steps=0)] == [1, 1, 1]


def test_batch_tables_are_the_rows_of_single_jobs():
    """The rows, PSDs and failures of a phased batch are those of its jobs run one at a time
    (`job_tables`), a failing job (its road missing) in its place."""
    plan = make_plan(parse_spec("""
        name = "phased"
        [simulation]
        duration_s = 1.0
        run_in_s = 0.5
        [grid]
        speed_kmh = [60, 80, 100]
        road = "smooth"
        me_r_kgm = [0.0, 0.9]
    """))
    jobs = plan.job_dicts()
    jobs[3] = {**jobs[3], "road_sha256": "missing"}
    for psd in (False, True):
        together = batch_tables(jobs, plan.roads, psd=psd)
        alone = [job_tables(j, plan.roads, psd=psd) for j in jobs]
        for (row, p, s, k), (row1, p1, s1) in zip(together, alone, strict=True):
            assert same(row, row1)
            # a job's kernel seconds: a timing of its kernel call, none for a failed job
            assert (k > 0.0) == (row["status"] == "ok") and k >= 0.0
            assert s is None and s1 is None
            assert (p is None) == (p1 is None) and (p is None or p.equals(p1))
        assert together[3][0]["status"] == "failed"
        assert together[3][0]["error"].startswith("KeyError")
        assert [r[0]["status"] for r in together].count("ok") == len(jobs) - 1

"""Sweep specs: parsing, validation errors, grid expansion and stable job ids."""

from __future__ import annotations

import hashlib
import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from truckride_sweep import MODEL_VERSION
from truckride_sweep.core.errors import InputError
from truckride_sweep.model.vehicle import parameter_names
from truckride_sweep.sweep.plan import (
    PARAM_COLUMNS,
    estimate_runtime_s,
    in_group,
    make_plan,
    road_sha256,
)
from truckride_sweep.sweep.spec import load_spec, parse_spec

REPO = Path(__file__).resolve().parents[1]

SMALL = """
name = "small"
[simulation]
duration_s = 2.0
run_in_s = 0.5
[grid]
speed_kmh = [60, 80, 100]
road = "smooth"
runout_f_m = 0.001
[[grid.zip]]
me_f_kgm = [0.0, 0.2, 0.4]
me_r_kgm = [0.0, 0.4, 0.8]
"""


def plan_of(text: str, tmp_path: Path | None = None):
    return make_plan(parse_spec(textwrap.dedent(text), base_dir=tmp_path or REPO))


def test_crossed_and_zipped_axes_expand_to_every_combination():
    """3 speeds x 1 zip group of 3 = 9 jobs, speed-major (spec order), scalars fixed."""
    plan = plan_of(SMALL)
    jobs = plan.jobs
    assert len(jobs) == 9
    assert list(jobs["speed_kmh"]) == [60.0] * 3 + [80.0] * 3 + [100.0] * 3
    assert list(zip(jobs["me_f_kgm"], jobs["me_r_kgm"], strict=True)) == [
        (0.0, 0.0), (0.2, 0.4), (0.4, 0.8)] * 3
    assert (jobs["runout_f_m"] == 0.001).all()
    # axes not given take the simulate() defaults
    assert (jobs["runout_r_m"] == 0.0).all() and (jobs["tire_model"] == "footprint").all()
    assert jobs["job_id"].is_unique
    assert plan.groups["small"]["axes"] == ["speed_kmh", "me_f_kgm", "me_r_kgm"]


def test_two_zip_groups_and_vehicle_axis_cross():
    plan = plan_of("""
        name = "z"
        [simulation]
        duration_s = 1.0
        run_in_s = 0.5
        [grid]
        speed_kmh = 80
        road = "smooth"
        vehicle.k_susp_f_npm = [250e3, 300e3]
        [[grid.zip]]
        me_f_kgm = [0.1, 0.2]
        me_r_kgm = [0.3, 0.4]
        [[grid.zip]]
        runout_f_m = [0.001, 0.002, 0.003]
        runout_r_m = [0.001, 0.002, 0.003]
    """)
    assert len(plan.jobs) == 2 * 2 * 3
    zipped = plan_of("""
        name = "zv"
        [simulation]
        duration_s = 1.0
        [grid]
        speed_kmh = 80
        road = "smooth"
        [[grid.zip]]
        vehicle.k_tire_f_npm = [1000e3, 1200e3]
        me_f_kgm = [0.1, 0.2]
    """)
    assert list(zip(zipped.jobs["vehicle.k_tire_f_npm"], zipped.jobs["me_f_kgm"],
                    strict=True)) == [(1000e3, 0.1), (1200e3, 0.2)]
    assert set(plan.jobs["vehicle.k_susp_f_npm"]) == {250e3, 300e3}
    # every resolved vehicle parameter is a column
    assert all(f"vehicle.{f}" in plan.jobs.columns for f in parameter_names())


def test_job_id_is_the_hash_of_the_canonical_parameters():
    """Rebuild the canonical JSON independently and hash it (the documented id recipe)."""
    plan = plan_of(SMALL)
    row = plan.jobs.iloc[4].to_dict()
    payload = {"model_version": MODEL_VERSION, "road_sha256": row["road_sha256"]}
    for k in PARAM_COLUMNS:
        v = row[k]
        payload[k] = None if isinstance(v, float) and np.isnan(v) else v
    payload.update({f"vehicle.{f}": row[f"vehicle.{f}"] for f in parameter_names()})
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    assert row["job_id"] == hashlib.sha256(text.encode()).hexdigest()[:16]


def test_job_ids_are_stable_and_depend_only_on_parameters():
    a = plan_of(SMALL)
    # same jobs written differently: other name, floats for ints, other order of keys
    b = plan_of("""
        name = "renamed"
        description = "same jobs"
        [simulation]
        run_in_s = 0.5
        duration_s = 2
        [vehicle]
        preset = "thesis-truck"
        [grid]
        runout_f_m = 1e-3
        road = "smooth"
        speed_kmh = [60.0, 80.0, 100.0]
        [[grid.zip]]
        me_f_kgm = [0, 0.2, 0.4]
        me_r_kgm = [0, 0.4, 0.8]
    """)
    assert sorted(a.jobs["job_id"]) == sorted(b.jobs["job_id"])
    # a vehicle override equal to the preset value is the same vehicle, hence the same id
    c = plan_of(SMALL.replace("[grid]", "[vehicle]\nk_tire_f_npm = 1100e3\n[grid]"))
    assert list(c.jobs["job_id"]) == list(a.jobs["job_id"])
    # any change of a parameter changes the id
    d = plan_of(SMALL.replace("[grid]", "[vehicle]\nk_tire_f_npm = 1000e3\n[grid]"))
    assert not set(d.jobs["job_id"]) & set(a.jobs["job_id"])
    e = plan_of(SMALL.replace("run_in_s = 0.5", "run_in_s = 0.6"))
    assert not set(e.jobs["job_id"]) & set(a.jobs["job_id"])


def test_road_identity_is_name_and_content(tmp_path):
    x = np.arange(0.0, 300.0, 0.25)
    z = 1e-3 * np.sin(x / 7.0)

    def write(elev):
        rows = "".join(f"{a:.2f},{b:.6f}\n" for a, b in zip(x, elev, strict=True))
        (tmp_path / "r.csv").write_text("distance_m,elevation_m\n" + rows)

    spec = SMALL.replace('road = "smooth"', 'road = "r.csv"')
    write(z)
    p1 = plan_of(spec, tmp_path)
    z2 = z.copy()
    z2[100] += 1e-3  # one sample changed: another road, other ids
    write(z2)
    p2 = plan_of(spec, tmp_path)
    sha1 = p1.jobs["road_sha256"][0]
    assert road_sha256(p1.roads[sha1]) == sha1
    assert sha1 != p2.jobs["road_sha256"][0]
    assert not set(p1.jobs["job_id"]) & set(p2.jobs["job_id"])


def test_one_road_file_reached_by_two_paths_is_one_job(tmp_path):
    """Issue 13, case 7: two included specs in different folders name the same file by two
    relative paths ("roads/r.csv" and "../data/roads/r.csv"): one job per grid point, in both
    groups. A road file is identified by its content hash (and taper_m, its preparation), not
    its path; a file holding a shipped road's profile is that shipped road, with its id."""
    x = np.arange(0.0, 300.0, 0.25)
    data = tmp_path / "data"
    (data / "roads").mkdir(parents=True)
    (tmp_path / "other").mkdir()
    (data / "roads" / "r.csv").write_text("distance_m,elevation_m\n" + "".join(
        f"{a:.2f},{1e-3 * np.sin(a / 7.0):.6f}\n" for a in x))
    (data / "a.toml").write_text(SMALL.replace('"small"', '"a"').replace(
        'road = "smooth"', 'road = "roads/r.csv"'))
    (tmp_path / "other" / "b.toml").write_text(SMALL.replace('"small"', '"b"').replace(
        'road = "smooth"', 'road = "../data/roads/r.csv"'))
    (tmp_path / "all.toml").write_text(
        'name = "all"\ninclude = ["data/a.toml", "other/b.toml"]\n')
    plan = make_plan(load_spec(tmp_path / "all.toml"))
    assert len(plan.jobs) == 9  # the 9 grid points once, not twice
    assert all(list(g) == ["a", "b"] for g in plan.jobs["groups"])
    assert set(plan.jobs["road"]) == {"roads/r.csv"}  # as first written
    row = plan.jobs.iloc[0].to_dict()
    payload = {"model_version": MODEL_VERSION, "road_sha256": row["road_sha256"]}
    for k in PARAM_COLUMNS:
        v = row[k]
        payload[k] = None if isinstance(v, float) and np.isnan(v) else v
    payload["road"] = None  # a road file: its content hash stands for it
    payload.update({f"vehicle.{f}": row[f"vehicle.{f}"] for f in parameter_names()})
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    assert row["job_id"] == hashlib.sha256(text.encode()).hexdigest()[:16]
    # the shipped road's file, by path: the shipped road itself, the same ids
    by_path = plan_of(SMALL.replace('road = "smooth"',
                                    f'road = "{REPO / "roads" / "smooth.parquet"}"'))
    assert list(by_path.jobs["job_id"]) == list(plan_of(SMALL).jobs["job_id"])
    assert set(by_path.jobs["road"]) == {"smooth"}


def test_include_unions_groups_and_runs_shared_jobs_once(tmp_path):
    (tmp_path / "a.toml").write_text(SMALL.replace('"small"', '"a"'))
    (tmp_path / "b.toml").write_text(SMALL.replace('"small"', '"b"').replace(
        "[60, 80, 100]", "[80, 120]"))
    (tmp_path / "all.toml").write_text('name = "all"\ninclude = ["a.toml", "b.toml"]\n')
    plan = make_plan(load_spec(tmp_path / "all.toml"))
    assert len(plan.jobs) == 9 + 3  # 80 km/h jobs shared, 120 km/h new
    shared = plan.jobs[plan.jobs["speed_kmh"] == 80.0]
    assert all(list(g) == ["a", "b"] for g in shared["groups"])  # a list, in include order
    assert all(list(g) == ["a"] for g in plan.jobs[plan.jobs["speed_kmh"] != 80.0]["groups"]
               if "a" in g)
    assert set(plan.groups) == {"a", "b"}


def test_thesis_study_has_the_chapter_4_cases():
    """Counts from the thesis Sections 4.2-4.4 (docs/model.md section 8).

    Unbalance: baseline + 4 front + 2 further rear sets = 7 sets; run-out: baseline + 5 sets;
    coupled: baseline + 6 sets; phase studies: 2 sets x 3 phases. Speed studies x 3 speeds,
    road studies x 3 roads. Shared jobs (the baseline and every 80 km/h smooth-road case with
    zero phase) run once: 98 distinct jobs.
    """
    plan = make_plan(load_spec(REPO / "sweeps" / "thesis.toml"))
    counts = {g: int(in_group(plan.jobs, g).sum()) for g in plan.groups}
    assert counts == {
        "unbalance-speed": 21, "unbalance-road": 21, "unbalance-phase": 6,
        "runout-speed": 18, "runout-road": 18, "runout-phase": 6,
        "coupled-speed": 21, "coupled-road": 21,
    }
    assert len(plan.jobs) == 98
    assert set(plan.jobs["road"]) == {"smooth", "medium", "rough"}
    assert set(plan.jobs["speed_kmh"]) == {60.0, 80.0, 100.0}
    assert plan.jobs["me_r_kgm"].max() == 1.2 and plan.jobs["runout_r_m"].max() == 0.003


def test_estimate_scales_with_steps_and_workers():
    plan = plan_of(SMALL)
    one = estimate_runtime_s(plan.jobs, 1)
    assert one > 0 and estimate_runtime_s(plan.jobs, 2) == pytest.approx(one / 2)
    assert (plan.jobs["simulated_s"] == 2.5).all()


def test_estimate_scales_with_the_tire_sets_of_the_vehicle():
    """The kernel's cost per step grows with the axles (one contact search per tire set):
    the five-axle preset's estimate per step is 5/2 of the thesis truck's, beside the fixed
    per-job and per-sample parts (plan.S_PER_*)."""
    from truckride_sweep.sweep import plan as plan_mod

    jobs = plan_of(SMALL).jobs.copy()
    two = estimate_runtime_s(jobs, 1)
    five = estimate_runtime_s(jobs.assign(vehicle_preset="tractor-semitrailer-5axle"), 1)
    steps = float((jobs["simulated_s"] / jobs["dt_s"]).sum())
    per_set = plan_mod.S_PER_STEP_PER_SET["footprint"]
    assert (jobs["tire_model"] == "footprint").all()
    assert five - two == pytest.approx(3 * per_set * steps, rel=1e-12)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("name = 'x'\nfoo = 1\n[grid]\nspeed_kmh = 80\nroad = 'smooth'", "unknown key 'foo'"),
        ("[grid]\nspeed_kmh = 80\nroad = 'smooth'", "'name' is missing"),
        ("name = 'x'\n[grid]\nspeed_kmh = 80\nroad = 'smooth'\nspeed = 3", "grid.speed"),
        ("name = 'x'\n[grid]\nspeed_kmh = 'fast'\nroad = 'smooth'", "grid.speed_kmh"),
        ("name = 'x'\n[grid]\nspeed_kmh = []\nroad = 'smooth'", "grid.speed_kmh is an empty"),
        ("name = 'x'\n[grid]\nspeed_kmh = [80, -5]\nroad = 'smooth'", "grid.speed_kmh[1]"),
        ("name = 'x'\n[grid]\nspeed_kmh = 80\nroad = 'smooth'\nme_f_kgm = -0.1", "me_f_kgm"),
        ("name = 'x'\n[grid]\nspeed_kmh = 80\nroad = 'smooth'\ntire_model = 'ring'",
         "grid.tire_model"),
        ("name = 'x'\n[grid]\nspeed_kmh = 80\nroad = 'smooth'\n[[grid.zip]]\n"
         "me_f_kgm = [0.1, 0.2]\nme_r_kgm = [0.1]", "grid.zip[0]"),
        ("name = 'x'\n[grid]\nspeed_kmh = 80\nroad = 'smooth'\nme_f_kgm = 0.1\n[[grid.zip]]\n"
         "me_f_kgm = [0.1, 0.2]", "me_f_kgm is given twice"),
        ("name = 'x'\n[simulation]\ndt = 0.001\n[grid]\nspeed_kmh = 80\nroad = 'smooth'",
         "simulation.dt"),
        ("name = 'x'\n[simulation]\npsd = 1\n[grid]\nspeed_kmh = 80\nroad = 'smooth'",
         "simulation.psd"),
        ("name = 'x'\n[vehicle]\nmass = 1\n[grid]\nspeed_kmh = 80\nroad = 'smooth'",
         "vehicle.mass"),
        ("name = 'x'\n[vehicle]\npreset = 'bus'\n[grid]\nspeed_kmh = 80\nroad = 'smooth'",
         "vehicle.preset"),
        ("name = 'x'\n[grid]\nspeed_kmh = 80\nroad = 'smooth'\nvehicle.k_tire = [1, 2]",
         "grid.vehicle.k_tire"),
        ("name = 'x'\n[grid]\nroad = 'smooth'", "grid.speed_kmh is missing"),
        ("name = 'x'\n[grid]\nspeed_kmh = 80\nroad = 'no-such-road'", "no-such-road"),
        ("name = 'x'\n[grid]\nspeed_kmh = 80\nroad = 'smooth'\n"
         "vehicle.k_tire_f_npm = [1e3]", "k_tire_f"),
        ("name = 'x'\n[simulation]\nduration_s = 100.0\n[grid]\nspeed_kmh = 100\n"
         "road = 'rough'", "too short"),
        ("name = 'x'\n[vehicle]\npreset = 'tractor-semitrailer-5axle'\n[grid]\n"
         "speed_kmh = 80\nroad = 'smooth'\n"
         "'vehicle.axle3.suspension.polytropic_index' = [1.3, 1.6]",
         "polytropic_index = 1.6 must lie between 1.0"),
        ("name = 'x'\n[grid\nspeed_kmh = 80", "not valid TOML"),
        ("name = 'x y'\n[grid]\nspeed_kmh = 80\nroad = 'smooth'", "name = 'x y'"),
        ("name = 'x'\ninclude = ['missing.toml']", "missing.toml"),
        ("name = 'x'", "no [grid]"),
    ],
)
def test_bad_specs_raise_input_error_naming_the_key(text, needle):
    with pytest.raises(InputError) as info:
        make_plan(parse_spec(text, source="spec.toml", base_dir=REPO))
    msg = str(info.value)
    assert needle in msg, msg
    assert msg.startswith("spec.toml")


def test_include_cycle_is_an_error(tmp_path):
    (tmp_path / "a.toml").write_text('name = "a"\ninclude = ["b.toml"]\n')
    (tmp_path / "b.toml").write_text('name = "b"\ninclude = ["a.toml"]\n')
    with pytest.raises(InputError, match="include cycle"):
        load_spec(tmp_path / "a.toml")

"""Running sweeps: kill and resume, failed jobs, identical results on every backend, PSDs.

Every test runs the real `simulate` on short runs (2 s windows after a 0.5 s run-in).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pandas.testing as pdt
import pytest
from killrun import kill_resume_and_clean

from truckride_sweep.execute import default_batch_size, run_job, run_sweep
from truckride_sweep.plan import make_plan, parse_spec
from truckride_sweep.results import read_metadata, read_metrics, read_psd

REPO = Path(__file__).resolve().parents[1]

SPEC = """
name = "exec"
[simulation]
duration_s = 2.0
run_in_s = 0.5
psd = true
psd_max_frequency_hz = 30.0
[grid]
speed_kmh = [60, 80, 100]
road = "smooth"
[[grid.zip]]
me_f_kgm = [0.0, 0.4, 0.8]
me_r_kgm = [0.0, 0.4, 1.2]
"""


def plan_of(text: str = SPEC):
    return make_plan(parse_spec(text, base_dir=REPO))


def metrics_frame(out: Path) -> pd.DataFrame:
    return read_metrics(out).sort_values("job_id").reset_index(drop=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The small sweep run once, in process, sequentially (-j 1)."""
    out = tmp_path_factory.mktemp("ref")
    run_sweep(plan_of(), out, n_jobs=1, progress=False)
    return out


def test_sequential_run_writes_metrics_psd_and_metadata(reference):
    m = read_metrics(reference)
    plan = plan_of()
    assert list(m["job_id"]) == list(plan.jobs["job_id"])  # plan order
    assert (m["status"] == "ok").all() and (m["error"] == "").all()
    for col in ("speed_kmh", "me_f_kgm", "vehicle.k_tire_r_npm", "dlc_f", "dlc_r",
                "rms_bounce_ms2", "rms_pitch_rads2", "rms_bounce_wk_ms2", "rms_pitch_we_rads2",
                "force_max_r_n", "rsf_r", "hop_fraction_f"):
        assert col in m.columns
    meta = read_metadata(reference / "metrics.parquet")
    assert meta["model_version"] and meta["package_version"]
    assert "speed_kmh = [60, 80, 100]" in next(iter(meta["spec_texts"].values()))
    assert meta["timings"]["jobs_run"] == 9 and meta["host"]
    psd = read_psd(reference)
    assert list(psd.columns) == ["job_id", "channel", "frequency_hz", "psd"]
    assert list(pd.unique(psd["job_id"])) == list(m["job_id"])
    assert psd["frequency_hz"].max() <= 30.0


def test_stored_psd_and_measures_equal_a_direct_run(reference):
    """The consolidated tables hold exactly what `run_job` gives for the job on its own."""
    plan = plan_of()
    job = plan.job_dicts()[5]
    row, psd = run_job(job, plan.roads, psd=True, psd_max_frequency_hz=30.0)
    m = read_metrics(reference).set_index("job_id").loc[job["job_id"]]
    assert m["dlc_f"] == row["dlc_f"] and m["rms_pitch_we_rads2"] == row["rms_pitch_we_rads2"]
    stored = read_psd(reference, job_ids=[job["job_id"]])
    pdt.assert_frame_equal(stored.reset_index(drop=True), psd.reset_index(drop=True))


def test_rerun_does_nothing_and_changes_nothing(reference, tmp_path):
    import shutil

    out = tmp_path / "again"
    shutil.copytree(reference, out)
    res = run_sweep(plan_of(), out, n_jobs=1, progress=False)
    assert (res.n_skipped, res.n_run) == (9, 0)
    pdt.assert_frame_equal(metrics_frame(out), metrics_frame(reference))


@pytest.mark.parametrize(("backend", "n_jobs"), [("loky", 2), ("threading", 2)])
def test_every_backend_gives_identical_results(reference, tmp_path, backend, n_jobs):
    out = tmp_path / backend
    run_sweep(plan_of(), out, n_jobs=n_jobs, backend=backend, batch_size=2, progress=False)
    pdt.assert_frame_equal(metrics_frame(out), metrics_frame(reference))
    pdt.assert_frame_equal(read_psd(out), read_psd(reference))


def test_dask_local_cluster_gives_identical_results(reference, tmp_path):
    """A real dask.distributed local cluster (2 worker processes) through joblib."""
    pytest.importorskip("distributed")
    out = tmp_path / "dask"
    res = run_sweep(plan_of(), out, n_jobs=2, backend="dask", progress=False)
    assert res.n_run == 9
    pdt.assert_frame_equal(metrics_frame(out), metrics_frame(reference))
    pdt.assert_frame_equal(read_psd(out), read_psd(reference))
    assert read_metadata(out / "metrics.parquet")["timings"]["backend"] == "dask"


def test_failing_job_is_recorded_and_the_sweep_goes_on(tmp_path):
    """A rear damper of 1e9 N s/m makes RK4 at 1 ms unstable: c/m_ur dt = 1.5e3 >> 2.8."""
    plan = plan_of("""
        name = "fail"
        [simulation]
        duration_s = 2.0
        run_in_s = 0.5
        [grid]
        speed_kmh = [60, 80]
        road = "smooth"
        vehicle.c_susp_r_nspm = [5900.0, 1e9]
    """)
    res = run_sweep(plan, tmp_path, n_jobs=1, progress=False)
    m = read_metrics(tmp_path)
    assert res.n_failed == 2 and len(m) == 4
    bad = m[m["vehicle.c_susp_r_nspm"] == 1e9]
    assert (bad["status"] == "failed").all()
    assert bad["error"].str.contains("non-finite").all()
    assert bad["dlc_f"].isna().all()
    good = m[m["vehicle.c_susp_r_nspm"] == 5900.0]
    assert (good["status"] == "ok").all() and good["dlc_f"].notna().all()
    # failed jobs count as done: running again re-runs nothing
    assert run_sweep(plan, tmp_path, n_jobs=1, progress=False).n_run == 0


def test_unexpected_exception_is_reported_with_its_type():
    plan = plan_of()
    job = plan.job_dicts()[0]
    row, psd = run_job(job, {}, psd=True)  # no roads: a KeyError inside the job
    assert row["status"] == "failed" and row["error"].startswith("KeyError")
    assert psd is None


def test_changing_the_psd_setting_reruns_only_what_lacks_it(tmp_path):
    no_psd = SPEC.replace("psd = true", "psd = false")
    first = run_sweep(plan_of(no_psd), tmp_path, n_jobs=1, progress=False)
    assert first.psd_path is None and first.n_run == 9
    second = run_sweep(plan_of(), tmp_path, n_jobs=1, progress=False)
    assert second.n_run == 9 and second.psd_path is not None
    assert set(read_psd(tmp_path)["job_id"]) == set(read_metrics(tmp_path)["job_id"])


def test_batches_are_small_enough_to_lose_little():
    assert default_batch_size(10, 2) == 1
    assert default_batch_size(200, 2) == 25
    assert default_batch_size(10_000, 2) == 32
    # With a per-job estimate: about TASK_TARGET_S (1 s) of work per task, still >= 4 tasks
    # per worker.
    assert default_batch_size(10_000, 2, job_s=0.0125) == 80
    assert default_batch_size(10_000, 2, job_s=0.002) == 500
    assert default_batch_size(400, 2, job_s=0.002) == 50
    assert default_batch_size(10_000, 2, job_s=5.0) == 1


KILL_SPEC = """
name = "killme"
[simulation]
dt_s = 1e-4
duration_s = 2.0
run_in_s = 0.5
psd = true
psd_max_frequency_hz = 20.0
[grid]
speed_kmh = [60, 70, 80, 90, 100]
road = "smooth"
me_r_kgm = [0.0, 0.3, 0.6, 0.9, 1.2, 1.5]
"""


def test_killed_run_resumes_to_exactly_the_uninterrupted_result(tmp_path):
    """SIGKILL the CLI after its first batch is on disk, run again, compare with a clean run."""
    out, clean = kill_resume_and_clean(KILL_SPEC, tmp_path, 30)
    pdt.assert_frame_equal(metrics_frame(out), metrics_frame(clean))
    pdt.assert_frame_equal(read_psd(out), read_psd(clean))


def test_driver_position_measures_in_a_sweep(tmp_path, reference):
    """[simulation] driver_offset_m adds the driver-position ride measures (z'' + d theta'',
    MODEL.md section 1 sign convention) as columns, equal to those of `simulate` for the same
    job; without it there are none. It is a job parameter, so it changes the job ids."""
    from truckride_sweep.simulate import simulate

    text = SPEC.replace("psd = true\n", "psd = false\ndriver_offset_m = 3.0\n")
    plan = plan_of(text)
    run_sweep(plan, tmp_path, n_jobs=1, progress=False)
    m = read_metrics(tmp_path)
    assert {"rms_driver_ms2", "rms_driver_wk_ms2", "vdv_driver_wk_ms175"} <= set(m.columns)
    assert "rms_driver_ms2" not in read_metrics(reference).columns
    assert not set(m["job_id"]) & set(read_metrics(reference)["job_id"])
    row = m.iloc[4]
    res = simulate(None, "smooth", speed_kmh=row["speed_kmh"], duration_s=2.0, run_in_s=0.5,
                   me_f_kgm=row["me_f_kgm"], me_r_kgm=row["me_r_kgm"])
    direct = res.measures(driver_offset_m=3.0)
    for col in ("rms_driver_ms2", "rms_driver_wk_ms2", "vdv_driver_wk_ms175", "dlc_r"):
        assert row[col] == pytest.approx(direct[col], rel=1e-12)
    # The driver 3 m ahead of the CG sees pitch as well as bounce: not the CG's value.
    assert row["rms_driver_ms2"] != pytest.approx(row["rms_bounce_ms2"], rel=1e-3)


def test_driver_offset_must_be_a_number():
    from truckride_sweep.errors import InputError

    with pytest.raises(InputError, match="driver_offset_m"):
        plan_of(SPEC.replace("psd = true\n", 'driver_offset_m = "cab"\n'))

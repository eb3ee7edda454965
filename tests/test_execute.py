"""Running sweeps: kill and resume, failed jobs, identical results on every backend, PSDs.

Every test runs the real `simulate` on short runs (2 s windows after a 0.5 s run-in).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pandas.testing as pdt
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from killrun import kill_resume_and_clean, spec_text
from scipy.signal import welch

from truckride_sweep.measures.iso2631 import weight_signal
from truckride_sweep.model.simulate import simulate
from truckride_sweep.sweep.execute import default_batch_size, run_job, run_sweep, task_batches
from truckride_sweep.sweep.plan import make_plan
from truckride_sweep.sweep.results import read_metadata, read_metrics, read_psd
from truckride_sweep.sweep.spec import parse_spec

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
    # groups is a list column in Parquet (not a joined string)
    assert pa.types.is_list(pq.read_schema(reference / "metrics.parquet").field("groups").type)
    assert all(list(g) == ["exec"] for g in m["groups"])
    assert (m["status"] == "ok").all() and (m["error"] == "").all()
    for col in ("speed_kmh", "me_f_kgm", "vehicle.k_tire_r_npm", "dlc_f", "dlc_r",
                "rms_bounce_ms2", "rms_pitch_rads2", "rms_bounce_wk_ms2", "rms_pitch_we_rads2",
                "force_max_r_n", "rsf_r", "hop_fraction_f"):
        assert col in m.columns
    meta = read_metadata(reference / "metrics.parquet")
    assert meta["model_version"] and meta["package_version"]
    assert "speed_kmh = [60, 80, 100]" in next(iter(meta["spec_texts"].values()))
    assert meta["timings"]["jobs_run"] == 9 and meta["host"]
    # the kernels' share of the jobs' time: a part of it (its Python and Parquet are the rest)
    t = meta["timings"]
    assert 0.0 < t["job_kernel_s_this_run"] <= t["job_cpu_s_this_run"]
    psd = read_psd(reference)
    assert list(psd.columns) == ["job_id", "channel", "frequency_hz", "psd"]
    assert list(pd.unique(psd["job_id"])) == list(m["job_id"])
    assert psd["frequency_hz"].max() <= 30.0


def direct_window(job: dict, **extra):
    """The metric window of the job's run by a direct `simulate` call (not `run_job`)."""
    res = simulate(None, "smooth", speed_kmh=job["speed_kmh"], duration_s=2.0, run_in_s=0.5,
                   me_f_kgm=job["me_f_kgm"], me_r_kgm=job["me_r_kgm"], **extra)
    return res, res.window()


def welch_of(x: np.ndarray, fs: float, nperseg: int, fmax_hz: float) -> tuple[np.ndarray, ...]:
    """scipy's Welch PSD as README "Measures" specifies it: Hann, 50 % overlap, mean removed
    per segment, one-sided density; bins up to fmax_hz."""
    f, p = welch(x, fs=fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                 detrend="constant", scaling="density")
    keep = f <= fmax_hz
    return f[keep], p[keep]


def test_stored_psd_and_measures_match_an_independent_computation(reference):
    """For one job of the sweep: the stored PSDs of force, bounce and pitch equal
    scipy.signal.welch of the channels of a direct `simulate` run (2 s window at 1 kHz: the
    0.25 Hz resolution is capped at 2000-sample segments, 0.5 Hz bins), and the weighted ones
    welch of the ISO 2631-1 weighted signal, to 1e-9 relative of each channel's peak; the
    stored measures equal plain numpy formulas on the same window to 1e-12 relative. The
    weighted channels are the whole record weighted causally from t = 0 (scipy's sosfilt of
    the filters' sections), restricted to the window."""
    m = read_metrics(reference)
    job = m.iloc[5]
    res, w = direct_window(job)
    fs, k = res.sample_rate_hz, res.window_start
    stored = read_psd(reference, job_ids=[job["job_id"]])
    channels = {
        "force_f": w["force_f_n"], "force_r": w["force_r_n"], "bounce": w["acc_bounce_ms2"],
        "bounce_wk": weight_signal("Wk", res.acc_bounce_ms2, fs)[k:],
        "pitch": w["acc_pitch_rads2"],
        "pitch_we": weight_signal("We", res.acc_pitch_rads2, fs)[k:],
    }
    assert list(pd.unique(stored["channel"])) == list(channels)
    for name, x in channels.items():
        f, p = welch_of(x, fs, 2000, 30.0)
        s = stored[stored["channel"] == name]
        np.testing.assert_allclose(s["frequency_hz"], f, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s["psd"], p, rtol=0, atol=1e-9 * p.max())
    force_f, bounce = w["force_f_n"], w["acc_bounce_ms2"]
    plain = {
        "dlc_f": force_f.std() / force_f.mean(),
        "dlc_r": w["force_r_n"].std() / w["force_r_n"].mean(),
        "rms_bounce_ms2": np.sqrt(np.mean(bounce**2)),
        "rms_pitch_rads2": np.sqrt(np.mean(w["acc_pitch_rads2"] ** 2)),
        "rms_bounce_wk_ms2": np.sqrt(np.mean(channels["bounce_wk"] ** 2)),
        "rms_pitch_we_rads2": np.sqrt(np.mean(channels["pitch_we"] ** 2)),
        "force_max_r_n": w["force_r_n"].max(),
        "rsf_f": np.mean(force_f**4) / force_f.mean() ** 4,
        "vdv_bounce_wk_ms175": (np.sum(channels["bounce_wk"] ** 4) / fs) ** 0.25,
        "patch_length_mean_r_m": w["patch_length_r_m"].mean(),
    }
    for col, value in plain.items():
        assert job[col] == pytest.approx(value, rel=1e-12), col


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
    """A 1000 m spike 40 m into a road file stops the kernel (the road above the front wheel
    centre, model.bounds); those jobs are recorded as failed with that reason, the others run.
    (A step the linearised model says is unstable no longer gets that far:
    tests/test_stepguard.py.)"""
    x = np.arange(0.0, 300.0, 0.05)
    z = np.zeros_like(x)
    z[800] = 1000.0
    (tmp_path / "spike.csv").write_text(
        "distance_m,elevation_m\n" + "".join(f"{a:.2f},{b:.1f}\n" for a, b in zip(x, z,
                                                                                strict=True)))
    plan = make_plan(parse_spec("""
        name = "fail"
        [simulation]
        duration_s = 2.0
        run_in_s = 0.5
        [grid]
        speed_kmh = [60, 80]
        road = ["smooth", "spike.csv"]
    """, base_dir=tmp_path))
    out = tmp_path / "out"
    res = run_sweep(plan, out, n_jobs=1, progress=False)
    m = read_metrics(out)
    assert res.n_failed == 2 and len(m) == 4
    bad = m[m["road"] == "spike.csv"]
    assert (bad["status"] == "failed").all()
    assert bad["error"].str.contains("above the front wheel centre").all()
    assert bad["error"].str.endswith("(a step or spike in the road?)").all()
    assert bad["dlc_f"].isna().all()
    good = m[m["road"] == "smooth"]
    assert (good["status"] == "ok").all() and good["dlc_f"].notna().all()
    # failed jobs count as done: running again re-runs nothing ...
    assert run_sweep(plan, out, n_jobs=1, progress=False).n_run == 0
    # ... unless asked to retry them
    again = run_sweep(plan, out, n_jobs=1, progress=False, retry_failed=True)
    assert (again.n_run, again.n_failed) == (2, 2)
    pdt.assert_frame_equal(read_metrics(out), m)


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
    # With a per-job estimate: about TASK_TARGET_S (2 s) of work per task, still >= 4 tasks
    # per worker.
    assert default_batch_size(10_000, 2, job_s=0.0125) == 160
    assert default_batch_size(10_000, 2, job_s=0.002) == 1000
    assert default_batch_size(400, 2, job_s=0.002) == 50
    assert default_batch_size(10_000, 2, job_s=5.0) == 1


def test_the_last_tasks_of_a_parallel_run_shrink():
    """Guided self-scheduling (`task_batches`): full tasks while there are plenty of jobs to
    hand out, then at most a 1 / (2 workers) share of those left, down to an eighth of the
    full size; every job once, in order. One worker, or a caller's own size: equal tasks."""
    jobs = [{"job_id": i} for i in range(1200)]
    sizes = [len(b) for b in task_batches(jobs, 105, 2)]
    # worked by hand: 8 full tasks (840 jobs) leave 360, a quarter of which is 90
    assert sizes == [105] * 8 + [90, 68, 51, 38, 29, 21, 16, 13, 13, 13, 8]
    assert [j for b in task_batches(jobs, 105, 2) for j in b] == jobs
    assert [len(b) for b in task_batches(jobs, 105, 1)] == [105] * 11 + [45]
    assert [len(b) for b in task_batches(jobs, 500, 4, shrink=False)] == [500, 500, 200]
    # the tail never goes below one job, nor above the full size
    assert [len(b) for b in task_batches(jobs[:5], 2, 3)] == [1, 1, 1, 1, 1]
    assert task_batches([], 10, 2) == []


KILL_SPEC = spec_text("killme", speeds=[60, 70, 80, 90, 100], me_r=[0.0, 0.3, 0.6, 0.9, 1.2, 1.5],
                      dt_s=1e-4)


def test_killed_run_resumes_to_exactly_the_uninterrupted_result(tmp_path):
    """SIGKILL the CLI after its first batch is on disk, run again, compare with a clean run."""
    out, clean = kill_resume_and_clean(KILL_SPEC, tmp_path, 30)
    pdt.assert_frame_equal(metrics_frame(out), metrics_frame(clean))
    pdt.assert_frame_equal(read_psd(out), read_psd(clean))


def test_driver_position_measures_and_psds_in_a_sweep(tmp_path, reference):
    """[simulation] driver_offset_m with psd = true: the driver-position measures are columns,
    equal to those of a direct `simulate` for the same job, and psd.parquet holds the
    "driver" and "driver_wk" PSDs, equal to scipy.signal.welch of z'' + d theta'' of that
    direct run (theta positive nose-up, docs/model.md section 1) and of its Wk-weighted
    version, to 1e-9 relative of the peak. Without the offset there are none. The offset is a
    job parameter, so it changes the job ids."""
    text = SPEC.replace("psd = true\n", "psd = true\ndriver_offset_m = 3.0\n")
    plan = plan_of(text)
    run_sweep(plan, tmp_path, n_jobs=1, progress=False)
    m = read_metrics(tmp_path)
    assert {"rms_driver_ms2", "rms_driver_wk_ms2", "vdv_driver_wk_ms175"} <= set(m.columns)
    assert "rms_driver_ms2" not in read_metrics(reference).columns
    assert not set(read_psd(reference)["channel"]) & {"driver", "driver_wk"}
    assert not set(m["job_id"]) & set(read_metrics(reference)["job_id"])
    row = m.iloc[4]
    res, w = direct_window(row)
    direct = res.measures(driver_offset_m=3.0)
    for col in ("rms_driver_ms2", "rms_driver_wk_ms2", "vdv_driver_wk_ms175", "dlc_r"):
        assert row[col] == pytest.approx(direct[col], rel=1e-12)
    driver = w["acc_bounce_ms2"] + 3.0 * w["acc_pitch_rads2"]
    assert row["rms_driver_ms2"] == pytest.approx(np.sqrt(np.mean(driver**2)), rel=1e-12)
    # The driver 3 m ahead of the CG sees pitch as well as bounce: not the CG's value.
    assert row["rms_driver_ms2"] != pytest.approx(row["rms_bounce_ms2"], rel=1e-3)
    stored = read_psd(tmp_path, job_ids=[row["job_id"]])
    assert list(pd.unique(stored["channel"]))[-2:] == ["driver", "driver_wk"]
    fs, k = res.sample_rate_hz, res.window_start
    driver_wk = weight_signal("Wk", res.driver_acc_ms2(3.0), fs)[k:]
    for name, x in (("driver", driver), ("driver_wk", driver_wk)):
        f, p = welch_of(x, fs, 2000, 30.0)
        s = stored[stored["channel"] == name]
        np.testing.assert_allclose(s["frequency_hz"], f, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s["psd"], p, rtol=0, atol=1e-9 * p.max())


def test_driver_offset_must_be_a_number():
    from truckride_sweep.core.errors import InputError

    with pytest.raises(InputError, match="driver_offset_m"):
        plan_of(SPEC.replace("psd = true\n", 'driver_offset_m = "cab"\n'))


def test_parts_of_an_older_model_version_are_not_reused(tmp_path, monkeypatch):
    """Results of the previous model version (1.0: the window weighted as one period) sitting
    in the results folder are never taken for the current version's: the job ids differ, so
    every job runs again, and the consolidated tables hold only the current version's rows
    (their measures equal a fresh run's) with the current version in the metadata."""
    import truckride_sweep
    from truckride_sweep.sweep import plan as plan_module

    assert truckride_sweep.MODEL_VERSION != "1.0"
    text = SPEC.replace("psd = true", "psd = false")
    monkeypatch.setattr(plan_module, "MODEL_VERSION", "1.0")
    old = plan_of(text)
    run_sweep(old, tmp_path, n_jobs=1, progress=False)
    monkeypatch.undo()
    new = plan_of(text)
    assert not set(old.jobs["job_id"]) & set(new.jobs["job_id"])
    res = run_sweep(new, tmp_path, n_jobs=1, progress=False)
    assert (res.n_skipped, res.n_run) == (0, 9)
    m = read_metrics(tmp_path)
    assert list(m["job_id"]) == list(new.jobs["job_id"])
    assert read_metadata(tmp_path / "metrics.parquet")["model_version"] == (
        truckride_sweep.MODEL_VERSION)
    fresh = tmp_path / "fresh"
    run_sweep(new, fresh, n_jobs=1, progress=False)
    pdt.assert_frame_equal(metrics_frame(tmp_path), metrics_frame(fresh))


def test_sweep_rows_equal_simulate_measures_exactly(reference):
    """The sweep stores exactly `SimulationResult.measures()` of the same job (the same floats),
    with and without recorded channels."""
    m = read_metrics(reference)
    job = m.iloc[7]
    kw = dict(speed_kmh=job["speed_kmh"], duration_s=2.0, run_in_s=0.5,
              me_f_kgm=job["me_f_kgm"], me_r_kgm=job["me_r_kgm"])
    for record in (True, False):
        direct = simulate(None, "smooth", record=record, **kw).measures()
        for key, value in direct.items():
            assert job[key] == value, key

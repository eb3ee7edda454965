"""Issue 13, case 3: SIGINT and SIGTERM stop a run cleanly at any worker count.

Real CLI processes: SIGINT with -j 1 at several points of the run (the numba kernel used to turn
it into a `SystemError` recorded as a failed job), Ctrl-C to the whole process group with -j 2
(workers included, as a terminal sends it), SIGTERM. Each must exit 130 with one line saying how
to resume, record no failed job, and resume to exactly an uninterrupted run's tables.
"""

from __future__ import annotations

import signal

import pandas as pd
import pandas.testing as pdt
import pytest
from killrun import clean_run, run_and_kill, spec_text
from typer.testing import CliRunner

from truckride_sweep.cli import app
from truckride_sweep.core.errors import interruption
from truckride_sweep.model import simulate as simulate_module
from truckride_sweep.sweep import execute
from truckride_sweep.sweep.interrupts import RunInterrupted
from truckride_sweep.sweep.plan import make_plan
from truckride_sweep.sweep.results import read_metrics, read_psd
from truckride_sweep.sweep.spec import parse_spec
from truckride_sweep.sweep.warmup import COMPILE_NOTICE

#: 20 jobs of 2.5 s simulated at dt = 0.2 ms (some 0.05 s of work each, one per batch).
SPEC = spec_text("ctrlc", speeds=[60, 75, 90, 100], me_r=[0.0, 0.4, 0.8, 1.2, 1.6], dt_s=2e-4)
N_JOBS = 20


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return clean_run(SPEC, tmp_path_factory.mktemp("ctrlc-clean"))


def rows_in_parts(out) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(p) for p in sorted((out / "parts").glob("metrics-*"))])


@pytest.mark.parametrize(("sig", "workers", "group", "after"), [
    (signal.SIGINT, 1, False, 1),
    (signal.SIGINT, 1, False, 3),
    (signal.SIGINT, 1, True, 2),   # Ctrl-C in a terminal: the whole process group
    (signal.SIGINT, 2, True, 2),
    (signal.SIGTERM, 1, False, 2),
    (signal.SIGTERM, 2, True, 2),
], ids=["SIGINT-j1-first", "SIGINT-j1-third", "ctrl-c-j1", "ctrl-c-j2", "SIGTERM-j1",
        "SIGTERM-group-j2"])
def test_signal_stops_the_run_cleanly_and_it_resumes_exactly(tmp_path, clean, sig, workers,
                                                             group, after):
    out, cmd, n_done, stopped = run_and_kill(SPEC, tmp_path, N_JOBS, sig=sig, workers=workers,
                                             group=group, after=after)
    assert stopped.returncode == 130, stopped.stderr
    # the first-compile notice may come first (a cold cache, or a cache load slower than
    # warmup.NOTICE_AFTER_S on a busy machine); it is not part of the interrupt's message
    lines = [ln for ln in stopped.stderr.strip().splitlines() if ln != COMPILE_NOTICE]
    assert len(lines) == 1 and "Traceback" not in stopped.stderr, stopped.stderr
    name = signal.Signals(sig).name
    assert lines[0].startswith(f"interrupted by {name}: {n_done} of {N_JOBS} jobs are done")
    assert lines[0].endswith(f"to finish, run: sweep run {tmp_path / 'kill.toml'} --out {out}")
    # the batches in flight were abandoned, never recorded as failed
    rows = rows_in_parts(out)
    assert len(rows) == n_done and (rows["status"] == "ok").all()
    # the same command, run in this process (saves a start-up)
    resumed = CliRunner().invoke(app, cmd[3:])
    assert resumed.exit_code == 0, resumed.output
    assert f"{N_JOBS} jobs, {n_done} already done, {N_JOBS - n_done} run, 0 failed" in (
        resumed.output)
    pdt.assert_frame_equal(read_metrics(out), read_metrics(clean))
    pdt.assert_frame_equal(read_psd(out), read_psd(clean))


def test_sigint_in_process_with_worker_threads(tmp_path, clean):
    """The threading backend (-j 2 threads): SIGINT to this process once a batch is committed;
    `run_sweep` raises `RunInterrupted` (a KeyboardInterrupt), the worker threads abandon
    their batches between jobs, nothing failed is recorded, and the same call finishes."""
    import os
    import threading
    import time

    from killrun import n_commits

    from truckride_sweep.sweep.execute import run_sweep
    from truckride_sweep.sweep.plan import make_plan
    from truckride_sweep.sweep.spec import parse_spec

    out = tmp_path / "threads"
    plan = make_plan(parse_spec(SPEC, base_dir=tmp_path))

    def interrupt_after_first_commit() -> None:
        deadline = time.monotonic() + 60
        while n_commits(out / "parts") < 1 and time.monotonic() < deadline:
            time.sleep(0.005)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt_after_first_commit, daemon=True).start()
    with pytest.raises(RunInterrupted, match=f"of {N_JOBS} jobs are done and kept in"):
        run_sweep(plan, out, n_jobs=2, backend="threading", batch_size=1, progress=False)
    rows = rows_in_parts(out)
    assert 1 <= len(rows) < N_JOBS and (rows["status"] == "ok").all()
    res = run_sweep(plan, out, n_jobs=2, backend="threading", batch_size=1, progress=False)
    assert res.n_skipped == len(rows) and res.n_failed == 0
    pdt.assert_frame_equal(read_metrics(out), read_metrics(clean))
    pdt.assert_frame_equal(read_psd(out), read_psd(clean))


def test_systemerror_from_an_interrupt_is_not_a_job_failure(monkeypatch):
    """What numba's dispatcher raises when Ctrl-C lands in a compiled call: a SystemError
    caused by KeyboardInterrupt. `run_job` re-raises the interrupt instead of recording it
    (the kernel replaced where `simulate` takes it, `specialise.integrate_of`)."""
    def interrupted_kernel(*args, **kwargs):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("CPUDispatcher(<function integrate>) returned a result with an "
                              "exception set") from exc

    monkeypatch.setattr(simulate_module, "integrate_of", lambda *a: interrupted_kernel)
    plan = make_plan(parse_spec('name = "i"\n[grid]\nspeed_kmh = 80\nroad = "smooth"\n'
                                '[simulation]\nduration_s = 1.0\nrun_in_s = 0.5\n'))
    job = plan.job_dicts()[0]
    with pytest.raises(KeyboardInterrupt):
        execute.run_job(job, plan.roads)
    assert isinstance(interruption(SystemError("x").with_traceback(None)), type(None))
    err = SystemError("y")
    err.__cause__ = RunInterrupted(signal.SIGTERM)
    assert isinstance(interruption(err), RunInterrupted)
    # an ordinary SystemError stays a job failure
    monkeypatch.setattr(simulate_module, "integrate_of",
                        lambda *a: lambda *b: (_ for _ in ()).throw(SystemError("bad")))
    row, _ = execute.run_job(job, plan.roads)
    assert row["status"] == "failed" and row["error"] == "SystemError: bad"

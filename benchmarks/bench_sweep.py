"""End-to-end sweep benchmark (issue 6): jobs per second for 1 and 2 workers, parallel
efficiency against the single-core kernel, and peak memory against the number of jobs.

- Throughput: 30 s jobs (3 s run-in) of the case of bench_kernel.py (thesis truck, 80 km/h,
  medium road, dt 1 ms) with the rear unbalance phase varied from job to job, unbalance and run-out
  on, measures streamed and Parquet parts written, through `truckride_sweep.sweep.execute.run_sweep`
  (loky backend). Workers are warmed up first (process start and numba cache load are reported
  separately), so the figure is the steady state a long sweep sees. Efficiency = jobs/s on N workers
  / (N x jobs/s of the kernel on one core), against the bare kernel (no measures) and against the
  kernel with the streamed measures (the kernel call a sweep job makes).
- Side by side: rounds of (bare and kernel + measures calls in alternation, a sweep, the same
  calls again), so the kernel and the sweep are timed under the same load of a shared
  machine, a drift during the round weighing on both sides (the best-of figure above compares
  a sweep's average with the kernel's quietest moment); median over rounds.
- A worker's own loop: blocks of `execute.run_batch` (a task's jobs: their Python, kernels and
  measures) between halves of bare and kernel + measures calls, in one process; the closest
  pairing (a fraction of a second apart), without a run's fixed cost and Parquet writing.
- By the kernels' share: a run's own timings say how many of its workers' seconds its jobs'
  kernel calls took (``job_kernel_s_this_run``); that share of N x the sweep's wall time,
  divided by the median ratio (kernel + measures / bare) of the calls alternated around it,
  is the efficiency against the bare kernel with both parts measured under the same load: the
  share within the run itself (the kernels and the Python around them interleaved,
  milliseconds apart), the measures' cost in pairs of calls milliseconds apart. On a shared
  host whose speed drifts by 10-40 % within seconds, the figure that compares like with
  like.
- Memory: peak resident memory of the whole process tree (main process and workers, sampled
  every 20 ms) of `sweep run` on sweeps of 1,000 and 10,000 short jobs; it must not grow with
  the number of jobs.

Run ``python benchmarks/bench_sweep.py`` (``--quick`` for a short version).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

JOB_SPEC = """
name = "bench-{n}"
[simulation]
dt_s = 0.001
duration_s = {duration}
run_in_s = {run_in}
[grid]
speed_kmh = 80
road = "medium"
runout_r_m = 0.002
runout_f_m = 0.001
runout_phase_r_deg = 30.0
unbalance_phase_r_deg = {phases}
me_f_kgm = 0.4
me_r_kgm = 0.8
"""


def _spec_text(n: int, duration: float, run_in: float) -> str:
    phases = "[" + ", ".join(f"{360.0 * i / n:.6f}" for i in range(n)) + "]"
    return JOB_SPEC.format(n=n, duration=duration, run_in=run_in, phases=phases)


#: The kernels a sweep can run (`run_sweep(kernel=...)`), each set beside its own bare call.
VARIANTS = ("general", "specialised")


def kernel_fn(args, variant: str):
    """The kernel of a call: the general one or the one specialised to its structure."""
    from truckride_sweep.model import kernel, specialise

    if variant == "general":
        return kernel.integrate
    return specialise.specialised_integrate(specialise.structure_of_call(args))


def kernel_job_s(duration: float, variant: str = "general",
                 repeats: int = 15) -> dict[str, float]:
    """Best wall time of one job's kernel call (`variant`), bare and with the measures a
    sweep streams, timed in turn (the single-core references)."""
    kernel_s = _kernel_timer(duration, variant)
    out = {"bare": float("inf"), "measures": float("inf")}
    for _ in range(repeats):
        for name in out:
            out[name] = min(out[name], kernel_s(name, 1))
    return out


def _kernel_seconds(summary) -> float:
    """Seconds of a finished run's jobs in their kernel calls, from its timings."""
    from truckride_sweep.sweep.results import read_metadata

    return read_metadata(summary.metrics_path)["timings"]["job_kernel_s_this_run"]


def throughput(n_workers: int, n_jobs: int, duration: float, tmp: Path,
               variant: str = "general") -> dict[str, float]:
    """Steady-state jobs per second of run_sweep on `n_workers` loky workers, on the
    kernel `variant`, and the share of the workers' time (`n_workers` x its wall time) in
    the jobs' kernel calls."""
    from truckride_sweep.sweep.execute import run_sweep
    from truckride_sweep.sweep.plan import make_plan
    from truckride_sweep.sweep.spec import parse_spec

    def plan_of(n, tag):
        spec = parse_spec(_spec_text(n, duration, 3.0), source=f"{tag}.toml", base_dir=tmp)
        return make_plan(spec)

    t0 = time.perf_counter()
    run_sweep(plan_of(2 * n_workers, f"warm{n_workers}{variant}"),
              tmp / f"warm-{n_workers}-{variant}", n_jobs=n_workers, progress=False,
              kernel=variant)
    warm_s = time.perf_counter() - t0
    plan = plan_of(n_jobs, f"run{n_workers}{variant}")
    t0 = time.perf_counter()
    summary = run_sweep(plan, tmp / f"run-{n_workers}-{variant}", n_jobs=n_workers,
                        progress=False, kernel=variant)
    wall = time.perf_counter() - t0
    assert summary.n_failed == 0 and summary.n_run == n_jobs
    return {"workers": n_workers, "jobs": n_jobs, "wall_s": wall, "jobs_per_s": n_jobs / wall,
            "warmup_s": warm_s,
            "kernel_share": _kernel_seconds(summary) / (n_workers * wall)}


def batch_efficiency(blocks: int, jobs_per_block: int, duration: float, tmp: Path,
                     variant: str = "general") -> dict[str, float]:
    """A worker's own loop against the kernel, side by side in one process: each block times
    half of `jobs_per_block` bare and kernel + measures calls in alternation, one
    `execute.run_batch` of `jobs_per_block` jobs (what a worker runs for a task: the jobs'
    Python, kernels and measures, no PSD), then the two halves again. Blocks of a fraction of
    a second pair the two more closely than whole sweeps can (a run's fixed cost, its plan and
    its Parquet writing are the sweep figures' part); median over blocks."""
    from truckride_sweep.sweep.execute import assign_kernels, run_batch
    from truckride_sweep.sweep.plan import make_plan
    from truckride_sweep.sweep.spec import parse_spec

    kernel_s = _kernel_timer(duration, variant)
    plan = make_plan(parse_spec(_spec_text(blocks * jobs_per_block, duration, 3.0),
                                source=f"blocks{variant}.toml", base_dir=tmp))
    jobs, _ = assign_kernels(plan.job_dicts(), plan.roads, variant)
    run_batch(jobs[:2], plan.roads, None)

    def block(i: int) -> tuple[float, float]:
        rows, _, _, wall, in_kernels = run_batch(
            jobs[i * jobs_per_block:(i + 1) * jobs_per_block], plan.roads, None)
        assert all(r["status"] == "ok" for r in rows)
        return wall / len(rows), in_kernels / wall

    fig = _bracketed(kernel_s, max(jobs_per_block // 2, 1), blocks, 1, block)
    return {"variant": variant, "blocks": blocks, "jobs_per_block": jobs_per_block,
            "batch_s_per_job": fig.pop("s_per_job"), **fig}


def _quartiles(x: list[float]) -> list[float]:
    q = statistics.quantiles(x, n=4) if len(x) > 1 else [x[0]] * 3
    return [q[0], q[2]]


def _alternated(kernel_s, n: int) -> tuple[float, float, list[float]]:
    """`n` bare and `n` kernel + measures calls in alternation, the order swapped from pair to
    pair: the mean wall seconds of each, and each pair's ratio (kernel + measures / bare), its
    two calls a few milliseconds apart (`bench_kernel.paired_times` pairs calls the same way
    for the kernel's figures, in CPU time and best-of; the sweep's direct figures need the
    calls' mean wall time)."""
    b = m = 0.0
    ratios = []
    for i in range(n):
        if i % 2:
            mi = kernel_s("measures", 1)
            bi = kernel_s("bare", 1)
        else:
            bi = kernel_s("bare", 1)
            mi = kernel_s("measures", 1)
        b += bi
        m += mi
        ratios.append(mi / bi)
    return b / n, m / n, ratios


def _bracketed(kernel_s, half: int, rounds: int, n_workers: int, run) -> dict[str, float]:
    """Medians over `rounds` of `run(r)` against the kernel timed around it: `half` bare and
    `half` kernel + measures calls in alternation before, the same after (a load that drifts
    during the round weighs on both sides alike). `run(r)` gives round r's seconds per job on
    `n_workers` and the share of the workers' time in its kernel calls. Efficiency = kernel s
    per job / (n_workers x run's s per job); by the kernels' share = share / (the median over
    the round's pairs of kernel + measures / bare), both parts measured under the load of
    their moment."""
    eff_bare, eff_meas, eff_share, share, job_s, bare_s, meas_s = [], [], [], [], [], [], []
    for r in range(rounds):
        b0, m0, ratios = _alternated(kernel_s, half)
        s, k = run(r)
        b1, m1, more = _alternated(kernel_s, half)
        b, m = 0.5 * (b0 + b1), 0.5 * (m0 + m1)
        eff_bare.append(b / (n_workers * s))
        eff_meas.append(m / (n_workers * s))
        eff_share.append(k / statistics.median(ratios + more))
        share.append(k)
        job_s.append(s)
        bare_s.append(b)
        meas_s.append(m)
    med = statistics.median
    return {"s_per_job": med(job_s), "bare_kernel_s": med(bare_s),
            "measures_kernel_s": med(meas_s), "efficiency_vs_kernel": med(eff_bare),
            "efficiency_vs_kernel_with_measures": med(eff_meas),
            "efficiency_vs_kernel_range": [min(eff_bare), max(eff_bare)],
            "efficiency_vs_kernel_quartiles": _quartiles(eff_bare),
            "kernel_share": med(share),
            "efficiency_by_share": med(eff_share),
            "efficiency_by_share_range": [min(eff_share), max(eff_share)],
            "efficiency_by_share_quartiles": _quartiles(eff_share)}


def _kernel_timer(duration: float, variant: str):
    """``kernel_s(name, n)``: mean wall time of `n` calls of the benchmark job's kernel
    (``"bare"`` or ``"measures"``), each from a fresh accumulator."""
    from bench_kernel import ACC_ARG, kernel_args

    from truckride_sweep.roads.shipped import load_road

    road = load_road("medium")
    calls = {name: kernel_args(road, "footprint", duration, name)[0]
             for name in ("bare", "measures")}
    fresh = {name: args[ACC_ARG].copy() for name, args in calls.items()}
    fns = {name: kernel_fn(args, variant) for name, args in calls.items()}

    def kernel_s(name: str, n: int) -> float:
        args, fn = calls[name], fns[name]
        t0 = time.perf_counter()
        for _ in range(n):
            args[ACC_ARG][:] = fresh[name]
            fn(*args)
        return (time.perf_counter() - t0) / n

    for name in calls:
        kernel_s(name, 1)  # compile / load
    return kernel_s


def paired_efficiency(n_workers: int, jobs_per_round: int, rounds: int, duration: float,
                      tmp: Path, variant: str = "general") -> dict[str, float]:
    """Sweep throughput against the kernel measured side by side: each round times half of
    `jobs_per_round` bare kernel calls and as many kernel calls with the streamed measures in
    alternation, a sweep of `jobs_per_round` x `n_workers` jobs (a fresh folder), then the two
    halves again, so that both see the same load of a shared machine; the figure is
    the median over rounds of
    (sweep jobs/s) / (n_workers x kernel jobs/s), with the kernel's mean time per call."""
    from truckride_sweep.sweep.execute import run_sweep
    from truckride_sweep.sweep.plan import make_plan
    from truckride_sweep.sweep.spec import parse_spec

    kernel_s = _kernel_timer(duration, variant)
    n = jobs_per_round * n_workers
    warm = make_plan(parse_spec(_spec_text(2 * n_workers, duration, 3.0), source="pw.toml",
                                base_dir=tmp))
    run_sweep(warm, tmp / f"pair-warm-{n_workers}-{variant}", n_jobs=n_workers, progress=False,
              kernel=variant)

    def sweep(r: int) -> tuple[float, float]:
        plan = make_plan(parse_spec(_spec_text(n, duration, 3.0),
                                    source=f"p{n_workers}-{r}{variant}.toml", base_dir=tmp))
        t0 = time.perf_counter()
        res = run_sweep(plan, tmp / f"pair-{n_workers}-{r}-{variant}", n_jobs=n_workers,
                        progress=False, kernel=variant)
        wall = time.perf_counter() - t0
        assert res.n_failed == 0 and res.n_run == n
        return wall / n, _kernel_seconds(res) / (n_workers * wall)

    fig = _bracketed(kernel_s, max(jobs_per_round // 2, 1), rounds, n_workers, sweep)
    return {"variant": variant, "workers": n_workers, "jobs_per_round": n, "rounds": rounds,
            "sweep_s_per_job": fig.pop("s_per_job"), **fig}


def _tree_rss_bytes(pid: int) -> int:
    import psutil

    try:
        proc = psutil.Process(pid)
        procs = [proc, *proc.children(recursive=True)]
    except psutil.NoSuchProcess:
        return 0
    total = 0
    for p in procs:
        try:
            total += p.memory_info().rss
        except psutil.NoSuchProcess:
            pass
    return total


def peak_memory(n_jobs: int, tmp: Path) -> dict[str, float]:
    """Peak RSS of the `sweep run -j 2` process tree on n_jobs short jobs (0.5 s + 0.5 s)."""
    spec = tmp / f"mem-{n_jobs}.toml"
    spec.write_text(_spec_text(n_jobs, 0.5, 0.5).replace(f"bench-{n_jobs}", f"mem-{n_jobs}"))
    out = tmp / f"mem-{n_jobs}"
    cmd = [sys.executable, "-m", "truckride_sweep.cli", "run", str(spec), "--out", str(out),
           "-j", "2", "--no-progress"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    peak = 0
    stop = threading.Event()

    def sample():
        nonlocal peak
        while not stop.is_set():
            peak = max(peak, _tree_rss_bytes(proc.pid))
            time.sleep(0.02)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    _, err = proc.communicate()
    stop.set()
    th.join()
    if proc.returncode != 0:
        raise RuntimeError(f"sweep run failed: {err}")
    return {"jobs": n_jobs, "wall_s": time.perf_counter() - t0, "peak_rss_mb": peak / 2**20}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short version")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ns = ap.parse_args(argv)
    from truckride_sweep import __version__

    duration = 30.0
    # Sweeps of 600 and 1,200 jobs (the users' sweeps have thousands): a run's fixed cost
    # (lock, parts scan, plan, consolidation: 0.07-0.15 s measured) weighs as in use, 1-2 %.
    n1, n2 = (16, 32) if ns.quick else (600, 1200)
    fig: dict = {"benchmark": "sweep", "version": __version__, "host": platform.node(),
                 "cores": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M:%S"),
                 "quick": ns.quick, "job": f"{duration:g}+3 s at 80 km/h on medium, dt 1 ms"}
    # the specialised kernels compile in a fresh folder (in the warm-up, not in the figures)
    os.environ.setdefault("TRUCKRIDE_KERNEL_CACHE", tempfile.mkdtemp(prefix="bench-kernels-"))
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for variant in VARIANTS:
            kernel_s = kernel_job_s(duration, variant)
            v = fig[variant] = {"kernel_job_s": kernel_s["bare"],
                                "kernel_with_measures_job_s": kernel_s["measures"]}
            kernel_rate = 1.0 / kernel_s["bare"]
            stream_rate = 1.0 / kernel_s["measures"]
            v["workers_1"] = throughput(1, n1, duration, tmp, variant)
            v["workers_2"] = throughput(2, n2, duration, tmp, variant)
            for key, n in (("workers_1", 1), ("workers_2", 2)):
                v[key]["efficiency_vs_kernel"] = v[key]["jobs_per_s"] / (n * kernel_rate)
                v[key]["efficiency_vs_kernel_with_measures"] = (
                    v[key]["jobs_per_s"] / (n * stream_rate))
            # The throughput runs' size, 600 jobs a worker per round: a run's fixed cost
            # (plan files, parts scan, consolidation: 0.07-0.15 s measured) weighs 1-2 % of
            # it, as in a user's sweep of a few thousand jobs it weighs less (at 150 jobs a
            # round it weighed 3-7 %)
            rounds, per_round = (2, 10) if ns.quick else (3, n1)
            v["paired"] = [paired_efficiency(w, per_round, rounds, duration, tmp, variant)
                           for w in (1, 2)]
            v["batches"] = batch_efficiency(*((4, 4) if ns.quick else (30, 20)), duration,
                                            tmp, variant)
        fig["memory"] = [peak_memory(n, tmp) for n in ((300, 3000) if ns.quick
                                                      else (1000, 10000))]

    print(f"sweep benchmark: {fig['job']}, measures + Parquet, loky; {fig['cores']} cores")
    for variant in VARIANTS:
        v = fig[variant]
        print(f"== {variant} kernel, one core: bare {v['kernel_job_s'] * 1e3:.2f} ms/job = "
              f"{1.0 / v['kernel_job_s']:.1f} jobs/s; with the streamed measures "
              f"{v['kernel_with_measures_job_s'] * 1e3:.2f} ms/job = "
              f"{1.0 / v['kernel_with_measures_job_s']:.1f} jobs/s")
        print(f"{'workers':>8}{'jobs':>8}{'wall s':>9}{'jobs/s':>9}{'vs N x bare':>13}"
              f"{'vs N x kernel+measures':>24}{'in kernels':>12}{'warm-up s':>11}")
        for key in ("workers_1", "workers_2"):
            r = v[key]
            print(f"{r['workers']:>8}{r['jobs']:>8}{r['wall_s']:>9.2f}{r['jobs_per_s']:>9.1f}"
                  f"{r['efficiency_vs_kernel']:>13.1%}"
                  f"{r['efficiency_vs_kernel_with_measures']:>24.1%}"
                  f"{r['kernel_share']:>12.1%}{r['warmup_s']:>11.2f}")
        print("side by side (each round: bare and kernel + measures calls in alternation, the "
              "sweep, the same calls again; median over rounds); by share = the workers' time "
              "in the kernels / (kernel + measures over bare, the median of the round's pairs):")
        print(f"{'workers':>8}{'jobs':>8}{'sweep ms/job':>14}{'bare ms':>9}{'+meas ms':>10}"
              f"{'vs N x bare':>13}{'vs N x kernel+measures':>24}{'in kernels':>12}"
              f"{'by share':>10}")
        for r in v["paired"]:
            lo, hi = r["efficiency_vs_kernel_range"]
            slo, shi = r["efficiency_by_share_range"]
            print(f"{r['workers']:>8}{r['jobs_per_round']:>8}"
                  f"{r['sweep_s_per_job'] * 1e3:>14.2f}"
                  f"{r['bare_kernel_s'] * 1e3:>9.2f}{r['measures_kernel_s'] * 1e3:>10.2f}"
                  f"{r['efficiency_vs_kernel']:>13.1%}"
                  f"{r['efficiency_vs_kernel_with_measures']:>24.1%}"
                  f"{r['kernel_share']:>12.1%}{r['efficiency_by_share']:>10.1%}   "
                  f"(rounds: bare {lo:.1%}-{hi:.1%}, by share {slo:.1%}-{shi:.1%})")
        bt = v["batches"]
        lo, hi = bt["efficiency_vs_kernel_quartiles"]
        slo, shi = bt["efficiency_by_share_quartiles"]
        print(f"a worker's own loop (execute.run_batch of {bt['jobs_per_block']} jobs between "
              f"kernel calls, median of {bt['blocks']} blocks): "
              f"{bt['batch_s_per_job'] * 1e3:.2f} ms/job, bare {bt['bare_kernel_s'] * 1e3:.2f}, "
              f"+meas {bt['measures_kernel_s'] * 1e3:.2f}: {bt['efficiency_vs_kernel']:.1%} of "
              f"bare (quartiles {lo:.1%}-{hi:.1%}), "
              f"{bt['efficiency_vs_kernel_with_measures']:.1%} of kernel + measures; "
              f"{bt['kernel_share']:.1%} in kernels, by share {bt['efficiency_by_share']:.1%} "
              f"of bare (quartiles {slo:.1%}-{shi:.1%})")
        p1, p2 = v["paired"]
        print(f"parallel speed-up 2 vs 1 worker: "
              f"{v['workers_2']['jobs_per_s'] / v['workers_1']['jobs_per_s']:.2f}x "
              f"(side by side: {p1['sweep_s_per_job'] / p2['sweep_s_per_job']:.2f}x; "
              f"2 x the kernels' share on 2 over that on 1: "
              f"{2 * p2['kernel_share'] / p1['kernel_share']:.2f}x, the sweep's own part)")
    for m in fig["memory"]:
        print(f"peak RSS of 'sweep run -j 2' on {m['jobs']:>6} short jobs: "
              f"{m['peak_rss_mb']:7.0f} MB ({m['wall_s']:.1f} s)")
    from bench_kernel import write_figures

    write_figures(fig, ns.out, "sweep")
    return fig


if __name__ == "__main__":
    main()

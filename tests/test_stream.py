"""Streamed measures (`truckride_sweep.measures.stream` and the kernel's time loop) against the
same statistics computed independently from recorded channels.

Sources of the expected numbers
-------------------------------
- Statistics: plain numpy over the recorded metric window (mean, population std, max, min,
  mean(F^4) / mean(F)^4, share of samples with F <= 0, rms, VDV as the rectangle sum), the
  weighted channels by `scipy.signal.sosfilt` of the filters' sections over the whole recorded
  record from its first sample (not the stream's numba update). Tolerance 1e-12 relative: both
  sides are the same sums in a different order (compensated in the stream).
- Memory: the resident set size of this process while a job runs (psutil), 60 s against 600 s.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from numba import njit
from scipy import signal as sps
from test_filters import llvm_allocates

from truckride_sweep.core.errors import InputError
from truckride_sweep.measures import stream
from truckride_sweep.measures.filters import weighting_sos
from truckride_sweep.measures.metrics import job_measures, measure_names
from truckride_sweep.model.assembly import model_of
from truckride_sweep.model.kernel import (
    ARGS,
    STATUS_OK,
    STATUS_TIRE_FORCE,
    channel_layout,
    named_args,
)
from truckride_sweep.model.simulate import prepare_run, simulate
from truckride_sweep.model.vehicle import get_preset
from truckride_sweep.roads.synthesis import synthesize_iso8608

TRUCK = get_preset()
REL = 1e-12


def causal(name: str, x: np.ndarray, fs: float) -> np.ndarray:
    """The whole record weighted from its first sample by scipy's sosfilt (independent of the
    stream's per-sample update)."""
    return sps.sosfilt(np.array(weighting_sos(name, fs)), x)


def numpy_measures(res, driver_offset_m: float | None = None) -> dict[str, float]:
    """Every numeric measure of a recorded run by numpy over its window (module docstring)."""
    k, fs = res.window_start, res.sample_rate_hz
    out: dict[str, float] = {}
    for axle in ("f", "r"):
        f = getattr(res, f"force_{axle}_n")[k:]
        p = getattr(res, f"patch_length_{axle}_m")[k:]
        mean = f.mean()
        out[f"dlc_{axle}"] = f.std() / mean
        out[f"force_mean_{axle}_n"] = mean
        out[f"force_max_{axle}_n"] = f.max()
        out[f"force_min_{axle}_n"] = f.min()
        out[f"crest_{axle}"] = f.max() / mean
        out[f"rsf_{axle}"] = np.mean(f**4) / mean**4
        out[f"hop_fraction_{axle}"] = np.mean(f <= 0.0)
        out[f"patch_length_mean_{axle}_m"] = p.mean()
        out[f"patch_length_min_{axle}_m"] = p.min()
        out[f"patch_length_max_{axle}_m"] = p.max()
    channels = {"bounce": (res.acc_bounce_ms2, "Wk"), "pitch": (res.acc_pitch_rads2, "We")}
    if driver_offset_m is not None:
        channels["driver"] = (res.acc_bounce_ms2 + driver_offset_m * res.acc_pitch_rads2, "Wk")
    for name, (x, w) in channels.items():
        y = causal(w, x, fs)[k:]
        unit = "ms2" if name != "pitch" else "rads2"
        out[f"rms_{name}_{unit}"] = np.sqrt(np.mean(x[k:] ** 2))
        out[f"rms_{name}_{w.lower()}_{unit}"] = np.sqrt(np.mean(y**2))
        if name != "pitch":
            out[f"vdv_{name}_{w.lower()}_ms175"] = (np.sum(y**4) / fs) ** 0.25
    return out


CASES = [
    ("footprint", "medium", 80.0, {}),
    ("point", "rough", 100.0, {"me_r_kgm": 1.2, "runout_f_m": 0.002}),
    ("footprint", "krc-rms-2in", 60.0, {"me_f_kgm": 0.4}),  # wheel hop: F = 0, patch 0
    ("point", "cz-sorel-1", 60.0, {}),
]


@pytest.mark.parametrize("driver", [None, 2.5])
@pytest.mark.parametrize(("tire", "road", "speed", "exc"), CASES,
                         ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_streamed_measures_equal_recorded_statistics(tire, road, speed, exc, driver):
    """Every measure streamed in the kernel equals numpy's statistic of the recorded window
    (weighted channels: scipy's sosfilt of the whole record) to 1e-12 relative; on the KRC
    course the hop fraction and the zero minimum force are exercised."""
    res = simulate(TRUCK, road, speed_kmh=speed, tire_model=tire, duration_s=12.0,
                   run_in_s=3.0, driver_offset_m=driver, **exc)
    streamed = res.measures()
    expected = numpy_measures(res, driver)
    names = measure_names(driver=driver is not None)
    # The two-axle columns first, in order; then the per-axle ones (tests/test_vehicles.py).
    assert list(streamed)[:len(names)] == names
    assert all(k.endswith(("_axle1", "_axle2")) or "_axle1_" in k or "_axle2_" in k
               for k in list(streamed)[len(names):])
    for key, value in expected.items():
        assert streamed[key] == pytest.approx(value, rel=REL, abs=1e-300), key
    if road.startswith("krc"):
        assert streamed["hop_fraction_f"] > 0.0 and streamed["force_min_f_n"] == 0.0


def test_kernel_records_its_filters_outputs():
    """The weighted channels the kernel records are its filters' outputs at every step: equal
    to sosfilt of the recorded unweighted channels from t = 0 to 1e-11 of their peak (the
    kernel rounds each section as fused multiply-adds, sosfilt does not; the 0.4 Hz high pass
    remembers the rounding for ~500 samples; measured 0.5-0.9e-12)."""
    res = simulate(TRUCK, "medium", speed_kmh=80, duration_s=5.0, driver_offset_m=3.0)
    fs = res.sample_rate_hz
    for got, x, w in ((res.acc_bounce_wk_ms2, res.acc_bounce_ms2, "Wk"),
                      (res.acc_pitch_we_rads2, res.acc_pitch_rads2, "We"),
                      (res.acc_driver_wk_ms2, res.driver_acc_ms2(3.0), "Wk")):
        ref = causal(w, x, fs)
        assert np.max(np.abs(got - ref)) <= 1e-11 * np.max(np.abs(ref)), w


#: Position of the tire-force bounds among `kernel.integrate`'s arguments.
LIM_FORCE_ARG = ARGS.index("lim_force")


def _kernel_weighted(record_every: int = 1, force_limit_n: float | None = None):
    """The weighted rows of the kernel's record of a 2 s run (0.5 s run-in, a driver channel),
    every `record_every`-th step, its tire-force bound `force_limit_n` (a run that stops), and
    the kernel's status and step (each call prepares its own run: a fresh accumulator)."""
    run = prepare_run(TRUCK, "medium", speed_kmh=80, duration_s=2.0, run_in_s=0.5,
                      driver_offset_m=1.0, record_every=record_every)
    args = list(run.call.args)
    if force_limit_n is not None:
        args[LIM_FORCE_ARG] = np.full_like(args[LIM_FORCE_ARG], force_limit_n)
    rec, status, step, _index, _value = run.integrate(*args)
    return rec[-len(run.call.layout.signals):], status, step


@pytest.mark.parametrize("every", [7, 8])
def test_recorded_weighted_channels_at_every_record_step(every):
    """The filters' outputs come a step late (`stream_signal_pair`): the kernel writes each
    into its step's record slot one step later, and the last step's after the loop. Recording
    every 7th step (the last step not recorded) and every 8th (the last one recorded) gives,
    bit for bit, every 7th / 8th column of the record of every step."""
    full, status, _ = _kernel_weighted()
    assert status == STATUS_OK and np.isfinite(full).all()
    part, status, _ = _kernel_weighted(every)
    assert status == STATUS_OK
    np.testing.assert_array_equal(part, full[:, ::every])


def test_a_stopped_runs_weighted_channels_end_with_its_last_step():
    """A run stopped by a tire-force bound (10 % above the rear static load) records the
    weighted channels of every step it streamed, the last one's flushed after the loop, equal
    bit for bit to those of the run without the bound, and NaN after."""
    full, _, _ = _kernel_weighted()
    rear_static_n = model_of(TRUCK).tire_sets[1].load_n
    part, status, step = _kernel_weighted(force_limit_n=1.1 * rear_static_n)
    assert status == STATUS_TIRE_FORCE and 0 < step < full.shape[1] - 1
    np.testing.assert_array_equal(part[:, :step], full[:, :step])
    assert np.isnan(part[:, step:]).all()


#: Signals of any mix for the kernel's general stream: a row of two entries, a row of none and
#: an odd last one (pair 0 is read before the time loop, the others in it; `kernel.integrate`),
#: pair 0 weighted (two filter stages, passed as a constant) or not (one stage); or the first
#: signal alone (pair 0 with an idle partner).
MIXED_SIGNALS = [(("two", "Wk"), ("none", "We"), ("third", "Wd")),
                 (("two", None), ("none", None), ("third", "Wd")),
                 (("two", "Wk"),)]


@pytest.mark.parametrize("signals", MIXED_SIGNALS, ids=["weighted", "unweighted", "alone"])
def test_kernel_streams_signals_of_any_mix(signals):
    """The general kernel fed three signals of arbitrary mix rows (bounce 0.7 z'' - 1.3
    theta''; a row of zeros; 2 theta'' alone, an odd last signal), or the first alone: each
    signal's rms equals numpy's of the same mix of the recorded accelerations over the window
    (1e-12, as the module docstring; the mix rounds as fused multiply-adds in the kernel); the
    row of zeros gives 0 exactly; the weighted records equal sosfilt of those signals from
    t = 0 to 1e-11 of their peak (`test_kernel_records_its_filters_outputs`; an unweighted one,
    the signal, to 1e-12) and their weighted rms is numpy's of those records (1e-12)."""
    run = prepare_run(TRUCK, "medium", speed_kmh=80, duration_s=4.0, run_in_s=1.0)
    model, fs = run.call.model, 1.0 / run.span.dt_s
    n = model.n_dof
    rows = np.zeros((3, n))
    rows[0, model.dof("z")], rows[0, model.dof("theta")] = 0.7, -1.3
    rows[2, model.dof("theta")] = 2.0
    rows = rows[:len(signals)]
    layout = stream.stream_layout(run.call.layout.forces, signals, fs)
    base = int(run.call.layout.lay[stream.LAY_FORCE_BASE])
    refs = [run.call.acc[base + stream.FORCE_SLOTS * j + stream.F_REF]
            for j in range(len(layout.forces))]
    acc = layout.new_accumulator(refs)
    args = named_args(run.call.args)
    args.update(acc=acc, lay=layout.lay, coef=layout.coef, mix=rows.ravel())
    rec, status, *_ = run.integrate(*args.values())
    assert status == STATUS_OK
    lay = channel_layout(n, args["y_init"].size, len(model.tire_sets), len(signals))
    k0 = args["window_start"]
    x = rows @ rec[lay["acc"]]
    weighted = rec[lay["weighted"]]
    _, stats = stream.statistics(layout, acc)
    for i, (name, w) in enumerate(signals):
        assert stats[name].rms == pytest.approx(np.sqrt(np.mean(x[i, k0:] ** 2)), rel=REL)
        if w is None:
            assert np.max(np.abs(weighted[i] - x[i])) <= REL * max(np.max(np.abs(x[i])), 1e-300)
            assert math.isnan(stats[name].rms_weighted)
            continue
        ref = causal(w, x[i], fs)
        assert np.max(np.abs(weighted[i] - ref)) <= 1e-11 * max(np.max(np.abs(ref)), 1e-300)
        assert stats[name].rms_weighted == pytest.approx(
            np.sqrt(np.mean(weighted[i, k0:] ** 2)), rel=REL, abs=1e-300)
    assert stats["two"].rms > 0.0
    if len(signals) > 1:
        assert stats["none"].rms == 0.0 and not weighted[1].any()
        assert stats["third"].rms > 0.0


def test_record_false_gives_the_same_measures_and_no_channels():
    """record=False streams the same measures (identical floats) and keeps no channel: the
    arrays are empty and asking for one is an InputError naming the fix."""
    kw = dict(speed_kmh=80, duration_s=5.0, driver_offset_m=1.5, me_r_kgm=0.8)
    full, bare = simulate(TRUCK, "smooth", **kw), simulate(TRUCK, "smooth", record=False, **kw)
    assert bare.measures() == full.measures()
    assert bare.t_s.size == 0 and bare.force_f_n.size == 0 and not bare.recorded
    for call in (bare.to_pandas, bare.psd, bare.window, lambda: bare.measures(3.0)):
        with pytest.raises(InputError, match="record=True"):
            call()


def test_measures_at_another_driver_offset_come_from_the_records():
    """At the run's own offset `measures` returns the streamed values; at another offset it
    computes them from the recorded channels (`job_measures`), equal to numpy's (1e-12)."""
    res = simulate(TRUCK, "medium", speed_kmh=80, duration_s=8.0, driver_offset_m=1.0)
    other = res.measures(driver_offset_m=-2.0)
    expected = numpy_measures(res, -2.0)
    for key in ("rms_driver_ms2", "rms_driver_wk_ms2", "vdv_driver_wk_ms175", "dlc_r"):
        assert other[key] == pytest.approx(expected[key], rel=REL), key
    assert res.measures(driver_offset_m=1.0) == res.measures()


# --------------------------------------------------------------------------- the helpers
def test_layout_is_generic_over_channels():
    """Three force channels and five signals (two unweighted, Wk, Wd and Wc: no names or axles
    in the helpers) fed through `replay`: every statistic equals numpy's of the window; the
    weighted outputs equal sosfilt's from the first sample (3e-12 of their peak: the same
    recursion in two orders of rounding; on this random walk, whose drift the 0.4 Hz high-pass
    sections amplify, each is 1.1-2.0e-12 from an 80-bit evaluation, measured)."""
    fs, n, k0 = 1000.0, 20_000, 4_000
    rng = np.random.default_rng(11)
    forces = np.vstack([30e3 + 3e3 * rng.normal(size=n), np.maximum(5e3 * rng.normal(size=n), 0),
                        1e6 + rng.normal(size=n)])
    patches = np.abs(rng.normal(size=(3, n)))
    signals = rng.normal(size=(5, n)).cumsum(axis=1) * 0.01
    spec = (("a", None), ("b", "Wk"), ("c", "Wd"), ("d", None), ("e", "Wc"))
    layout = stream.stream_layout(("x", "y", "z"), spec, fs)
    acc = layout.new_accumulator((30e3, 1.0, 1e6))
    weighted = stream.replay(layout, acc, forces, patches, signals, k0)
    fstats, sstats = stream.statistics(layout, acc)
    for j, name in enumerate(("x", "y", "z")):
        f, p, s = forces[j, k0:], patches[j, k0:], fstats[name]
        assert s.mean_n == pytest.approx(f.mean(), rel=REL)
        assert s.std_n == pytest.approx(f.std(), rel=1e-10)  # z: std 1 of a 1e6 mean
        assert (s.max_n, s.min_n) == (f.max(), f.min())
        assert s.stress_factor == pytest.approx(np.mean(f**4) / f.mean() ** 4, rel=REL)
        assert s.hop_fraction == np.mean(f <= 0.0)
        assert s.patch_mean_m == pytest.approx(p.mean(), rel=REL)
        assert (s.patch_min_m, s.patch_max_m) == (p.min(), p.max())
    for i, (name, w) in enumerate(spec):
        x = signals[i]
        assert sstats[name].rms == pytest.approx(np.sqrt(np.mean(x[k0:] ** 2)), rel=REL)
        if w is None:
            assert math.isnan(sstats[name].rms_weighted)
            np.testing.assert_array_equal(weighted[i], x)
            continue
        y = causal(w, x, fs)
        assert np.max(np.abs(weighted[i] - y)) <= 3e-12 * np.max(np.abs(y))
        assert sstats[name].rms_weighted == pytest.approx(np.sqrt(np.mean(y[k0:] ** 2)), rel=REL)
        assert sstats[name].vdv_weighted == pytest.approx((np.sum(y[k0:] ** 4) / fs) ** 0.25,
                                                          rel=REL)


@pytest.mark.parametrize("n_window", [1, 3, 4, 127, 128, 129, 131, 3 * 128 + 7])
def test_force_buffers_sum_every_sample_once(n_window):
    """A force channel's samples are buffered and summed four at a time when the buffer of
    `FOLD_SAMPLES` is full or the stream closes, the last n % 4 one by one: over windows that
    end anywhere in a buffer and in a quad, every force and patch statistic equals numpy's of
    the window (moments 1e-12 relative: sums of a few hundred terms; the std 1e-10, the
    generic layout test's bound, measured 1.1e-15 here; extremes and hop count exactly), with
    the extremes and a hop placed in the last quad and the scalar rest, where
    a sample summed twice or left out would show. The samples before the window (k0 = 5) are
    not taken."""
    k0 = 5
    n = k0 + n_window
    rng = np.random.default_rng(n_window)
    forces = np.vstack([40e3 + 4e3 * rng.normal(size=n), 6e3 + 5e3 * rng.normal(size=n)])
    forces[1, -1] = -10.0  # a hop in the last sample
    forces[0, -1] = 90e3  # the maximum in the last sample
    forces[0, max(n - 4, k0)] = 1e3  # the minimum in the last quad (or sample)
    forces[:, :k0] = 1e9  # outside the window: must not count
    patches = np.abs(rng.normal(size=(2, n)))
    patches[:, :k0] = 1e3
    layout = stream.stream_layout(("a", "b"), (("x", None),), 1000.0)
    acc = layout.new_accumulator((40e3, 6e3))
    stream.replay(layout, acc, forces, patches, rng.normal(size=(1, n)), k0)
    fstats, _ = stream.statistics(layout, acc)
    for j, name in enumerate(("a", "b")):
        f, p, st = forces[j, k0:], patches[j, k0:], fstats[name]
        assert st.mean_n == pytest.approx(f.mean(), rel=REL)
        assert st.std_n == pytest.approx(f.std(), rel=1e-10)
        if f.mean() > 0.0:
            assert st.stress_factor == pytest.approx(np.mean(f**4) / f.mean() ** 4, rel=REL)
        else:  # one sample, the hop: no stress factor of a mean force <= 0
            assert math.isnan(st.stress_factor)
        assert (st.max_n, st.min_n, st.hop_fraction) == (f.max(), f.min(), np.mean(f <= 0.0))
        assert st.patch_mean_m == pytest.approx(p.mean(), rel=REL)
        assert (st.patch_min_m, st.patch_max_m) == (p.min(), p.max())


@njit(cache=False)
def _plain_sum(values):
    total = 0.0
    for v in values:
        total += v
    return total


def test_compensated_sums_keep_a_long_window_exact():
    """Four million samples of a force 1e-3 above its reference with a 1e-4 ripple (the
    variance then cancels by a factor of 100 in S2/n - (S1/n)^2) and of a signal of mean 1e4
    with a 1e-2 ripple: the streamed std and rms equal those of exactly rounded sums
    (`math.fsum` of the same terms) to 1e-13 and 1e-15 relative; plain running sums of the same
    terms miss by more (measured 2e-12 and 4e-14), so the compensation is what holds them."""
    n = 4_000_000
    rng = np.random.default_rng(2)
    ref = 50e3
    f = ref * (1.001 + 1e-4 * rng.normal(size=n))
    x = 1e4 + 1e-2 * rng.normal(size=n)
    layout = stream.stream_layout(("f",), (("x", None),), 1000.0)
    acc = layout.new_accumulator((ref,))
    stream.replay(layout, acc, f[None, :], np.zeros((1, n)), x[None, :], 0)
    fstats, sstats = stream.statistics(layout, acc)
    d = f * (1.0 / ref) - 1.0

    def std(s1, s2):
        return ref * math.sqrt(s2 / n - (s1 / n) ** 2)

    exact_std = std(math.fsum(d), math.fsum(d * d))
    exact_rms = math.sqrt(math.fsum(x * x) / n)
    assert fstats["f"].std_n == pytest.approx(exact_std, rel=1e-13)
    assert sstats["x"].rms == pytest.approx(exact_rms, rel=1e-15)
    plain_std = std(_plain_sum(d), _plain_sum(d * d))
    plain_rms = math.sqrt(_plain_sum(x * x) / n)
    assert abs(plain_std / exact_std - 1) > 1e-13 or abs(plain_rms / exact_rms - 1) > 1e-15


def _helpers_once(acc, lay, coef):
    ya, yb = stream.stream_signal_pair(acc, lay, coef, 0, 1.0, 0.5, 127, 0)
    stream.stream_force(acc, lay, 0, 2.0, 127, 0)
    stream.stream_patch(acc, lay, 0, 0.1, 127, 0)
    stream.stream_count(acc, lay, 127, 0)
    fa, fb = stream.stream_flush_pair(acc, lay, coef, 0, 131, 0)
    stream.stream_close(acc, lay, 131, 0)
    return ya + yb + fa + fb


def test_helpers_do_not_allocate():
    """The per-sample helpers compile to code without a call into numba's allocator."""
    layout = stream.stream_layout(("f",), (("x", "Wk"), ("y", "We")), 1000.0)
    acc = layout.new_accumulator()
    assert not llvm_allocates(_helpers_once, acc, np.array(layout.lay), np.array(layout.coef))


def test_layout_rejects_a_rate_too_low_for_its_weighting():
    with pytest.raises(InputError, match="Wk"):
        stream.stream_layout(("f",), (("x", "Wk"),), 200.0)
    with pytest.raises(InputError, match="weighting"):
        stream.stream_layout((), (("x", "Wq"),), 1000.0)


def test_job_measures_equals_numpy_on_whole_records():
    """`job_measures` (the replay) on a recorded run equals numpy's statistics (1e-12)."""
    res = simulate(TRUCK, "rough", speed_kmh=60, duration_s=6.0, me_f_kgm=0.5)
    m = job_measures(
        sample_rate_hz=res.sample_rate_hz, force_f_n=res.force_f_n, force_r_n=res.force_r_n,
        acc_bounce_ms2=res.acc_bounce_ms2, acc_pitch_rads2=res.acc_pitch_rads2,
        patch_length_f_m=res.patch_length_f_m, patch_length_r_m=res.patch_length_r_m,
        window_start=res.window_start)
    for key, value in numpy_measures(res).items():
        assert m[key] == pytest.approx(value, rel=REL), key


# --------------------------------------------------------------------------- memory
def _peak_rss_growth_mb(run) -> float:
    """Largest growth of this process's resident set (MB) while `run()` runs in a thread (the
    kernel releases the GIL), sampled every millisecond, the result kept alive."""
    psutil = pytest.importorskip("psutil")
    proc = psutil.Process()
    base = proc.memory_info().rss
    peak = base
    box = []
    th = threading.Thread(target=lambda: box.append(run()))
    th.start()
    while th.is_alive():
        peak = max(peak, proc.memory_info().rss)
        time.sleep(0.001)
    th.join()
    peak = max(peak, proc.memory_info().rss)
    assert box, "the job did not finish"
    return (peak - base) / 2**20


@pytest.mark.slow
def test_memory_of_a_job_without_records_does_not_grow_with_duration():
    """A 600 s job with record=False peaks at the same resident memory as a 60 s one (growth
    below 4 MB each, while its channels would take 600 001 x 19 x 8 B = 87 MB); the same 600 s
    job recording its channels grows by more than 60 MB, so the measurement can see it. The
    road (10.3 km at 0.1 m) is prepared before the measurement; measured during development:
    +0.0 / +0.1 MB without records, +92 MB with."""
    road = synthesize_iso8608(length_m=10_300.0, seed=3, road_class="B", spacing_m=0.1)
    kw = dict(speed_kmh=60.0, run_in_s=3.0, tire_model="point")
    simulate(TRUCK, road, duration_s=5.0, record=False, **kw)  # compile, prepare the road
    simulate(TRUCK, road, duration_s=5.0, **kw)
    short = _peak_rss_growth_mb(lambda: simulate(TRUCK, road, duration_s=57.0, record=False,
                                                 **kw).measures())
    long = _peak_rss_growth_mb(lambda: simulate(TRUCK, road, duration_s=597.0, record=False,
                                                **kw).measures())
    recorded = _peak_rss_growth_mb(lambda: simulate(TRUCK, road, duration_s=597.0,
                                                    **kw).t_s.size)
    print(f"RSS growth: 60 s {short:.1f} MB, 600 s {long:.1f} MB, 600 s recorded "
          f"{recorded:.1f} MB")
    assert short < 4.0 and long < 4.0
    assert recorded > 60.0

"""Causal digital ISO 2631-1 weightings (`truckride_sweep.measures.filters`) against references.

Sources of the expected numbers
-------------------------------
- The analog response H(j 2 pi f) of ISO 2631-1:1997 Annex A, `iso2631.weighting_response`
  (itself checked against the standard's tables and the docs/model.md form in test_iso2631.py).
- The tolerance of the digital design (docs/model.md section 7, issue 12): magnitude within
  1 % and phase within 2 deg from 0.5 to 40 Hz, magnitude within 3 % from 40 to 80 Hz.
- ISO 2631-1:1997 Tables 3 and 4 (factors x 1000 at the nominal one-third-octave centres),
  the transcription and source given in test_iso2631.py, imported from there.
- The analog causal filter's output on a whole record: the record zero-padded to at least four
  times its length and 30 s past its end, times H(j 2 pi f) in the frequency domain, truncated
  back (slowest analog mode: the 0.4 Hz high pass, exp(-1.78 t), 2e-23 after 30 s).
- The recursion of `scipy.signal.sosfilt` for the per-sample numba update.

Run ``python tests/test_filters.py`` to print the error curves, the scan for the lowest
supported rates and the simulated-truck comparison.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from scipy import signal as sps
from scipy.fft import next_fast_len
from test_iso2631 import ISO_TABLE, NOMINAL_HZ

from truckride_sweep.core.errors import InputError
from truckride_sweep.measures import filters as filt
from truckride_sweep.measures.iso2631 import WEIGHTINGS, weighted_rms, weighting_response

NAMES = ["Wk", "We", "Wd", "Wc"]
#: Rates at which the error curves are checked (with each weighting's own minimum).
RATES_HZ = [250.0, 500.0, 1000.0, 2000.0, 4000.0]
#: One-third-octave-aligned bands of the error curve, Hz.
BANDS_HZ = [(0.5, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, 8.0), (8.0, 16.0), (16.0, 31.5),
            (31.5, 40.0), (40.0, 63.0), (63.0, 80.0)]  # fmt: skip
#: Dense grid of the tolerance check (the same one found the minimum rates).
GRID_HZ = np.unique(np.r_[np.geomspace(0.5, 80.0, 2001), np.linspace(0.5, 80.0, 2001)])


def _tolerance(f_hi: float) -> tuple[float, float | None]:
    """(relative magnitude tolerance, phase tolerance in deg or None) of a band ending at f_hi."""
    return (0.01, 2.0) if f_hi <= 40.0 else (0.03, None)


def response_errors(name: str, fs: float, f_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """|H_d| / |H_a| - 1 and arg(H_d / H_a) in degrees of the design against Annex A."""
    _, hd = sps.sosfreqz(filt._design(name, fs), worN=f_hz, fs=fs)
    ratio = hd / weighting_response(name, f_hz)
    return np.abs(ratio) - 1.0, np.degrees(np.angle(ratio))


def within_tolerance(name: str, fs: float) -> bool:
    mag, phase = response_errors(name, fs, GRID_HZ)
    low = GRID_HZ <= 40.0
    return bool(
        np.max(np.abs(mag[low])) <= 0.01
        and np.max(np.abs(phase[low])) <= 2.0
        and np.max(np.abs(mag)) <= 0.03
    )


def lowest_supported_rate(name: str, lo_hz: int = 150, hi_hz: int = 300) -> float:
    """The scan behind `MIN_SAMPLE_RATE_HZ`: lowest integer rate in [lo, hi] Hz from which every
    integer rate up to hi is within tolerance."""
    passing = [within_tolerance(name, float(fs)) for fs in range(lo_hz, hi_hz + 1)]
    assert passing[-1], f"{name} fails at {hi_hz} Hz"
    first = len(passing) - 1
    while first > 0 and passing[first - 1]:
        first -= 1
    return float(lo_hz + first)


def analog_causal_reference(name: str, x: np.ndarray, fs: float) -> np.ndarray:
    """Output of the analog Annex A filter started from rest at the record's first sample: the
    record zero-padded (at least 4 times its length and 30 s past its end, so the circular
    wrap-around of the response has decayed below 1e-20), times H(j 2 pi f), truncated back."""
    n = x.size
    m = next_fast_len(max(4 * n, n + int(30.0 * fs)), real=True)
    spec = np.fft.rfft(x, m) * weighting_response(name, np.fft.rfftfreq(m, 1.0 / fs))
    return np.fft.irfft(spec, m)[:n]


def _rms(y: np.ndarray) -> float:
    return float(np.sqrt(np.mean(y * y)))


# ------------------------------------------------------------------ design against Annex A


@pytest.mark.parametrize("name", NAMES)
def test_analog_sections_multiply_to_annex_a_response(name):
    """The design starts from Hh Hl Ht Hs as separate sections; their product is the module
    iso2631 response to 1e-12 relative (0.01 to 500 Hz)."""
    f = np.geomspace(0.01, 500.0, 300)
    s = 2j * np.pi * f
    h = np.ones_like(s)
    for b, a in filt._analog_sections(WEIGHTINGS[name]):
        h *= np.polyval(b, s) / np.polyval(a, s)
    np.testing.assert_allclose(h, weighting_response(name, f), rtol=1e-12)


@pytest.mark.parametrize("band", BANDS_HZ, ids=[f"{a:g}-{b:g}Hz" for a, b in BANDS_HZ])
@pytest.mark.parametrize("fs", ["min", *RATES_HZ], ids=lambda v: f"fs{v}")
@pytest.mark.parametrize("name", NAMES)
def test_error_curve(name, fs, band):
    """Error curve of the digital design against the analog Annex A response, band by band
    (GRID_HZ: 2001 log-spaced plus 2001 evenly spaced points over 0.5-80 Hz): within 1 % and
    2 deg up to 40 Hz, 3 % from 40 to 80 Hz (docs/model.md section 7). The assertion message
    carries the band's maximum errors; run the module as a script for the whole table."""
    fs = filt.MIN_SAMPLE_RATE_HZ[name] if fs == "min" else fs
    lo, hi = band
    f = GRID_HZ[(GRID_HZ >= lo) & (GRID_HZ <= hi)]
    mag, phase = response_errors(name, fs, f)
    mag_tol, phase_tol = _tolerance(hi)
    i, j = np.argmax(np.abs(mag)), np.argmax(np.abs(phase))
    msg = (
        f"{name} at {fs:g} Hz, {lo:g}-{hi:g} Hz: max |magnitude error| {100 * abs(mag[i]):.4f} % "
        f"at {f[i]:.2f} Hz, max |phase error| {abs(phase[j]):.4f} deg at {f[j]:.2f} Hz"
    )
    print(msg)
    assert abs(mag[i]) <= mag_tol, msg
    if phase_tol is not None:
        assert abs(phase[j]) <= phase_tol, msg


@pytest.mark.parametrize("fs", [1000.0, 2000.0, 4000.0])
@pytest.mark.parametrize("name", NAMES)
def test_design_margin_at_the_default_rate_and_above(name, fs):
    """At 1 kHz (dt = 1 ms) and above the design is far inside the tolerance: magnitude within
    0.02 % and phase within 0.05 deg over 0.5-80 Hz (measured at 1 kHz: 0.0073 %, 0.020 deg for
    Wk; a plain bilinear cascade gives 3.4 % at 80 Hz, prewarping Hl at 100 Hz 1.0 deg)."""
    mag, phase = response_errors(name, fs, GRID_HZ)
    assert np.max(np.abs(mag)) <= 2e-4, np.max(np.abs(mag))
    assert np.max(np.abs(phase)) <= 0.05, np.max(np.abs(phase))


@pytest.mark.parametrize("fs", ["min", 500.0, 1000.0, 4000.0], ids=lambda v: f"fs{v}")
@pytest.mark.parametrize("name", NAMES)
def test_no_gain_above_the_band(name, fs):
    """From 80 Hz to the Nyquist rate, where the fit does not reach, the digital magnitude never
    exceeds the analog band-edge value |H(80 Hz)| by more than the 3 % allowed at 80 Hz (so no
    content above the band is amplified beyond the band edge; measured: the maximum is at 80 Hz,
    1.030 |H(80 Hz)| at the minimum rates, 0.9991 at 500 Hz); from 1 kHz up it stays below the
    analog |H(f)| itself within 0.1 % (measured at most 0.99993 |H(f)|)."""
    fs = filt.MIN_SAMPLE_RATE_HZ[name] if fs == "min" else fs
    f = np.linspace(80.0, 0.999 * fs / 2.0, 2000)
    _, hd = sps.sosfreqz(filt._design(name, fs), worN=f, fs=fs)
    ha = np.abs(weighting_response(name, f))
    assert np.max(np.abs(hd)) <= 1.03 * ha[0], np.max(np.abs(hd)) / ha[0]
    if fs >= 1000.0:
        assert np.max(np.abs(hd) / ha) <= 1.001, np.max(np.abs(hd) / ha)


@pytest.mark.parametrize("name", NAMES)
def test_dc_is_blocked_exactly(name):
    """Annex A has H(0) = 0 (the 0.4 Hz high pass): the digital Hh keeps its double zero at
    z = 1 exactly, so the response at 0 Hz is 0.0 and a constant input (gravity, a static
    offset) leaves below 1e-12 of itself after 30 s (slowest mode exp(-1.78 t): 3e-24)."""
    sos = filt.weighting_sos(name, 1000.0)
    _, h0 = sps.sosfreqz(sos, worN=[0.0], fs=1000.0)
    assert h0[0] == 0.0
    y = filt.weight_causal(name, np.full(31_000, 9.81), 1000.0)
    assert np.max(np.abs(y[30_000:])) < 1e-12 * 9.81


@pytest.mark.parametrize("fs", ["min", 500.0, 1000.0, 2000.0, 4000.0], ids=lambda v: f"fs{v}")
@pytest.mark.parametrize("name", NAMES)
def test_published_tables(name, fs):
    """|H_d| at the nominal third-octave centres 0.5-80 Hz matches ISO 2631-1:1997 Table 3 (Wk,
    Wd) and Table 4 (We, Wc) within the table's rounding (half a unit of its last printed digit:
    0.5 of the x1000 integers, 0.05 of the values printed with one decimal) plus the design
    tolerance (1 % up to 40 Hz, 3 % above). Table 3's Wd(10 Hz) = 212 is a misprint for 202
    (see test_iso2631.test_magnitude_matches_published_tables) and is checked as 202."""
    fs = filt.MIN_SAMPLE_RATE_HZ[name] if fs == "min" else fs
    f = np.array(NOMINAL_HZ)
    table = np.array(ISO_TABLE[name], dtype=float)
    rounding = np.where(table >= 100.0, 0.5, 0.05)
    if name == "Wd":
        table[NOMINAL_HZ.index(10.0)] = 253.0 * 8.0 / 10.0
    _, hd = sps.sosfreqz(filt._design(name, fs), worN=f, fs=fs)
    got = 1000.0 * np.abs(hd)
    tol = rounding + np.where(f <= 40.0, 0.01, 0.03) * table
    worst = int(np.argmax(np.abs(got - table) / tol))
    assert np.all(np.abs(got - table) <= tol), (
        f"{name} at {fs:g} Hz: {f[worst]:g} Hz gives {got[worst]:.2f}, table {table[worst]:g}"
    )


def test_design_is_repeatable_and_cached():
    """Closed-form design: a fresh computation gives bit-identical coefficients; the public
    arrays are the cached read-only ones."""
    fresh = filt._design.__wrapped__("Wk", 1000.0)
    assert np.array_equal(fresh, filt.weighting_sos("Wk", 1000.0))
    assert filt.weighting_sos("wk", 1000) is filt.weighting_sos("Wk", 1000.0)
    assert not filt.weighting_sos("We", 1000.0).flags.writeable
    flat = filt.weighting_coefficients("Wk", 1000.0)
    assert not flat.flags.writeable and flat.size == 5 * 4
    np.testing.assert_array_equal(flat.reshape(4, 5)[:, 3:], fresh[:, 4:])


# ------------------------------------------------------------------ lowest sampling rate


@pytest.mark.parametrize("name", NAMES)
def test_minimum_rate_is_the_scan_result(name):
    """MIN_SAMPLE_RATE_HZ is the lowest rate of the 1 Hz scan (150-300 Hz) that meets the
    tolerance: it passes, 1 Hz below fails, and rates up to 100 kHz pass."""
    low = filt.MIN_SAMPLE_RATE_HZ[name]
    assert lowest_supported_rate(name) == low
    assert within_tolerance(name, low)
    assert not within_tolerance(name, low - 1.0)
    for fs in np.geomspace(300.0, 1e5, 12):
        assert within_tolerance(name, float(fs)), fs


@pytest.mark.parametrize("name", NAMES)
def test_check_sample_rate(name):
    """The minimum passes; just below raises one sentence naming the weighting, the rate, the
    minimum and the fix, with a dt_s bound that really gives a supported rate."""
    low = filt.MIN_SAMPLE_RATE_HZ[name]
    filt.check_sample_rate(name, low)
    filt.check_sample_rate(name.lower(), 1000.0)
    with pytest.raises(InputError) as err:
        filt.check_sample_rate(name, low - 0.5)
    msg = str(err.value)
    assert name in msg and f"{low - 0.5:g} Hz" in msg and f"{low:g} Hz" in msg
    assert msg.count(". ") == 0 and msg.endswith(" s.")
    dt_max = float(msg.split("dt_s <= ")[1].removesuffix(" s."))
    filt.check_sample_rate(name, 1.0 / dt_max)
    with pytest.raises(InputError):
        filt.weight_causal(name, np.zeros(100), low - 1.0)


@pytest.mark.parametrize(
    "call",
    [
        lambda: filt.check_sample_rate("Wz", 1000.0),
        lambda: filt.check_sample_rate("Wk", 0.0),
        lambda: filt.check_sample_rate("Wk", "fast"),
        lambda: filt.weighting_sos("Wk", 100.0),
        lambda: filt.weight_causal("Wk", [1.0, np.nan, 2.0], 1000.0),
        lambda: filt.weight_causal("Wk", np.ones((3, 3)), 1000.0),
        lambda: filt.weight_causal("Wk", [1.0], 1000.0),
    ],
)
def test_bad_input_raises_input_error(call):
    with pytest.raises(InputError):
        call()


# ------------------------------------------------------------------ time domain


def _narrow_band(rng, n, fs, fc):
    b, a = sps.iirpeak(fc, 20.0, fs=fs)
    return sps.lfilter(b, a, rng.normal(size=n))


def _truck_like(rng, n, fs):
    """Random bounce-like record: 1.5 Hz body mode (5 % damping) plus a 12 Hz wheel-hop mode."""
    f = np.fft.rfftfreq(n, 1.0 / fs)
    shape = np.abs(1 / (1 - (f / 1.5) ** 2 + 0.1j * f / 1.5)) + 0.3 * np.abs(
        1 / (1 - (f / 12) ** 2 + 0.6j * f / 12)
    )
    return np.fft.irfft((rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) * shape, n)


SIGNALS = ["white", "truck-like", "nb0.63", "nb2.5", "nb8", "nb16", "nb31.5", "nb63", "sines"]


def _synthetic(kind: str, fs: float) -> np.ndarray:
    rng = np.random.default_rng(SIGNALS.index(kind) + 11)
    n = int(23.0 * fs)
    if kind == "white":
        return rng.normal(size=n)
    if kind == "truck-like":
        return _truck_like(rng, n, fs)
    if kind.startswith("nb"):
        return _narrow_band(rng, n, fs, float(kind[2:]))
    t = np.arange(n) / fs  # two sines that do not fit the record, one near the band edge
    return np.sin(2 * np.pi * 1.37 * t) + np.sin(2 * np.pi * 61.3 * t + 1.0)


@pytest.mark.parametrize("fs", [500.0, 1000.0, 2000.0])
@pytest.mark.parametrize("kind", SIGNALS)
@pytest.mark.parametrize("name", ["Wk", "We"])
def test_causal_rms_matches_analog_reference_on_synthetic_records(name, kind, fs):
    """23 s records from rest (white noise to the Nyquist rate, a truck-like spectrum,
    narrow-band noise Q = 20 at 0.63-63 Hz, two off-bin sines): the weighted rms after a 3 s
    run-in agrees with the analog causal filter's within 0.5 % (issue 12); measured worst
    0.015 % (31.5 Hz narrow band at 500 Hz), 0.004 % at 1 kHz."""
    x = _synthetic(kind, fs)
    k = int(3.0 * fs)
    ref = _rms(analog_causal_reference(name, x, fs)[k:])
    got = _rms(filt.weight_causal(name, x, fs)[k:])
    assert got == pytest.approx(ref, rel=0.005), f"{got / ref - 1:+.4%}"


@pytest.fixture(scope="module", params=[100.0, 60.0], ids=lambda v: f"{v:g}kmh")
def truck_run(request):
    from truckride_sweep.model.simulate import simulate

    return simulate(road="cz-sorel-1", speed_kmh=request.param)


def truck_comparison(run) -> dict[str, tuple[float, float, float]]:
    """(analog causal reference, causal digital, old periodic window) weighted rms: We on the
    pitch acceleration, Wk on the bounce acceleration."""
    fs, k = run.sample_rate_hz, run.window_start
    out = {}
    for name, channel in (("We", run.acc_pitch_rads2), ("Wk", run.acc_bounce_ms2)):
        ref = _rms(analog_causal_reference(name, channel, fs)[k:])
        got = _rms(filt.weight_causal(name, channel, fs)[k:])
        out[name] = (ref, got, weighted_rms(name, channel[k:], fs, method="periodic"))
    return out


@pytest.mark.slow
def test_causal_rms_matches_analog_reference_on_a_simulated_truck(truck_run):
    """The default truck on the measured road cz-sorel-1 at 100 and 60 km/h (dt = 1 ms, run-in
    3 s): We-weighted pitch and Wk-weighted bounce rms over the metric window, both filters run
    from t = 0, agree with the analog causal reference within 0.5 % (issue 12). Measured, digital
    against reference: -0.001 % in all four cases (100 km/h: We 0.28846 rad/s^2, Wk 0.79696
    m/s^2; 60 km/h: We 0.16470, Wk 0.60781), while the old periodic weighting of the window alone
    gives 0.28045 (-2.78 %), 0.79886 (+0.24 %), 0.16296 (-1.06 %), 0.60742 (-0.06 %)."""
    for name, (ref, got, periodic) in truck_comparison(truck_run).items():
        print(f"{name}: reference {ref:.5f}, causal digital {got:.5f}, periodic {periodic:.5f}")
        assert got == pytest.approx(ref, rel=0.005), (name, got / ref - 1.0)


# ------------------------------------------------------------------ numba per-sample update


@njit(cache=False)
def _stream_pair(coef, xa, xb):
    """A jitted time loop calling the per-sample update, as the kernel does: each call returns
    the previous sample's outputs, a last call with zero input the last sample's."""
    n_stages = coef.size // filt.PAIR_COEFS
    state = np.zeros(filt.pair_state_size(n_stages))
    ya, yb = np.empty_like(xa), np.empty_like(xb)
    for i in range(xa.size):
        a, b = filt.sos_pair_step_at(coef, 0, state, 0, n_stages, xa[i], xb[i])
        if i > 0:
            ya[i - 1], yb[i - 1] = a, b
    ya[-1], yb[-1] = filt.sos_pair_step_at(coef, 0, state, 0, n_stages, 0.0, 0.0)
    return ya, yb


@njit(cache=False)
def _stream_packed(coef, c2, stages, x1, x2, x3, x4):
    """Two pairs of filters packed in one coefficient array (the second pair's from index
    `c2`) and one state array (in the other order), advanced together sample by sample."""
    n1, n2 = stages[0], stages[1]
    s1 = filt.pair_state_size(n2)
    state = np.zeros(s1 + filt.pair_state_size(n1))
    y1, y2, y3, y4 = np.empty_like(x1), np.empty_like(x2), np.empty_like(x3), np.empty_like(x4)
    for i in range(x1.size + 1):
        last = i == x1.size
        a, b = filt.sos_pair_step_at(coef, 0, state, s1, n1, 0.0 if last else x1[i],
                                     0.0 if last else x2[i])
        c, d = filt.sos_pair_step_at(coef, c2, state, 0, n2, 0.0 if last else x3[i],
                                     0.0 if last else x4[i])
        if i > 0:
            y1[i - 1], y2[i - 1], y3[i - 1], y4[i - 1] = a, b, c, d
    return y1, y2, y3, y4


def _coefficients(name, fs):
    return None if name is None else filt.weighting_coefficients(name, fs)


#: Lane pairs: two weightings of different lengths (the shorter padded), the same one twice,
#: and a weighting beside no filter (which passes its input through).
PAIRS = [("Wk", "We"), ("Wd", "Wc"), ("Wk", "Wk"), ("We", None), (None, "Wk")]


@pytest.mark.parametrize("pair", PAIRS, ids=lambda p: f"{p[0]}-{p[1]}")
def test_per_sample_update_equals_whole_record(pair):
    """The numba two-lane per-sample update inside a jitted loop gives, lane by lane,
    `weight_causal`'s output (scipy sosfilt, the same recursion rounded in another order) to
    3e-12 of the output's peak, on 60 s of truck-like noise (measured: 0.7-1.6e-12; each of
    the two is within 1.6e-12 of an 80-bit evaluation, next test); a lane without a filter
    returns its input exactly."""
    fs = 1000.0
    rng = np.random.default_rng(3)
    x = [_truck_like(rng, 60_000, fs) for _ in pair]
    coef = filt.pair_coefficients(*(_coefficients(name, fs) for name in pair))
    got = _stream_pair(coef, *x)
    for name, xi, yi in zip(pair, x, got, strict=True):
        if name is None:
            np.testing.assert_array_equal(yi, xi)
            continue
        ref = filt.weight_causal(name, xi, fs)
        assert np.max(np.abs(yi - ref)) <= 3e-12 * np.max(np.abs(ref)), name


def _sosfilt_extended(name, x, fs):
    """The recursion of `sos_pair_step_at` in numpy's long double (80-bit on x86-64, 64-bit
    mantissa): a reference 2^11 times finer than float64, rounded to float64 at the end."""
    y = np.asarray(x, dtype=np.longdouble)
    for b0, b1, b2, a1, a2 in filt.weighting_coefficients(name, fs).reshape(-1, 5).astype(
            np.longdouble):
        s1 = s2 = np.longdouble(0.0)
        out = np.empty_like(y)
        for n, v in enumerate(y):
            out[n] = o = b0 * v + s1
            s1 = b1 * v - a1 * o + s2
            s2 = b2 * v - a2 * o
        y = out
    return y.astype(np.float64)


def test_per_sample_update_against_extended_precision():
    """Both lanes of Wk-We and Wd-Wc within 2e-12 of their output's peak of the same recursion
    in extended precision, on 20 s of truck-like noise (measured: 0.4-1.5e-12; sosfilt
    0.5-1.0e-12): the filter's own rounding, amplified by its poles near z = 1 (0.4 Hz
    high-pass at 1 kHz), not a fault of the two-lane form."""
    assert np.finfo(np.longdouble).nmant >= 63, "the reference needs an 80-bit long double"
    fs = 1000.0
    rng = np.random.default_rng(5)
    for pair in (("Wk", "We"), ("Wd", "Wc")):
        x = [_truck_like(rng, 20_000, fs) for _ in pair]
        coef = filt.pair_coefficients(*(filt.weighting_coefficients(n, fs) for n in pair))
        got = _stream_pair(coef, *x)
        for name, xi, yi in zip(pair, x, got, strict=True):
            ref = _sosfilt_extended(name, xi, fs)
            assert np.max(np.abs(yi - ref)) <= 2e-12 * np.max(np.abs(ref)), name


def _lane_sections(c, lane):
    """The sections of one lane of `pair_coefficients`' stages, in cascade order."""
    q = c.reshape(-1, 5, 2, 2)  # (stage, coefficient, half, lane)
    return np.concatenate([q[:, :, 0, lane], q[:, :, 1, lane]])


def test_pair_coefficients_layout_and_pad():
    """Per stage v of M, b0, b1, b2, -a1, -a2, each as (lane 0 section v, lane 1 section v,
    lane 0 section v + M, lane 1 section v + M); the shorter filter (We, 3 sections) gets an
    identity fourth section, a missing one identity sections only, and a pair has at least
    one stage (two sections a lane)."""
    wk, we = filt.weighting_coefficients("Wk", 1000.0), filt.weighting_coefficients("We", 1000.0)
    c = filt.pair_coefficients(wk, we)
    assert c.size == 2 * filt.PAIR_COEFS
    np.testing.assert_array_equal(c.reshape(2, 5, 2, 2)[1, :, 0, 0], wk.reshape(4, 5)[1]
                                  * [1.0, 1.0, 1.0, -1.0, -1.0])  # stage 1: sections 1 and 3
    sign = np.array([1.0, 1.0, 1.0, -1.0, -1.0])
    np.testing.assert_array_equal(_lane_sections(c, 0), wk.reshape(4, 5) * sign)
    np.testing.assert_array_equal(_lane_sections(c, 1)[:3], we.reshape(3, 5) * sign)
    np.testing.assert_array_equal(_lane_sections(c, 1)[3], [1.0, 0.0, 0.0, 0.0, 0.0])
    alone = filt.pair_coefficients(None, we)
    np.testing.assert_array_equal(_lane_sections(alone, 0), np.tile([1.0, 0, 0, 0, 0], (4, 1)))
    none = filt.pair_coefficients(None, None)
    assert none.size == filt.PAIR_COEFS
    np.testing.assert_array_equal(_lane_sections(none, 1), np.tile([1.0, 0, 0, 0, 0], (2, 1)))


def test_packed_filters_and_states():
    """Two pairs (Wk with We, Wd with Wc) sharing one coefficient array and one state array
    (offsets in floats; the states stored in the other order) equal their separate
    whole-record outputs to 3e-12 of the peak (as the previous test)."""
    fs = 1000.0
    rng = np.random.default_rng(4)
    x = [_truck_like(rng, 20_000, fs) for _ in range(4)]
    names = ("Wk", "We", "Wd", "Wc")
    c1 = filt.pair_coefficients(*(filt.weighting_coefficients(n, fs) for n in names[:2]))
    c2 = filt.pair_coefficients(*(filt.weighting_coefficients(n, fs) for n in names[2:]))
    stages = np.array([c1.size, c2.size]) // filt.PAIR_COEFS
    got = _stream_packed(np.concatenate([c1, c2]), c1.size, stages, *x)
    for yi, name, xi in zip(got, names, x, strict=True):
        ref = filt.weight_causal(name, xi, fs)
        assert np.max(np.abs(yi - ref)) <= 3e-12 * np.max(np.abs(ref)), name


#: Cascades of other lengths than an ISO weighting's (a pair of those has two stages, which the
#: general kernel passes as a constant; other counts it passes as they are): none (one stage
#: of identities), We then Wd (six sections: three stages), Wk then We (seven: four); each
#: with its number of stages.
CASCADES = [(((), ()), 1), ((("We", "Wd"), ()), 3), ((("Wk", "We"), ("Wc",)), 4)]


@pytest.mark.parametrize(("cascades", "n_stages"), CASCADES,
                         ids=["1-stage", "3-stage", "4-stage"])
def test_any_number_of_stages_equals_the_cascade(cascades, n_stages):
    """Pairs of one, three and four stages give, lane by lane, scipy's sosfilt of the same
    sections in order (3e-12 of the output's peak, as `test_per_sample_update_equals_whole_
    record`; no sections: the input itself, exactly)."""
    fs = 1000.0
    rng = np.random.default_rng(6)
    x = [_truck_like(rng, 20_000, fs) for _ in cascades]
    flat = [np.concatenate([filt.weighting_coefficients(w, fs) for w in names]) if names
            else None for names in cascades]
    coef = filt.pair_coefficients(*flat)
    assert coef.size // filt.PAIR_COEFS == n_stages
    got = _stream_pair(coef, *x)
    for c, xi, yi in zip(flat, x, got, strict=True):
        if c is None:
            np.testing.assert_array_equal(yi, xi)
            continue
        b_a = c.reshape(-1, 5)
        sos = np.hstack([b_a[:, :3], np.ones((b_a.shape[0], 1)), b_a[:, 3:]])
        ref = sps.sosfilt(sos, xi)
        assert np.max(np.abs(yi - ref)) <= 3e-12 * np.max(np.abs(ref))


def llvm_allocates(func, *args) -> bool:
    """Whether the LLVM of `func` (compiled fresh, uncached, for `args`) calls numba's allocator
    (NRT_MemInfo_alloc*); cached code cannot be inspected, so a new dispatcher is built."""
    fresh = njit(cache=False)(func)
    fresh(*args)
    return any("NRT_MemInfo_alloc" in ir for ir in fresh.inspect_llvm().values())


def _one_update(coef, state, x):
    ya, yb = filt.sos_pair_step_at(coef, 0, state, 0, 2, x, x)
    return ya + yb


def _allocating(coef, state, x):
    return np.empty(3)[0] * 0.0 + x


def test_per_sample_update_does_not_allocate():
    """The compiled update contains no call into numba's allocator; the check finds the call in
    a function that does allocate (so it can fail)."""
    wk = filt.weighting_coefficients("Wk", 1000.0)
    coef = filt.pair_coefficients(wk, wk)
    state = np.zeros(filt.pair_state_size(2))
    assert not llvm_allocates(_one_update, coef, state, 1.0)
    assert llvm_allocates(_allocating, coef, state, 1.0)


if __name__ == "__main__":
    print("max |magnitude error| % / max |phase error| deg per band")
    for name in NAMES:
        for fs in [filt.MIN_SAMPLE_RATE_HZ[name], *RATES_HZ]:
            cells = []
            for lo, hi in BANDS_HZ:
                f = GRID_HZ[(GRID_HZ >= lo) & (GRID_HZ <= hi)]
                mag, phase = response_errors(name, fs, f)
                cells.append(f"{100 * np.max(np.abs(mag)):.4f}/{np.max(np.abs(phase)):.3f}")
            print(f"{name} {fs:6g} Hz  " + "  ".join(cells))
    for name in NAMES:
        print(name, "lowest supported rate (scan):", lowest_supported_rate(name), "Hz")
    from truckride_sweep.model.simulate import simulate

    for speed in (100.0, 60.0):
        for name, v in truck_comparison(simulate(road="cz-sorel-1", speed_kmh=speed)).items():
            print(
                f"{speed:g} km/h {name}: reference, causal digital, periodic = "
                + ", ".join(f"{x:.5f}" for x in v)
                + f" (digital {v[1] / v[0] - 1:+.4%}, periodic {v[2] / v[0] - 1:+.3%})"
            )

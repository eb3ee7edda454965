"""Two-track and several-track synthetic roads: the coherence models against an independent
computation, the synthetic pairs against their model (tolerances from the estimators' sampling
distributions), the coherence scale, the shipped two-track roads (left track = the
single-track road, bit for bit; regeneration from the sidecars), and every pair of a
several-track road against its separation's coherence."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import coherence, csd, get_window, welch

from truckride_sweep.core.errors import InputError
from truckride_sweep.roads.coherence import coherence_gamma
from truckride_sweep.roads.roughness import iso8608_psd_m3, roughness_index_mkm
from truckride_sweep.roads.shipped import (
    TWO_TRACK_ROAD_NAMES,
    load_road,
    regenerate_shipped_road,
    shipped_road_info,
)
from truckride_sweep.roads.synthesis import (
    synthesize_iso8608,
    synthesize_iso8608_tracks,
    synthesize_iso8608_two_track,
    synthesize_road,
)

DX = 0.05
NPERSEG = 4096  # 204.8 m Welch segments, 0.0049 cycles/m bins
#: Octave bands (cycles/m) compared, from 4 bins above the lowest synthesised wavenumber (the
#: n^-2 PSD leaks through the Hann window at the lowest bins) to where gamma is ~0.
BANDS = [(0.0195, 0.039), (0.039, 0.078), (0.078, 0.156), (0.156, 0.3125), (0.3125, 0.625)]


def isotropic_reference(n: float, width: float, w: float) -> float:
    """gamma(n) of an isotropic surface by direct integration (Dodds & Robson 1973): with the
    2-D spectrum Phi(k) ~ k^-(w + 1), G_B(n) = 2 int_0^inf Phi(sqrt(n^2 + m^2)) cos(2 pi m B) dm,
    and gamma = G_B / G_0."""
    def phi(m):
        return (n * n + m * m) ** (-(w + 1) / 2)

    cross = quad(phi, 0, np.inf, weight="cos", wvar=2 * math.pi * width, limlst=200)[0]
    auto = quad(phi, 0, np.inf)[0]
    return cross / auto


def test_isotropic_model_matches_the_integral():
    """The closed form 2/Gamma(w/2) (pi n B)^(w/2) K_(w/2)(2 pi n B) against the integral, for
    w = 2 (2 pi n B K_1) and w = 2.5, B = 1.8 and 2.0 m, to 1e-6; gamma -> 1 as n -> 0."""
    for w in (2.0, 2.5):
        for width in (1.8, 2.0):
            n = np.array([0.01, 0.05, 0.1, 0.2, 0.5])
            model = coherence_gamma(n, width, "isotropic", waviness=w)
            ref = [isotropic_reference(v, width, w) for v in n]
            np.testing.assert_allclose(model, ref, rtol=0, atol=1e-6)
    assert 1.0 - coherence_gamma(np.array([1e-6]), 2.0)[0] < 1e-9
    # the research notes' check values (w = 2, B = 1.8 m)
    np.testing.assert_allclose(coherence_gamma(np.array([0.01, 0.05, 0.1, 0.2, 0.5]), 1.8),
                               [0.982085, 0.797798, 0.548374, 0.225488, 0.011091], atol=1e-6)


def test_other_models_and_the_scale():
    n = np.array([0.02, 0.1, 0.4])
    np.testing.assert_array_equal(coherence_gamma(n, 2.0, "exponential", rho=3.6),
                                  [math.exp(-3.6 * v * 2.0) for v in n])
    np.testing.assert_array_equal(coherence_gamma(n, 2.0, "constant", scale=0.3), [0.3] * 3)
    np.testing.assert_array_equal(coherence_gamma(n, 2.0, scale=0.5),
                                  0.5 * coherence_gamma(n, 2.0))
    for kwargs, pattern in (({"model": "exponential"}, "needs coherence_rho"),
                            ({"scale": 1.5}, "between 0 .* and 1"),
                            ({"model": "ammon"}, "is not valid"),
                            ({"rho": 2.0}, "applies to the exponential model")):
        with pytest.raises(InputError, match=pattern):
            coherence_gamma(n, 2.0, **kwargs)


def _band_estimates(left, right):
    """Per band: Re sum G_LR / sqrt(sum G_LL sum G_RR) (the normalised co-spectrum, an
    estimate of gamma for a real cross-spectrum) and sum G_RR / sum G_LL."""
    kw = dict(fs=1 / DX, window="hann", nperseg=NPERSEG, noverlap=NPERSEG // 2,
              detrend="linear")
    n, gll = welch(left, **kw)
    _, grr = welch(right, **kw)
    _, glr = csd(left, right, **kw)
    co, ratio = [], []
    for lo, hi in BANDS:
        s = (n >= lo) & (n < hi)
        co.append(np.sum(glr[s].real) / np.sqrt(np.sum(gll[s]) * np.sum(grr[s])))
        ratio.append(np.sum(grr[s]) / np.sum(gll[s]))
    return n, np.array(co), np.array(ratio)


def _model_bands(n, gamma):
    """The PSD-weighted band mean of gamma (what the band co-spectrum estimates)."""
    out = []
    for lo, hi in BANDS:
        s = (n >= lo) & (n < hi)
        g = iso8608_psd_m3(n[s], 1.0)
        out.append(np.sum(g * gamma(n[s])) / np.sum(g))
    return np.array(out)


@pytest.mark.parametrize(
    ("kwargs", "gamma"),
    [
        ({"coherence": "isotropic"}, lambda n: coherence_gamma(n, 2.0)),
        ({"coherence": "exponential", "coherence_rho": 3.6},
         lambda n: coherence_gamma(n, 2.0, "exponential", rho=3.6)),
        ({"coherence": "isotropic", "coherence_scale": 0.0}, lambda n: 0.0 * n),
        ({"coherence": "constant", "coherence_scale": 0.5}, lambda n: 0.5 + 0.0 * n),
    ],
)
def test_synthetic_pairs_reproduce_their_coherence(kwargs, gamma):
    """16 realisations of 2 km (class C, B = 2 m): in each octave band the mean normalised
    co-spectrum equals the model's PSD-weighted gamma within 4 standard errors of the mean
    over the realisations (the sampling distribution, estimated from the 16), and the right
    track has the left track's PSD (band power ratio 1 within 4 standard errors)."""
    co, ratio = [], []
    for r in range(16):
        p = synthesize_iso8608_two_track(length_m=2000, seed=100 + r, track_width_m=2.0,
                                         road_class="C", spacing_m=DX, **kwargs)
        n, c, q = _band_estimates(p.left_m, p.right_m)
        co.append(c)
        ratio.append(q)
    co, ratio = np.array(co), np.array(ratio)
    se = co.std(axis=0, ddof=1) / 4.0
    expect = _model_bands(n, gamma)
    assert np.all(np.abs(co.mean(axis=0) - expect) < 4 * se + 1e-12), (co.mean(axis=0), expect)
    se_ratio = ratio.std(axis=0, ddof=1) / 4.0
    assert np.all(np.abs(ratio.mean(axis=0) - 1.0) < 4 * se_ratio)


def test_scipy_coherence_of_a_long_pair_matches_gamma_squared():
    """scipy.signal.coherence (magnitude squared) of one 40 km pair against gamma^2 of the
    isotropic model, band by band, with Bendat & Piersol's estimator statistics (Random Data,
    coherence estimates): bias (1 - g^2)^2 / n_d and standard deviation
    sqrt(2) g (1 - g^2) / sqrt(n_d) per bin (at least 1 / n_d near g = 0); n_d is the number
    of segments divided by 1 + 2 rho, rho = the correlation of 50 %-overlapping Hann segments
    (Welch 1967), computed from the window; a band of m bins counts m / 2 independent bins.
    Every band within 4 standard deviations."""
    p = synthesize_iso8608_two_track(length_m=40000, seed=7, track_width_m=2.0, road_class="C",
                                     spacing_m=DX)
    n, msc = coherence(p.left_m, p.right_m, fs=1 / DX, window="hann", nperseg=NPERSEG,
                       noverlap=NPERSEG // 2, detrend="linear")
    w = get_window("hann", NPERSEG)
    half = NPERSEG // 2
    rho = np.sum(w[:half] * w[half:]) ** 2 / np.sum(w * w) ** 2
    n_d = (1 + (p.n_points - NPERSEG) // half) / (1 + 2 * rho)
    for lo, hi in [*BANDS, (0.625, 1.25)]:
        s = (n >= lo) & (n < hi)
        g = coherence_gamma(n[s], 2.0)
        expect = np.mean(g * g + (1 - g * g) ** 2 / n_d)
        sd_bin = np.maximum(math.sqrt(2) * g * (1 - g * g) / math.sqrt(n_d), 1 / n_d)
        sd = math.sqrt(np.mean(sd_bin**2) / (s.sum() / 2))
        assert abs(np.mean(msc[s]) - expect) < 4 * sd, (lo, np.mean(msc[s]), expect, sd)


def test_left_track_is_the_single_track_road_and_limits_are_exact():
    """The left track equals `synthesize_iso8608` with the same settings bit for bit, also
    after scaling to a target RI; coherence 'constant' at scale 1 gives identical tracks."""
    common = dict(length_m=800.0, seed=42, road_class="B")
    single = synthesize_iso8608(**common)
    pair = synthesize_iso8608_two_track(track_width_m=1.8, **common)
    assert pair.left_m.tobytes() == single.elevation_m.tobytes()
    assert pair.elevation_m.tobytes() == single.elevation_m.tobytes()
    same = synthesize_iso8608_two_track(track_width_m=1.8, coherence="constant", **common)
    assert same.right_m.tobytes() == same.left_m.tobytes()
    settings = {"length_m": 800.0, "seed": 42, "target_ri_mkm": 3.0}
    one = synthesize_road(settings)
    two = synthesize_road({**settings, "tracks": 2, "track_width_m": 2.0})
    assert two.left_m.tobytes() == one.elevation_m.tobytes()
    assert roughness_index_mkm(two) == pytest.approx(3.0, rel=1e-12)
    assert two.metadata["scale_factor"] == one.metadata["scale_factor"]


@pytest.mark.parametrize(
    ("extra", "pattern"),
    [
        ({"tracks": 3}, "tracks must be 1 or 2"),
        ({"tracks": 2}, "needs track_width_m"),
        ({"track_width_m": 2.0}, "'track_width_m' needs tracks = 2"),
        ({"tracks": 2, "track_width_m": 2.0, "coherence": "ammon-bormann"}, "is not a model"),
        ({"tracks": 2, "track_width_m": -1.0}, "track_width_m = -1.0 is not physical"),
        ({"tracks": 2, "track_width_m": 2.0, "coherence_scale": 2.0}, "between 0"),
    ],
)
def test_bad_two_track_settings(extra, pattern):
    with pytest.raises(InputError, match=pattern):
        synthesize_road({"length_m": 100.0, "seed": 1, "road_class": "A", **extra})


# --------------------------------------------------------------------------- shipped
@pytest.mark.parametrize("name", TWO_TRACK_ROAD_NAMES)
def test_shipped_two_track_roads(name):
    """<name>-2t: its left track is the shipped <name> bit for bit (and its reference track,
    so single-track measures agree); a 2.0 m tire track width; regenerated from its sidecar
    bit for bit (both tracks, the sidecar's sha256)."""
    base = name.removesuffix("-2t")
    road, single = load_road(name), load_road(base)
    info = shipped_road_info(name)
    assert road.left_m.tobytes() == single.elevation_m.tobytes()
    assert road.elevation_m.tobytes() == single.elevation_m.tobytes()
    assert road.track_width_m == 2.0 and info["generation"]["track_width_m"] == 2.0
    assert road.metadata["coherence"] == "isotropic"
    fresh = regenerate_shipped_road(name)
    assert fresh.tracks_m.tobytes() == road.tracks_m.tobytes()
    assert hashlib.sha256(road.tracks_m.tobytes()).hexdigest() == info["tracks_sha256"]
    by_track = {t["track"]: t["elevation_sha256"] for t in info["tracks"]}
    assert by_track["left"] == shipped_road_info(base)["elevation_sha256"]
    assert by_track["right"] == hashlib.sha256(road.right_m.tobytes()).hexdigest()
    assert not np.array_equal(road.right_m, road.left_m)


def test_replicates_of_a_two_track_road():
    """A replicate realization of medium-2t (sweep replicates) is the two-track version of
    the same realization of medium: its left track is that road."""
    from truckride_sweep.sweep.replicates import realize_road, road_reference

    pair = realize_road(road_reference("medium-2t", 12345))
    single = realize_road(road_reference("medium", 12345))
    assert pair.n_tracks == 2 and pair.left_m.tobytes() == single.elevation_m.tobytes()


def test_pitch_plane_on_the_left_track_equals_the_single_track_road():
    """The pitch-plane model reads a road's reference track, so the thesis truck on medium-2t
    gives exactly the results on medium (10 s at 80 km/h)."""
    from truckride_sweep.model.simulate import simulate

    a = simulate(road="medium", speed_kmh=80.0, duration_s=10.0)
    b = simulate(road="medium-2t", speed_kmh=80.0, duration_s=10.0)
    assert np.array_equal(a.force_f_n, b.force_f_n) and np.array_equal(a.force_r_n, b.force_r_n)


# --------------------------------------------------------------------------- each track's PSD
@pytest.mark.parametrize("kwargs", [{"coherence": "isotropic"},
                                    {"coherence": "isotropic", "coherence_scale": 0.0}])
def test_each_track_has_the_iso8608_psd_of_its_class(kwargs):
    """Both tracks of a 3 km class-C pair (B = 2 m): the Welch PSD averaged in octave bands
    equals Gd(n0) (n/n0)^-2, Gd(n0) = 256e-6 m^3 (ISO 8608 class C geometric mean), within 4
    standard errors, with the band-mean standard error of tests/test_roughness.py
    (sqrt(1.94 * 1.06 / (m K)) for m Hann bins of K half-overlapping segments); the w = 2 fit
    of each track is class C and its free waviness 2 +- 0.1."""
    from truckride_sweep.roads.roughness import (
        fit_iso8608,
        iso8608_gd_n0,
        profile_psd,
        psd_class_table,
    )

    gd = iso8608_gd_n0("C")
    pair = synthesize_iso8608_two_track(length_m=3000.0, seed=3, gd_n0_m3=gd, track_width_m=2.0,
                                        **kwargs)
    n_segments = 2 * int(pair.length_m / 100.0) - 1
    for j in (0, 1):
        track = pair.track(j)
        psd = profile_psd(track, resolution_cpm=0.01)
        table = psd_class_table(track, psd=psd)
        assert len(table) == 7
        for row in table.itertuples():
            sigma = math.sqrt(1.94 * 1.06 / (row.n_bins * n_segments))
            assert row.gd_n0_equiv_m3 / gd == pytest.approx(1.0, abs=4 * sigma), (j, row)
            assert row.iso_class == "C"
        fit = fit_iso8608(psd)
        assert fit["iso_class"] == "C"
        assert float(fit["waviness_free"]) == pytest.approx(2.0, abs=0.1)


def test_the_track_difference_has_the_roll_input_psd():
    """The roll input is the difference of the tracks, with the PSD 2 G (1 - gamma) for a
    real cross-spectrum (docs/model.md section 5.1). 16 realisations of 2 km (class C,
    B = 2 m, isotropic): in each octave band the mean Welch power of left - right equals the
    band sum of 2 G (1 - gamma) of the model within 4 standard errors of the mean over the
    realisations. The bands span gamma = 0.90 (0.028 cycles/m) to 0.003 (0.88 cycles/m)."""
    kw = dict(fs=1 / DX, window="hann", nperseg=NPERSEG, noverlap=NPERSEG // 2,
              detrend="linear")
    bands = [*BANDS, (0.625, 1.25)]
    ratios = []
    for r in range(16):
        p = synthesize_iso8608_two_track(length_m=2000, seed=300 + r, track_width_m=2.0,
                                         road_class="C", spacing_m=DX)
        n, gdd = welch(p.left_m - p.right_m, **kw)
        n, gdd = n[1:], gdd[1:]
        expect = 2.0 * iso8608_psd_m3(n, 256e-6) * (1.0 - coherence_gamma(n, 2.0))
        ratios.append([np.sum(gdd[(n >= lo) & (n < hi)])
                       / np.sum(expect[(n >= lo) & (n < hi)]) for lo, hi in bands])
    ratios = np.array(ratios)
    se = ratios.std(axis=0, ddof=1) / 4.0
    assert np.all(np.abs(ratios.mean(axis=0) - 1.0) < 4 * se), (ratios.mean(axis=0), se)
    n_mid = np.array([math.sqrt(lo * hi) for lo, hi in bands])
    gamma_mid = coherence_gamma(n_mid, 2.0)
    assert gamma_mid[0] > 0.85 and gamma_mid[-1] < 0.01


def test_coherence_table_bias_and_spread_against_monte_carlo():
    """`coherence_table` (what `sweep roads show` prints) on 40 realisations of a 750 m
    class-B pair (B = 2 m, 100 m segments, 14 segments): in every octave band the mean of the
    estimate over the realisations equals the table's expected_msc (gamma^2 plus Bendat &
    Piersol's bias (1 - gamma^2)^2 / n_d) within 4 standard errors of that mean, and the
    realisations' spread lies within a factor 0.5-1.5 of the table's sd_msc (measured here:
    0.74-0.92, the formula is slightly conservative). Near gamma = 0 the estimate reads about
    1 / n_d, not 0."""
    from truckride_sweep.roads.coherence import coherence_table, welch_averages

    tables = []
    for r in range(40):
        p = synthesize_iso8608_two_track(length_m=750, seed=500 + r, track_width_m=2.0,
                                         road_class="B")
        tables.append(coherence_table(p.left_m, p.right_m, p.spacing_m, track_width_m=2.0,
                                      model="isotropic"))
    first = tables[0]
    assert list(first["band_centre_cpm"]) == [0.025, 0.05, 0.1, 0.2, 0.4, 0.8, 1.6]
    segments, n_d = welch_averages(p.n_points, 2000)
    assert segments == 14 == first["n_segments"].iloc[0]
    assert n_d == pytest.approx(14 / (1 + 2 / 36), rel=1e-3)  # Hann at 50 %: c = 1/6
    msc = np.array([t["msc"].to_numpy() for t in tables])
    mean, spread = msc.mean(axis=0), msc.std(axis=0, ddof=1)
    expected = first["expected_msc"].to_numpy()
    assert np.all(np.abs(mean - expected) < 4 * spread / math.sqrt(40)), (mean, expected)
    ratio = spread / first["sd_msc"].to_numpy()
    assert np.all((ratio > 0.5) & (ratio < 1.5)), ratio
    assert first["expected_msc"].iloc[-1] == pytest.approx(1 / n_d, rel=1e-9)


# --------------------------------------------------------------------------- several tracks
#: Four tracks: separations 2.0, 0.7, 1.3, 1.4, 0.6 and 0.7 m between their pairs.
OFFSETS = [1.0, -1.0, 0.3, -0.4]


def test_several_tracks_keep_the_one_and_two_track_roads_bit_for_bit():
    """The first track drawn is the one-track road and the second the two-track road's right
    track (B = |y1 - y0|), bit for bit; through `synthesize_road` with a target RI too, where
    the tracks at +1 and -1 m of the shipped medium's settings are medium and medium-2t."""
    kw = dict(length_m=600.0, seed=5, road_class="C", spacing_m=DX)
    many = synthesize_iso8608_tracks(track_offsets_m=OFFSETS, **kw)
    assert list(many.track_offsets_m) == sorted(OFFSETS)
    np.testing.assert_array_equal(many.elevation_at(1.0), synthesize_iso8608(**kw).elevation_m)
    np.testing.assert_array_equal(many.elevation_at(-1.0), synthesize_iso8608_two_track(
        track_width_m=2.0, **kw).right_m)
    settings = dict(shipped_road_info("medium-2t")["generation"])
    del settings["tracks"], settings["track_width_m"]
    road = synthesize_road({**settings, "track_offsets_m": [1.0, -1.0, 1.0325, -1.0325]})
    np.testing.assert_array_equal(road.elevation_at(1.0), load_road("medium").elevation_m)
    np.testing.assert_array_equal(road.elevation_at(-1.0), load_road("medium-2t").right_m)
    assert road.metadata["track_offsets_drawn_m"] == [1.0, -1.0, 1.0325, -1.0325]


@pytest.mark.parametrize(
    ("kwargs", "model"),
    [({"coherence": "isotropic"}, lambda n, b: coherence_gamma(n, b)),
     ({"coherence": "exponential", "coherence_rho": 3.6},
      lambda n, b: coherence_gamma(n, b, "exponential", rho=3.6)),
     ({"coherence": "isotropic", "coherence_scale": 0.5},
      lambda n, b: coherence_gamma(n, b, scale=0.5))],
)
def test_every_pair_of_several_tracks_has_its_coherence(kwargs, model):
    """16 realisations of 2 km on four tracks (class C): for each of the six pairs, in each
    octave band the mean normalised co-spectrum equals the model's PSD-weighted gamma at the
    pair's separation within 4 standard errors of the mean, and the tracks have one PSD (band
    power ratio 1 within 4 standard errors), as for two tracks."""
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    co = {p: [] for p in pairs}
    ratio = {p: [] for p in pairs}
    for r in range(16):
        road = synthesize_iso8608_tracks(length_m=2000, seed=300 + r, track_offsets_m=OFFSETS,
                                         road_class="C", spacing_m=DX, **kwargs)
        z = [road.elevation_at(y) for y in OFFSETS]
        for i, j in pairs:
            n, c, q = _band_estimates(z[i], z[j])
            co[(i, j)].append(c)
            ratio[(i, j)].append(q)
    for i, j in pairs:
        b = abs(OFFSETS[i] - OFFSETS[j])
        c, q = np.array(co[(i, j)]), np.array(ratio[(i, j)])
        expect = _model_bands(n, lambda v, b=b: model(v, b))
        se = c.std(axis=0, ddof=1) / 4.0
        assert np.all(np.abs(c.mean(axis=0) - expect) < 4 * se + 1e-12), (i, j, c.mean(axis=0),
                                                                          expect)
        assert np.all(np.abs(q.mean(axis=0) - 1.0) < 4 * q.std(axis=0, ddof=1) / 4.0), (i, j)


def test_tracks_a_centimetre_apart_are_finite_and_nearly_identical():
    """Two tracks 1 cm apart beside a third make the coherence matrix nearly singular: every
    track stays finite, and the close pair differs by less than 2 % of its rms (isotropic
    gamma at B = 1 cm is above 0.98 over the band, so the rms difference is about
    sqrt(2 (1 - gamma)) < 0.2 of the rms at worst in the top band, far less overall)."""
    road = synthesize_iso8608_tracks(length_m=800, seed=9, road_class="C", spacing_m=DX,
                                     track_offsets_m=[1.0, -1.0, 0.99])
    a, b = road.elevation_at(1.0), road.elevation_at(0.99)
    assert np.all(np.isfinite(road.tracks_m))
    assert np.std(a - b) < 0.02 * np.std(a)


@pytest.mark.parametrize(("settings", "match"), [
    ({"track_offsets_m": [1.0]}, "two or more different"),
    ({"track_offsets_m": [1.0, 1.0]}, "two or more different"),
    ({"track_offsets_m": [1.0, "left"]}, "list of lateral offsets"),
    ({"track_offsets_m": [1.0, -1.0], "track_width_m": 2.0}, "not both"),
    ({"track_offsets_m": [1.0, -1.0], "tracks": 3}, "does not match"),
    ({"track_offsets_m": [1.0, -1.0], "coherence": "ammon"}, "is not a model"),
])
def test_several_tracks_bad_settings(settings, match):
    with pytest.raises(InputError, match=match):
        synthesize_road({"length_m": 300.0, "seed": 1, "road_class": "B", **settings})

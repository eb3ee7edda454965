"""Synthetic roads: random ISO 8608 profiles on one track, on two coherent tracks or on any
number of tracks at given lateral offsets, and the one place that builds a synthetic road
from its settings (shipped roads, replicate realizations and ``sweep roads generate``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from truckride_sweep.core.checks import check_int, check_number
from truckride_sweep.core.errors import InputError
from truckride_sweep.roads.coherence import (
    COHERENCE_MODELS,
    COHERENCE_SOURCES,
    DEFAULT_COHERENCE,
    coherence_gamma,
)
from truckride_sweep.roads.profile import RoadProfile
from truckride_sweep.roads.roughness import (
    ISO8608_N_MAX_CPM,
    ISO8608_N_MIN_CPM,
    ISO8608_WAVINESS,
    iso8608_class,
    iso8608_gd_n0,
    iso8608_psd_m3,
    scale_to_iri,
    scale_to_ri,
)

#: Default sample spacing of a synthetic profile (m).
DEFAULT_SPACING_M = 0.05
#: Keys of a two-track synthetic road (see `synthesize_iso8608_two_track`).
TWO_TRACK_KEYS = ("tracks", "track_width_m", "coherence", "coherence_scale", "coherence_rho")
#: Keys of a synthetic road's settings (see `synthesize_road`); ``track_offsets_m`` makes a
#: road of several tracks (`synthesize_iso8608_tracks`).
SETTINGS_KEYS = ("length_m", "seed", "road_class", "gd_n0_m3", "synthesis_gd_n0_m3",
                 "spacing_m", "waviness", "n_min_cpm", "n_max_cpm", "target_ri_mkm",
                 "target_iri_mkm", *TWO_TRACK_KEYS, "track_offsets_m")
#: Below this, a diagonal entry of the coherence matrix's Cholesky factor is taken as zero:
#: the track adds nothing independent of those before it (two tracks a few cm apart).
_CHOLESKY_FLOOR = 1e-12


def synthesize_iso8608(
    *,
    length_m: float,
    seed: int,
    road_class: str | None = None,
    gd_n0_m3: float | None = None,
    spacing_m: float = DEFAULT_SPACING_M,
    waviness: float = ISO8608_WAVINESS,
    n_min_cpm: float = ISO8608_N_MIN_CPM,
    n_max_cpm: float = ISO8608_N_MAX_CPM,
    name: str | None = None,
) -> RoadProfile:
    """Random road profile with an ISO 8608 displacement PSD, deterministic for a seed.

    The profile is a sum of harmonics at the wavenumbers ``n_k = k / (M dx)`` of an M-point
    grid (M a power of two, at least twice the profile length, so the profile is not
    periodic), each ``a_k cos(2 pi n_k x) + b_k sin(2 pi n_k x)`` with ``a_k, b_k`` independent
    normal variables of variance ``Gd(n_k) dn`` (a Gaussian random process with one-sided
    PSD Gd), for ``n_min_cpm <= n_k <= n_max_cpm``. It is evaluated by an inverse real FFT
    (numpy's pocketfft) and shifted to start at z = 0. The random numbers come from
    ``numpy.random.default_rng(seed)`` (PCG64, machine-independent) and no
    machine-dependent transcendental function is used for w = 2.

    Parameters
    ----------
    length_m : float
        Profile length (m); rounded down to a whole number of spacings.
    seed : int
        Non-negative integer seed.
    road_class : str, optional
        ISO 8608 class A-H; Gd(n0) is the class's geometric mean. Give this or ``gd_n0_m3``.
    gd_n0_m3 : float, optional
        Gd(n0) in m^3 at n0 = 0.1 cycles/m.
    spacing_m : float
        Sample spacing (m).
    waviness : float
        PSD exponent w.
    n_min_cpm, n_max_cpm : float
        Synthesised wavenumber band (cycles/m); n_max is clipped to the Nyquist wavenumber.
    name : str, optional
        Profile name (default ``iso8608-<class>-<seed>``).
    """
    lines = _Lines(length_m=length_m, seed=seed, road_class=road_class, gd_n0_m3=gd_n0_m3,
                   spacing_m=spacing_m, waviness=waviness, n_min_cpm=n_min_cpm,
                   n_max_cpm=n_max_cpm)
    z = lines.profile(lines.coeffs)
    return RoadProfile(name or lines.default_name, lines.spacing_m, z, 0.0, lines.meta)


def synthesize_iso8608_two_track(
    *,
    length_m: float,
    seed: int,
    track_width_m: float,
    coherence: str = DEFAULT_COHERENCE,
    coherence_scale: float = 1.0,
    coherence_rho: float | None = None,
    road_class: str | None = None,
    gd_n0_m3: float | None = None,
    spacing_m: float = DEFAULT_SPACING_M,
    waviness: float = ISO8608_WAVINESS,
    n_min_cpm: float = ISO8608_N_MIN_CPM,
    n_max_cpm: float = ISO8608_N_MAX_CPM,
    name: str | None = None,
) -> RoadProfile:
    """Random two-track road: left and right ISO 8608 profiles ``track_width_m`` apart whose
    coherence follows a published model (docs/model.md section 5.1).

    The left track (y = +B/2) is `synthesize_iso8608` with the same arguments, bit for bit.
    The right track (y = -B/2) has, at every wavenumber line n_k, the complex amplitude
    ``Z_R = g_k Z_L + sqrt(1 - g_k^2) Z_B``, where ``Z_B`` is an independent line of the same
    PSD (drawn from the same generator after the left track's numbers) and ``g_k`` is the
    coherence `coherence.coherence_gamma` (times ``coherence_scale``). Both tracks then have
    the PSD Gd, and their cross-spectrum is g Gd: an ensemble coherence of g, a
    magnitude-squared coherence g^2. The two-component construction is the one of Liu et al.,
    Mech. Syst. Signal Process. (2015), doi:10.1016/j.ymssp.2015.01.034.

    Parameters
    ----------
    track_width_m : float
        Lateral distance B between the wheel paths (m): the tire track width.
    coherence : str
        ``"isotropic"`` (default), ``"exponential"`` or ``"constant"``
        (`coherence.COHERENCE_MODELS`).
    coherence_scale : float
        c in 0..1, multiplies the model's coherence: 1 the model, 0 independent tracks;
        with ``"constant"``, c = 1 gives identical tracks and c the coherence at every n.
    coherence_rho : float, optional
        Decay constant of the exponential model.
    Other parameters
        As `synthesize_iso8608`.
    """
    width = check_number(track_width_m, "track_width_m", "positive")
    # The two-track road is the several-track one with tracks at +B/2 (drawn first: the
    # one-track road) and -B/2: one construction for both, and the same numbers.
    road = synthesize_iso8608_tracks(
        length_m=length_m, seed=seed, track_offsets_m=[0.5 * width, -0.5 * width],
        coherence=coherence, coherence_scale=coherence_scale, coherence_rho=coherence_rho,
        road_class=road_class, gd_n0_m3=gd_n0_m3, spacing_m=spacing_m, waviness=waviness,
        n_min_cpm=n_min_cpm, n_max_cpm=n_max_cpm, name=name)
    meta = {k: v for k, v in road.metadata.items() if k != "track_offsets_drawn_m"}
    meta.update(generator="truckride_sweep.roads.synthesis.synthesize_iso8608_two_track",
                track_width_m=width)
    return RoadProfile.two_track(road.name, road.spacing_m, road.elevation_at(0.5 * width),
                                 road.elevation_at(-0.5 * width), width, metadata=meta)


def synthesize_iso8608_tracks(
    *,
    length_m: float,
    seed: int,
    track_offsets_m,
    coherence: str = DEFAULT_COHERENCE,
    coherence_scale: float = 1.0,
    coherence_rho: float | None = None,
    road_class: str | None = None,
    gd_n0_m3: float | None = None,
    spacing_m: float = DEFAULT_SPACING_M,
    waviness: float = ISO8608_WAVINESS,
    n_min_cpm: float = ISO8608_N_MIN_CPM,
    n_max_cpm: float = ISO8608_N_MAX_CPM,
    name: str | None = None,
) -> RoadProfile:
    """Random road on k >= 2 tracks at the lateral offsets ``track_offsets_m`` (m, positive
    left, in the order given) with a published coherence between every two of them
    (docs/model.md section 5.1).

    At every wavenumber line n_k the tracks' complex amplitudes are ``Z = L(n_k) xi``: ``xi``
    k independent lines of the ISO 8608 PSD (the first the one-track road's, the others drawn
    from the same generator after it, in turn) and ``L`` the lower-triangular (Cholesky)
    factor of the coherence matrix ``Gamma_ij = gamma(n_k, |y_i - y_j|)``
    (`coherence.coherence_gamma`, times ``coherence_scale``; 1 on the diagonal). Every track
    then has the PSD Gd, and tracks i and j the cross-spectrum ``gamma(n, |y_i - y_j|) Gd``.
    Gamma is positive semi-definite for the isotropic and exponential models (each is the
    lateral correlation of a homogeneous random surface, Dodds & Robson 1973; Bogsjo 2008)
    and for the constant one, and so is its scaled form ``c Gamma + (1 - c) I``; tracks a
    few cm apart make it nearly singular, so a factor's diagonal entry below
    `_CHOLESKY_FLOOR` counts as zero (that track adds no independent part).

    Being triangular, the construction keeps what came before: the track at
    ``track_offsets_m[0]`` is `synthesize_iso8608` of the same arguments, bit for bit, and the
    one at ``track_offsets_m[1]`` is the right track of `synthesize_iso8608_two_track` with
    ``B = |y_1 - y_0|``, bit for bit (``Z_1 = g Z_0 + sqrt(1 - g^2) xi_1``). So listing
    ``+1.0, -1.0`` first gives a road that contains the two-track road of B = 2 m.

    Parameters
    ----------
    track_offsets_m : sequence of float
        The tracks' lateral offsets (m, positive left): at least two, all different. The road
        stores them in ascending order; the order given sets which track is which draw.
    coherence, coherence_scale, coherence_rho
        As `synthesize_iso8608_two_track`.
    Other parameters
        As `synthesize_iso8608`.
    """
    lines = _Lines(length_m=length_m, seed=seed, road_class=road_class, gd_n0_m3=gd_n0_m3,
                   spacing_m=spacing_m, waviness=waviness, n_min_cpm=n_min_cpm,
                   n_max_cpm=n_max_cpm)
    try:
        ys = [float(v) for v in track_offsets_m]
    except (TypeError, ValueError):
        raise InputError("track_offsets_m must be a list of lateral offsets in m, e.g. "
                         "[1.0, -1.0, 0.919, -0.919].") from None
    if len(ys) < 2 or not all(math.isfinite(v) for v in ys) or len(set(ys)) != len(ys):
        raise InputError(f"track_offsets_m {ys} must hold two or more different finite "
                         "offsets (m); give one track without it.")
    if coherence not in COHERENCE_MODELS:
        raise InputError(f"coherence {coherence!r} is not a model; use one of "
                         f"{', '.join(COHERENCE_MODELS)}.")
    k_tr = len(ys)
    band = lines.band
    xi = [lines.coeffs] + [lines.more_coefficients() for _ in range(k_tr - 1)]
    # lower[i][j]: the factor's entry (i, j) at every line (zero outside the band, where the
    # amplitudes are zero anyway), built column by column; entries (1, 0) and (1, 1) are
    # computed exactly as the two-track road computes g and sqrt(1 - g^2).
    lower = [[None] * k_tr for _ in range(k_tr)]
    lower[0][0] = np.ones(lines.n_k.size)
    for i in range(1, k_tr):
        for j in range(i + 1):
            if i == j:
                s = 1.0 - sum(lower[i][m] * lower[i][m] for m in range(j))
                lower[i][i] = np.sqrt(np.maximum(0.0, s))
                continue
            gamma = np.zeros(lines.n_k.size)
            gamma[band] = coherence_gamma(lines.n_k[band], abs(ys[i] - ys[j]), coherence,
                                          waviness=lines.waviness, rho=coherence_rho,
                                          scale=coherence_scale)
            if j == 0:
                lower[i][0] = gamma
                continue
            s = gamma - sum(lower[i][m] * lower[j][m] for m in range(j))
            d = lower[j][j]
            lower[i][j] = np.where(d > _CHOLESKY_FLOOR, s / np.where(d > 0.0, d, 1.0), 0.0)
    rows = []
    for i in range(k_tr):
        if i == 0:
            rows.append(lines.profile(lines.coeffs))
            continue
        z = lower[i][0] * xi[0]
        for j in range(1, i + 1):
            z = z + lower[i][j] * xi[j]
        rows.append(lines.profile(z))
    order = np.argsort(ys)
    meta = {
        **lines.meta,
        "generator": "truckride_sweep.roads.synthesis.synthesize_iso8608_tracks",
        "track_offsets_drawn_m": ys,
        "coherence": coherence,
        "coherence_scale": float(coherence_scale),
        "coherence_source": COHERENCE_SOURCES[coherence],
    }
    if coherence_rho is not None:
        meta["coherence_rho"] = float(coherence_rho)
    return RoadProfile(name or f"{lines.default_name}-{k_tr}t", lines.spacing_m,
                       np.stack([rows[i] for i in order]), 0.0, meta,
                       track_offsets_m=[ys[i] for i in order])


class _Lines:
    """Validated settings, the wavenumber lines and the random amplitudes of one ISO 8608
    realisation (`synthesize_iso8608`)."""

    def __init__(self, *, length_m, seed, road_class, gd_n0_m3, spacing_m, waviness,
                 n_min_cpm, n_max_cpm):
        if (road_class is None) == (gd_n0_m3 is None):
            raise InputError("give exactly one of road_class (A-H) and gd_n0_m3.")
        if road_class is not None:
            gd = iso8608_gd_n0(road_class)
        else:
            gd = check_number(gd_n0_m3, "gd_n0_m3 (m^3)", "positive")
        length_m = check_number(length_m, "length_m", "positive")
        spacing_m = check_number(spacing_m, "spacing_m", "positive")
        seed = check_int(seed, "seed", 0)
        waviness = check_number(waviness, "waviness w")
        if not 0.5 <= waviness <= 5.0:
            raise InputError(f"waviness w must lie between 0.5 and 5, not {waviness!r}.")
        n_min_cpm = check_number(n_min_cpm, "n_min_cpm")
        n_max_cpm = check_number(n_max_cpm, "n_max_cpm")
        nyquist = 0.5 / spacing_m
        notes = []
        if n_max_cpm > nyquist:
            notes.append(f"n_max clipped from {n_max_cpm:g} to the Nyquist {nyquist:g} cycles/m")
            n_max_cpm = nyquist
        if not (0 < n_min_cpm < n_max_cpm):
            raise InputError(
                f"the band needs 0 < n_min_cpm < n_max_cpm, got {n_min_cpm!r} and {n_max_cpm!r}."
            )
        n_points = int(math.floor(length_m / spacing_m + 1e-9)) + 1
        if n_points < 2:
            raise InputError(f"length_m {length_m!r} is shorter than one spacing {spacing_m!r}.")
        m_fft = 1
        while m_fft < max(2 * n_points, int(math.ceil(8.0 / (n_min_cpm * spacing_m)))):
            m_fft *= 2
        dn = 1.0 / (m_fft * spacing_m)
        k = np.arange(m_fft // 2 + 1)
        n_k = k / (m_fft * spacing_m)
        rng = np.random.default_rng(int(seed))
        a = rng.standard_normal(k.size)
        b = rng.standard_normal(k.size)
        band = (n_k >= n_min_cpm) & (n_k <= n_max_cpm) & (k > 0) & (k < m_fft // 2)
        sigma = np.zeros(k.size)
        sigma[band] = np.sqrt(iso8608_psd_m3(n_k[band], gd, waviness) * dn)
        self.half_m_sigma = (0.5 * m_fft) * sigma
        self.coeffs = self.half_m_sigma * a - 1j * (self.half_m_sigma * b)
        self.rng, self.n_k, self.band, self.m_fft = rng, n_k, band, m_fft
        self.n_points, self.spacing_m, self.waviness = n_points, float(spacing_m), waviness
        cls = road_class.upper() if road_class is not None else iso8608_class(gd)
        self.default_name = f"iso8608-{cls}-{seed}"
        self.meta = {
            "kind": "iso8608-synthetic",
            "generator": "truckride_sweep.roads.synthesis.synthesize_iso8608",
            "seed": int(seed),
            "gd_n0_m3": gd,
            "waviness": float(waviness),
            "n_min_cpm": float(n_min_cpm),
            "n_max_cpm": float(n_max_cpm),
            "fft_points": m_fft,
            "numpy_version": np.__version__,
            "iso_class_nominal": cls,
        }
        if notes:
            self.meta["notes"] = notes

    def more_coefficients(self) -> np.ndarray:
        """Independent amplitudes of the same PSD, from the generator's next numbers."""
        a = self.rng.standard_normal(self.n_k.size)
        b = self.rng.standard_normal(self.n_k.size)
        return self.half_m_sigma * a - 1j * (self.half_m_sigma * b)

    def profile(self, coeffs: np.ndarray) -> np.ndarray:
        """The profile of a set of line amplitudes, shifted to start at z = 0."""
        z = np.fft.irfft(coeffs, n=self.m_fft)[: self.n_points]
        return z - z[0]


def synthesize_road(settings: Mapping[str, Any], *, name: str | None = None) -> RoadProfile:
    """The synthetic road that `settings` describe: `synthesize_iso8608` (or, with
    ``tracks = 2``, `synthesize_iso8608_two_track`), then scaled.

    Keys (`SETTINGS_KEYS`): ``length_m`` and ``seed`` (required); the level, one of
    ``road_class``, ``gd_n0_m3`` or ``synthesis_gd_n0_m3`` (the level before scaling; class A
    when only a target is given); ``spacing_m``, ``waviness``, ``n_min_cpm``, ``n_max_cpm``
    (ISO 8608 defaults); and at most one of ``target_ri_mkm`` (`scale_to_ri`) and
    ``target_iri_mkm`` (`scale_to_iri`). Two tracks (`TWO_TRACK_KEYS`): ``tracks = 2``,
    ``track_width_m`` (required), ``coherence`` (default ``"isotropic"``),
    ``coherence_scale`` (default 1) and ``coherence_rho`` (exponential model). A two-track
    road is scaled by the one factor that brings its left (reference) track to the target,
    so its left track is the single-track road of the same settings, bit for bit. The same
    settings give the same profile, bit for bit.
    """
    unknown = sorted(set(settings) - set(SETTINGS_KEYS))
    if unknown:
        raise InputError(f"unknown synthetic road setting {unknown[0]!r}; valid settings are "
                         f"{', '.join(SETTINGS_KEYS)}.")
    for key in ("length_m", "seed"):
        if key not in settings:
            raise InputError(f"the synthetic road settings lack {key}.")
    target_ri = settings.get("target_ri_mkm")
    target_iri = settings.get("target_iri_mkm")
    if target_ri is not None and target_iri is not None:
        raise InputError("give a target RI or a target IRI, not both.")
    gd = settings.get("synthesis_gd_n0_m3", settings.get("gd_n0_m3"))
    road_class = settings.get("road_class")
    if gd is not None and road_class is not None:
        raise InputError("give an ISO 8608 class or a Gd(n0), not both.")
    if gd is None and road_class is None:
        if target_ri is None and target_iri is None:
            raise InputError("give an ISO 8608 class, a Gd(n0), a target RI or a target IRI.")
        road_class = "A"  # only the shape matters before scaling
    common = dict(
        length_m=settings["length_m"],
        seed=settings["seed"],
        road_class=road_class,
        gd_n0_m3=gd,
        spacing_m=settings.get("spacing_m", DEFAULT_SPACING_M),
        waviness=settings.get("waviness", ISO8608_WAVINESS),
        n_min_cpm=settings.get("n_min_cpm", ISO8608_N_MIN_CPM),
        n_max_cpm=settings.get("n_max_cpm", ISO8608_N_MAX_CPM),
        name=name,
    )
    if "track_offsets_m" in settings:
        return _several_tracks(settings, common, target_ri, target_iri)
    tracks = settings.get("tracks", 1)
    two_track = {k: settings[k] for k in TWO_TRACK_KEYS if k in settings and k != "tracks"}
    if isinstance(tracks, bool) or tracks not in (1, 2):
        raise InputError(f"tracks must be 1 or 2, not {tracks!r}.")
    if tracks == 1:
        if two_track:
            raise InputError(f"the synthetic road setting {sorted(two_track)[0]!r} needs "
                             "tracks = 2.")
        profile = synthesize_iso8608(**common)
    else:
        if "track_width_m" not in two_track:
            raise InputError("a two-track synthetic road needs track_width_m (the lateral "
                             "distance between the wheel paths, m).")
        coherence = two_track.get("coherence", DEFAULT_COHERENCE)
        if coherence not in COHERENCE_MODELS:
            raise InputError(f"coherence {coherence!r} is not a model; use one of "
                             f"{', '.join(COHERENCE_MODELS)}.")
        profile = synthesize_iso8608_two_track(**common, **two_track)
    if target_ri is not None:
        return scale_to_ri(profile, target_ri)
    if target_iri is not None:
        return scale_to_iri(profile, target_iri)
    return profile


def _several_tracks(settings, common, target_ri, target_iri) -> RoadProfile:
    """`synthesize_road` for ``track_offsets_m``: `synthesize_iso8608_tracks`, scaled by the
    factor that brings its first track (the one-track road's) to the target."""
    offsets = settings["track_offsets_m"]
    if "track_width_m" in settings:
        raise InputError("give track_offsets_m or track_width_m, not both.")
    extra = {k: settings[k] for k in ("coherence", "coherence_scale", "coherence_rho")
             if k in settings}
    profile = synthesize_iso8608_tracks(**common, track_offsets_m=offsets, **extra)
    n_given = settings.get("tracks")
    if n_given is not None and (isinstance(n_given, bool) or n_given != profile.n_tracks):
        raise InputError(f"tracks = {n_given!r} does not match the {profile.n_tracks} offsets "
                         "of track_offsets_m; leave tracks out.")
    # The first track drawn is the one-track road of the same settings: the same factor
    # scales it to the same profile, bit for bit (by default a road is scaled by its
    # reference track, the one nearest y = 0, which is not this one in general).
    first = float(offsets[0])
    if target_ri is not None:
        return scale_to_ri(profile, target_ri, by_offset_m=first)
    if target_iri is not None:
        return scale_to_iri(profile, target_iri, by_offset_m=first)
    return profile

"""ISO 2631-1 whole-body vibration: frequency weightings, vibration dose value, comfort bands.

The weightings are the analog transfer functions of ISO 2631-1:1997 Annex A (MODEL.md section 7):

    H(s) = Hh(s) Hl(s) Ht(s) Hs(s)

    Hh = s^2 / (s^2 + s w1/Q1 + w1^2)                       band limit, high pass at f1
    Hl = w2^2 / (s^2 + s w2/Q2 + w2^2)                      band limit, low pass at f2
    Ht = (w4^2/w3) (s + w3) / (s^2 + s w4/Q4 + w4^2)        acceleration-velocity transition
    Hs = (s^2 + s w5/Q5 + w5^2) / (s^2 + s w6/Q6 + w6^2)    upward step (Wk only)

(each written as a ratio of polynomials in s so that f = 0 is well defined; multiplied out they
are the standard's 1/(1 + w1/(Q1 s) + (w1/s)^2), ... forms). The parameters are those of
ISO 2631-1:1997 Annex A (the same numbers are in ISO 8041:2005, reproduced in the Larson Davis
HVM200 Reference Manual, Table 3.1 "Parameters and transfer functions of the frequency
weightings (source: ISO 8041)"):

    ===== ====== ====== ===== ===== ===== ===== ===== ===== ===== ====  ======================
    name  f1 Hz  f2 Hz  f3 Hz f4 Hz  Q4   f5 Hz  Q5   f6 Hz  Q6    K    use
    ===== ====== ====== ===== ===== ===== ===== ===== ===== ===== ====  ======================
    Wk     0.4    100   12.5  12.5  0.63  2.37  0.91  3.35  0.91  1     vertical (z), seat
    Wd     0.4    100    2.0   2.0  0.63   -     -     -     -    1     horizontal (x, y)
    Wc     0.4    100    8.0   8.0  0.63   -     -     -     -    1     seat back (x)
    We     0.4    100    1.0   1.0  0.63   -     -     -     -    1     rotational (rad/s^2)
    ===== ====== ====== ===== ===== ===== ===== ===== ===== ===== ====  ======================

with Q1 = Q2 = 1/sqrt(2). The axis multiplying factors k of ISO 2631-1 clause 8 (for example
k = 1.4 for x and y, 0.8 for the seat back) are not part of the weightings and are not applied.

Time-domain weighting (`weight_signal`) is done exactly in the frequency domain: the record's
discrete Fourier transform is multiplied by the analog response H(j 2 pi f) at every bin and
transformed back. For content that is periodic in the record this reproduces the analog
filter's steady state to machine precision at every sampling rate (a bilinear IIR cascade
instead has frequency-warping errors near the 100 Hz band limit when sampling at 500 Hz).
For a general record the transform treats it as one period of a periodic signal, so the weighted
output carries a small leakage from the jump between the record's last and first samples,
instead of the start-up transient an IIR filter has; the tests bound both effects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from truckride_sweep.errors import InputError

__all__ = [
    "COMFORT_BANDS",
    "WEIGHTINGS",
    "WeightingParameters",
    "comfort_band",
    "vibration_dose_value",
    "weight_signal",
    "weighted_rms",
    "weighting_magnitude",
    "weighting_response",
]


@dataclass(frozen=True)
class WeightingParameters:
    """Parameters of one ISO 2631-1 frequency weighting (Annex A); None marks an absent stage."""

    name: str
    f1_hz: float
    q1: float
    f2_hz: float
    q2: float
    f3_hz: float
    f4_hz: float
    q4: float
    f5_hz: float | None = None
    q5: float | None = None
    f6_hz: float | None = None
    q6: float | None = None
    gain: float = 1.0
    description: str = ""


_Q_BAND = 1.0 / math.sqrt(2.0)

#: The four weightings offered, keyed by their ISO name (ISO 2631-1:1997 Annex A).
WEIGHTINGS: dict[str, WeightingParameters] = {
    "Wk": WeightingParameters(
        "Wk",
        0.4,
        _Q_BAND,
        100.0,
        _Q_BAND,
        12.5,
        12.5,
        0.63,
        2.37,
        0.91,
        3.35,
        0.91,
        description="vertical (z) acceleration, seated, standing or recumbent",
    ),
    "Wd": WeightingParameters(
        "Wd",
        0.4,
        _Q_BAND,
        100.0,
        _Q_BAND,
        2.0,
        2.0,
        0.63,
        description="horizontal (x, y) acceleration, seated or standing",
    ),
    "Wc": WeightingParameters(
        "Wc",
        0.4,
        _Q_BAND,
        100.0,
        _Q_BAND,
        8.0,
        8.0,
        0.63,
        description="seat-back (x) acceleration",
    ),
    "We": WeightingParameters(
        "We",
        0.4,
        _Q_BAND,
        100.0,
        _Q_BAND,
        1.0,
        1.0,
        0.63,
        description="rotational acceleration (roll, pitch, yaw), rad/s^2",
    ),
}

#: ISO 2631-1:1997 Annex C.2.3 likely comfort reactions to the weighted rms (m/s^2): each band's
#: published (lower, upper) limits. The published bands overlap; see `comfort_band` for the rule.
COMFORT_BANDS: tuple[tuple[str, float, float], ...] = (
    ("not uncomfortable", 0.0, 0.315),
    ("a little uncomfortable", 0.315, 0.63),
    ("fairly uncomfortable", 0.5, 1.0),
    ("uncomfortable", 0.8, 1.6),
    ("very uncomfortable", 1.25, 2.5),
    ("extremely uncomfortable", 2.0, math.inf),
)


def _parameters(name: str) -> WeightingParameters:
    if isinstance(name, str):
        for key, params in WEIGHTINGS.items():
            if key.lower() == name.strip().lower():
                return params
    raise InputError(f"unknown frequency weighting {name!r}; use one of {', '.join(WEIGHTINGS)}.")


def _response(params: WeightingParameters, frequency_hz: np.ndarray) -> np.ndarray:
    """Complex analog response H(j 2 pi f) (no validation; frequency_hz >= 0 float array)."""
    s = 2j * np.pi * frequency_hz
    s2 = s * s
    w1 = 2.0 * np.pi * params.f1_hz
    w2 = 2.0 * np.pi * params.f2_hz
    w3 = 2.0 * np.pi * params.f3_hz
    w4 = 2.0 * np.pi * params.f4_hz
    h = s2 / (s2 + s * (w1 / params.q1) + w1 * w1)
    h = h * (w2 * w2) / (s2 + s * (w2 / params.q2) + w2 * w2)
    h = h * (w4 * w4 / w3) * (s + w3) / (s2 + s * (w4 / params.q4) + w4 * w4)
    if params.f5_hz is not None:
        w5 = 2.0 * np.pi * params.f5_hz
        w6 = 2.0 * np.pi * params.f6_hz
        h = h * (s2 + s * (w5 / params.q5) + w5 * w5) / (s2 + s * (w6 / params.q6) + w6 * w6)
    return params.gain * h


def _frequencies(frequency_hz) -> np.ndarray:
    f = np.asarray(frequency_hz, dtype=float)
    if not np.all(np.isfinite(f)) or np.any(f < 0.0):
        raise InputError(
            "frequency_hz must be finite and non-negative; remove negative or NaN entries."
        )
    return f


def weighting_response(name: str, frequency_hz) -> np.ndarray:
    """Complex analog frequency response H(j 2 pi f) of an ISO 2631-1 weighting.

    Parameters
    ----------
    name : str
        "Wk", "We", "Wd" or "Wc" (case-insensitive).
    frequency_hz : array_like
        Frequencies in Hz, finite and >= 0.

    Returns
    -------
    numpy.ndarray
        Complex response, same shape as `frequency_hz`, band limiting included.
    """
    return _response(_parameters(name), _frequencies(frequency_hz))


def weighting_magnitude(name: str, frequency_hz) -> np.ndarray:
    """Analog magnitude |H(j 2 pi f)| of an ISO 2631-1 weighting, band limiting included.

    Parameters
    ----------
    name : str
        "Wk", "We", "Wd" or "Wc" (case-insensitive).
    frequency_hz : array_like
        Frequencies in Hz, finite and >= 0.

    Returns
    -------
    numpy.ndarray
        The weighting factor (dimensionless), same shape as `frequency_hz`; for example
        Wk(1 Hz) = 0.482 and Wk(6.3 Hz) = 1.054, as in ISO 2631-1 Table 3.
    """
    return np.abs(weighting_response(name, frequency_hz))


@lru_cache(maxsize=32)
def _bin_response(name: str, n_samples: int, sample_rate_hz: float) -> np.ndarray:
    f = np.fft.rfftfreq(n_samples, d=1.0 / sample_rate_hz)
    h = _response(WEIGHTINGS[name], f)
    h.setflags(write=False)
    return h


def _signal(signal, what: str = "signal") -> np.ndarray:
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1:
        raise InputError(f"{what} must be a one-dimensional array; pass one channel at a time.")
    if x.size < 2:
        raise InputError(f"{what} has {x.size} samples; pass at least 2.")
    if not np.all(np.isfinite(x)):
        raise InputError(f"{what} contains NaN or infinite values; remove or fill them.")
    return x


def _positive_hz(value, what: str) -> float:
    """A finite positive number of Hz, or an `InputError` naming `what`."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what}={value!r} is not a number; pass a value in Hz.") from None
    if not math.isfinite(x) or x <= 0.0:
        raise InputError(f"{what}={value!r} must be a positive number of Hz.")
    return x


def _rate(sample_rate_hz) -> float:
    return _positive_hz(sample_rate_hz, "sample_rate_hz")


def weight_signal(name: str, signal, sample_rate_hz: float) -> np.ndarray:
    """Apply an ISO 2631-1 frequency weighting to a uniformly sampled signal.

    The record is weighted exactly in the frequency domain: rfft, multiplication of every bin by
    the analog H(j 2 pi f_k), irfft. The record is thereby treated as one period of a periodic
    signal: content periodic in the record is weighted exactly (magnitude and phase) at any
    sampling rate, with no start-up transient; for other content the jump between the last and
    the first sample leaks a little, mostly below the 0.4 Hz band limit (see the tests for the
    bounds). The mean is removed (H(0) = 0).

    Parameters
    ----------
    name : str
        "Wk", "We", "Wd" or "Wc".
    signal : array_like
        One-dimensional record, finite, at least 2 samples (m/s^2, or rad/s^2 for We).
    sample_rate_hz : float
        Sampling rate in Hz.

    Returns
    -------
    numpy.ndarray
        Weighted signal, float64, same length and unit as `signal`.
    """
    params = _parameters(name)
    x = _signal(signal)
    fs = _rate(sample_rate_hz)
    return _weight(params.name, x, fs)


def _weight(name: str, x: np.ndarray, fs: float) -> np.ndarray:
    """Unvalidated kernel of `weight_signal`."""
    n = x.size
    spectrum = np.fft.rfft(x - x.mean())
    spectrum *= _bin_response(name, n, fs)
    return np.fft.irfft(spectrum, n)


def _weighted_rms(name: str, x: np.ndarray, fs: float) -> float:
    """rms of `_weight(name, x, fs)` by Parseval's theorem, without the inverse transform.

    irfft keeps only the real part of the DC and (even n) Nyquist bins, so those enter through
    their real parts; every other bin stands for itself and its conjugate.
    """
    n = x.size
    w = np.fft.rfft(x - x.mean())
    w *= _bin_response(name, n, fs)
    p = w.real * w.real + w.imag * w.imag
    total = 2.0 * float(np.sum(p[1:])) + w[0].real ** 2
    if n % 2 == 0:
        total += w[-1].real ** 2 - 2.0 * p[-1]
    return math.sqrt(total) / n


def weighted_rms(name: str, signal, sample_rate_hz: float) -> float:
    """Root mean square of the weighted signal (ISO 2631-1 eq. 1), same unit as `signal`."""
    return _weighted_rms(_parameters(name).name, _signal(signal), _rate(sample_rate_hz))


def vibration_dose_value(weighted_signal, sample_rate_hz: float) -> float:
    """Fourth-power vibration dose value, VDV = (integral of a_w(t)^4 dt)^(1/4) (ISO 2631-1 eq. 5).

    Parameters
    ----------
    weighted_signal : array_like
        An already weighted acceleration a_w (m/s^2), uniformly sampled.
    sample_rate_hz : float
        Sampling rate in Hz; the integral is the rectangle sum times 1/sample_rate_hz.

    Returns
    -------
    float
        VDV in m/s^1.75 (rad/s^1.75 for a rotational signal).
    """
    a = _signal(weighted_signal, "weighted_signal")
    fs = _rate(sample_rate_hz)
    return _vdv(a, fs)


def _vdv(a: np.ndarray, fs: float) -> float:
    a2 = a * a
    return float((np.sum(a2 * a2) / fs) ** 0.25)


def comfort_band(rms_weighted_ms2: float) -> str:
    """Likely comfort reaction to a weighted rms acceleration (ISO 2631-1:1997 Annex C.2.3).

    The published bands overlap (0.315-0.63, 0.5-1, 0.8-1.6, 1.25-2.5 m/s^2, ...). The rule used
    here is deterministic and conservative: a value belongs to the most severe band whose lower
    limit it has reached. The thresholds are therefore 0.315, 0.5, 0.8, 1.25 and 2.0 m/s^2, and a
    value exactly on a threshold belongs to the band above it.

    Parameters
    ----------
    rms_weighted_ms2 : float
        Frequency-weighted rms acceleration in m/s^2, finite and >= 0.

    Returns
    -------
    str
        One of "not uncomfortable", "a little uncomfortable", "fairly uncomfortable",
        "uncomfortable", "very uncomfortable", "extremely uncomfortable".
    """
    a = float(rms_weighted_ms2)
    if not math.isfinite(a) or a < 0.0:
        raise InputError(
            f"weighted rms {rms_weighted_ms2!r} must be a finite acceleration >= 0 in m/s^2."
        )
    band = COMFORT_BANDS[0][0]
    for label, lower, _upper in COMFORT_BANDS:
        if a >= lower:
            band = label
    return band

"""The self-excitations of each axle, or of each wheel in 3-D (docs/model.md sections 4, 10.6
and 11): wheel unbalance (m e), elliptical radial run-out and, in 3-D, couple unbalance, each
with its phase. Their names (``me_axle{k}_kgm`` ...; ``_f``/``_r`` on two-axle vehicles;
``me_axle{k}_left_kgm``, ``couple_axle{k}_left_kgm2`` ... in 3-D), their checks, and their
packing and evaluation for the kernel.
"""

from __future__ import annotations

import math
import re
from functools import lru_cache

import numpy as np
from numba import njit

from truckride_sweep.core.checks import check_number
from truckride_sweep.core.errors import InputError
from truckride_sweep.core.jitcache import refresh_cache_of

#: The two-axle names (front ``_f`` = axle 1, rear ``_r`` = axle 2), kept as aliases.
UNBALANCE = ("me_f_kgm", "me_r_kgm")
UNBALANCE_PHASE = ("unbalance_phase_f_deg", "unbalance_phase_r_deg")
RUNOUT = ("runout_f_m", "runout_r_m")
RUNOUT_PHASE = ("runout_phase_f_deg", "runout_phase_r_deg")
#: Excitation magnitudes (zero or positive); all zero is the balanced and uniform vehicle.
MAGNITUDES = UNBALANCE + RUNOUT
#: Excitation phases in degrees (any finite value).
PHASES = UNBALANCE_PHASE + RUNOUT_PHASE
#: The two-axle excitation names with their kind of number. Defaults are all zero.
EXCITATIONS: dict[str, str] = {
    **dict.fromkeys(UNBALANCE, "nonneg"),
    **dict.fromkeys(UNBALANCE_PHASE, "finite"),
    **dict.fromkeys(RUNOUT, "nonneg"),
    **dict.fromkeys(RUNOUT_PHASE, "finite"),
}
#: Quantities per axle: unit suffix and kind of number, in column order.
QUANTITIES: dict[str, tuple[str, str]] = {
    "me": ("kgm", "nonneg"),
    "unbalance_phase": ("deg", "finite"),
    "runout": ("m", "nonneg"),
    "runout_phase": ("deg", "finite"),
}
#: Largest run-out as a fraction of the wheel radius: beyond it the small-run-out model of
#: docs/model.md section 4 does not apply.
MAX_RUNOUT_FRACTION = 0.1

_NAME_RE = re.compile(
    r"^(me|unbalance_phase|runout_phase|runout)_(?:axle([0-9]+)|(f|r))_(kgm|deg|m)$")


def axle_name(quantity: str, k: int) -> str:
    """Canonical name of a quantity of axle k, e.g. ``me_axle3_kgm``."""
    return f"{quantity}_axle{k}_{QUANTITIES[quantity][0]}"


@lru_cache(maxsize=64)
def axle_names(n_axles: int) -> tuple[str, ...]:
    """Canonical excitation names of a vehicle, axle by axle (cached: every job asks)."""
    return tuple(axle_name(q, k) for k in range(1, n_axles + 1) for q in QUANTITIES)


@lru_cache(maxsize=4096)
def parse_name(name: str) -> tuple[str, int | None, str | None] | None:
    """(quantity, axle number or None, "f"/"r" or None) of an excitation name, or None if the
    name is not one."""
    m = _NAME_RE.match(name) if isinstance(name, str) else None
    if m is None or QUANTITIES[m.group(1)][0] != m.group(4):
        return None
    return m.group(1), (int(m.group(2)) if m.group(2) else None), m.group(3)


def is_excitation(name: str) -> bool:
    """Whether `name` is an excitation name (per axle, two-axle alias or, for 3-D, per
    wheel)."""
    return parse_name(name) is not None or parse_wheel_name(name) is not None


@lru_cache(maxsize=4096)
def excitation_kind(name: str) -> str:
    """Kind of number of an excitation name ("nonneg" or "finite")."""
    parsed = parse_name(name)
    wheel = parse_wheel_name(name)
    if parsed is None and wheel is not None:
        return WHEEL_QUANTITIES[wheel[0]][1]
    if parsed is None:
        raise InputError(f"{name!r} is not an excitation name; use e.g. me_axle2_kgm.")
    return QUANTITIES[parsed[0]][1]


def is_magnitude(name: str) -> bool:
    """An unbalance, couple or run-out amplitude (not a phase)."""
    parsed = parse_name(name) or parse_wheel_name(name)
    return parsed is not None and parsed[0] in ("me", "runout", "couple")


def is_phase(name: str) -> bool:
    """An unbalance, couple or run-out phase."""
    parsed = parse_name(name) or parse_wheel_name(name)
    return parsed is not None and parsed[0] in ("unbalance_phase", "runout_phase",
                                                "couple_phase")


@lru_cache(maxsize=4096)
def canonical_name(name: str, n_axles: int, two_axle: bool, vehicle_name: str = "") -> str:
    """The per-axle name of an excitation given per axle or by a two-axle alias.

    Raises
    ------
    InputError
        For an axle the vehicle does not have, or ``_f``/``_r`` on a vehicle that does not
        have exactly two axles on one body.
    """
    parsed = parse_name(name)
    if parsed is None and parse_wheel_name(name) is not None:
        raise InputError(f"{name} is a per-wheel excitation, which needs the 3-D model; set "
                         "plane = \"3d\" or give the axle's value (e.g. me_axle2_kgm).")
    if parsed is None:
        raise InputError(f"unknown excitation {name!r}; per axle they are me_axle{{k}}_kgm, "
                         "unbalance_phase_axle{k}_deg, runout_axle{k}_m and "
                         "runout_phase_axle{k}_deg (axle 1 is the front).")
    quantity, k, fr = parsed
    label = f"vehicle {vehicle_name!r}" if vehicle_name else "the vehicle"
    if fr is not None:
        if not two_axle:
            raise InputError(f"{name} names the rear/front axle of a two-axle vehicle, but "
                             f"{label} has {n_axles} axles; use {axle_name(quantity, n_axles)} "
                             "or another axle number.")
        k = 1 if fr == "f" else 2
    if not 1 <= k <= n_axles:
        raise InputError(f"{name} names axle {k}, but {label} has axles 1 to {n_axles}; use "
                         "an axle number it has.")
    return axle_name(quantity, k)


def resolve_excitations(exc: dict[str, float], n_axles: int, two_axle: bool,
                        vehicle_name: str = "") -> dict[str, float]:
    """Checked per-axle excitations of every axle (missing ones zero), from names given per
    axle or by alias.

    Raises
    ------
    InputError
        For an unknown name or axle, a value of the wrong kind, or a quantity given twice.
    """
    out = dict.fromkeys(axle_names(n_axles), 0.0)
    given: dict[str, str] = {}
    for name, value in exc.items():
        canon = canonical_name(name, n_axles, two_axle, vehicle_name)
        if canon in given:
            raise InputError(f"{name} and {given[canon]} are the same excitation; give it "
                             "once.")
        given[canon] = name
        out[canon] = check_number(value, name, excitation_kind(name))
    return out


def _checked_runout(exc: dict[str, float], name: str, radius_m: float) -> float:
    """The run-out `name` of `exc`, checked against the small run-out of the model."""
    dr = exc[name]
    if dr > MAX_RUNOUT_FRACTION * radius_m:
        raise InputError(
            f"{name} = {dr} m is more than a tenth of the wheel radius ({radius_m} m), outside "
            "the small run-out the model is meant for; give the run-out in metres "
            "(2 mm = 0.002).")
    return dr


def pack_axle_excitations(radii_m: np.ndarray, exc: dict[str, float],
                          speed_ms: float) -> np.ndarray:
    """Check the run-outs against the wheel radii and pack the per-axle constants of the kernel,
    (n_axles, 8): (m e) omega^2, cos phi, sin phi, dr_max, cos 2 phi_r, sin 2 phi_r, R,
    omega = V / R (docs/model.md section 10.6). `exc` holds the canonical names
    (`resolve_excitations`)."""
    n = len(radii_m)
    out = np.empty((n, 8))
    for k in range(1, n + 1):
        r = float(radii_m[k - 1])
        dr = _checked_runout(exc, axle_name("runout", k), r)
        omega = speed_ms / r
        phi = math.radians(exc[axle_name("unbalance_phase", k)])
        phr = math.radians(exc[axle_name("runout_phase", k)])
        out[k - 1] = (exc[axle_name("me", k)] * omega * omega, math.cos(phi), math.sin(phi),
                      dr, math.cos(2.0 * phr), math.sin(2.0 * phr), r, omega)
    return out


# --------------------------------------------------------------------------- 3-D: per wheel
#: Quantities per wheel in 3-D: unit suffix and kind of number, in column order. The couple
#: (two-plane) unbalance (m e w) is a roll moment on the axle (design note section 5).
WHEEL_QUANTITIES: dict[str, tuple[str, str]] = {
    **QUANTITIES,
    "couple": ("kgm2", "nonneg"),
    "couple_phase": ("deg", "finite"),
}
SIDES = ("left", "right")
_WHEEL_RE = re.compile(
    r"^(me|unbalance_phase|runout_phase|runout|couple_phase|couple)_(?:axle([0-9]+)|(f|r))"
    r"(?:_(left|right))?_(kgm2|kgm|deg|m)$")


def wheel_name(quantity: str, k: int, side: str) -> str:
    """Canonical name of a quantity of one wheel, e.g. ``me_axle2_left_kgm``."""
    return f"{quantity}_axle{k}_{side}_{WHEEL_QUANTITIES[quantity][0]}"


@lru_cache(maxsize=64)
def wheel_names(n_axles: int) -> tuple[str, ...]:
    """Canonical per-wheel excitation names of a 3-D vehicle, axle by axle, left then right
    (cached: every job asks)."""
    return tuple(wheel_name(q, k, side) for k in range(1, n_axles + 1) for side in SIDES
                 for q in WHEEL_QUANTITIES)


@lru_cache(maxsize=4096)
def parse_wheel_name(name: str) -> tuple[str, int | None, str | None, str | None] | None:
    """(quantity, axle number or None, "f"/"r" or None, side or None) of a 3-D excitation name
    (per wheel, or per axle), or None if the name is not one."""
    m = _WHEEL_RE.match(name) if isinstance(name, str) else None
    if m is None or WHEEL_QUANTITIES[m.group(1)][0] != m.group(5):
        return None
    return m.group(1), (int(m.group(2)) if m.group(2) else None), m.group(3), m.group(4)


def resolve_wheel_excitations(exc: dict[str, float], n_axles: int, two_axle: bool,
                              vehicle_name: str = "") -> dict[str, float]:
    """Checked per-wheel excitations of a 3-D vehicle (`wheel_names`, missing ones zero).

    Rules (design note section 5): an axle-level unbalance ``me_axle{k}_kgm`` gives each
    wheel half, in phase (so that the symmetric vehicle is the pitch-plane one); axle-level
    run-outs and phases apply to both wheels; a wheel's key without its partner's gives the
    partner the same value; a couple is per wheel only.

    Raises
    ------
    InputError
        For an unknown name or axle, a value of the wrong kind, a quantity given twice, or one
        given both per axle and per wheel.
    """
    label = f"vehicle {vehicle_name!r}" if vehicle_name else "the vehicle"
    axle_level: dict[tuple[str, int], float] = {}
    side_level: dict[tuple[str, int, str], float] = {}
    given: dict[tuple, str] = {}
    for name, value in exc.items():
        parsed = parse_wheel_name(name)
        if parsed is None:
            raise InputError(
                f"unknown excitation {name!r}; per wheel they are me_axle{{k}}_left_kgm, "
                "unbalance_phase_axle{k}_left_deg, runout_axle{k}_left_m, "
                "runout_phase_axle{k}_left_deg, couple_axle{k}_left_kgm2 and "
                "couple_phase_axle{k}_left_deg (or _right; axle 1 is the front).")
        quantity, k, fr, side = parsed
        if fr is not None:
            if not two_axle:
                raise InputError(f"{name} names the rear/front axle of a two-axle vehicle, but "
                                 f"{label} has {n_axles} axles; use _axle{{k}}.")
            k = 1 if fr == "f" else 2
        if not 1 <= k <= n_axles:
            raise InputError(f"{name} names axle {k}, but {label} has axles 1 to {n_axles}; "
                             "use an axle number it has.")
        key = (quantity, k, side)
        if key in given:
            raise InputError(f"{name} and {given[key]} are the same excitation; give it once.")
        given[key] = name
        v = check_number(value, name, WHEEL_QUANTITIES[quantity][1])
        if side is None:
            if quantity.startswith("couple"):
                raise InputError(f"{name}: a couple unbalance is per wheel; give "
                                 f"{wheel_name(quantity, k, 'left')} (and _right).")
            axle_level[(quantity, k)] = v
        else:
            side_level[key] = v
    for quantity, k, side in side_level:
        if (quantity, k) in axle_level:
            raise InputError(f"{given[(quantity, k, side)]} and {given[(quantity, k, None)]} "
                             "give the same quantity per wheel and per axle; give one.")
    out: dict[str, float] = {}
    for k in range(1, n_axles + 1):
        for side in SIDES:
            other = "right" if side == "left" else "left"
            for quantity in WHEEL_QUANTITIES:
                if (quantity, k, side) in side_level:
                    v = side_level[(quantity, k, side)]
                elif (quantity, k, other) in side_level:
                    v = side_level[(quantity, k, other)]
                else:
                    v = axle_level.get((quantity, k), 0.0)
                    if quantity == "me":
                        v = 0.5 * v
                out[wheel_name(quantity, k, side)] = v
    return out


def pack_wheel_excitations(tire_sets, exc: dict[str, float], speed_ms: float) -> np.ndarray:
    """The kernel's excitation rows of a 3-D model, one per tire set (`pack_axle_excitations`'
    columns; docs/model.md section 11.3).

    The couple M_w = (m e w)_w omega^2 sin(omega t - phi_c,w) of each wheel is a roll moment
    on its axle; the two sets of the axle carry it exactly as the forces +M/B (left) and -M/B
    (right), B the tire track, since their rows differ by B times the axle's roll row. Being
    at the wheel rate, it adds to each side's unbalance force as one sinusoid (phasor sum).
    `tire_sets` are `assembly.TireSet` (with ``side`` and ``y_m``); `exc` holds
    `resolve_wheel_excitations`.
    """
    out = np.empty((len(tire_sets), AX_WIDTH))
    for j, t in enumerate(tire_sets):
        r = t.radius_m
        k, side = t.axle, t.side
        dr = _checked_runout(exc, wheel_name("runout", k, side), r)
        omega = speed_ms / r
        w2 = omega * omega
        phi = math.radians(exc[wheel_name("unbalance_phase", k, side)])
        phr = math.radians(exc[wheel_name("runout_phase", k, side)])
        amp, cos_p, sin_p = exc[wheel_name("me", k, side)] * w2, math.cos(phi), math.sin(phi)
        couples = [(exc[wheel_name("couple", k, w)], math.radians(
            exc[wheel_name("couple_phase", k, w)])) for w in SIDES]
        if any(c > 0.0 for c, _ in couples):
            sign = (1.0 if side == "left" else -1.0) / (2.0 * abs(t.y_m))
            x = amp * cos_p + sign * w2 * sum(c * math.cos(p) for c, p in couples)
            y = amp * sin_p + sign * w2 * sum(c * math.sin(p) for c, p in couples)
            amp = math.hypot(x, y)
            cos_p, sin_p = (x / amp, y / amp) if amp > 0.0 else (1.0, 0.0)
        out[j] = (amp, cos_p, sin_p, dr, math.cos(2.0 * phr), math.sin(2.0 * phr), r, omega)
    return out


# --------------------------------------------------------------------------- kernel helpers
#: Columns of the packed per-axle constants.
AX_ME_W2, AX_COS_PHI, AX_SIN_PHI, AX_DR, AX_COS_2PHR, AX_SIN_2PHR, AX_R, AX_OMEGA = range(8)
AX_WIDTH = 8


@njit(nogil=True, cache=True, inline="always")
def runout(cos_wt, sin_wt, dr_max, r, cos2p, sin2p):
    """Radial run-out dr(t) of the elliptical wheel (docs/model.md section 4; (2.32)-(2.39)).

    With psi = omega t + phi + pi/2, a = R + dr_max, b = R:
    dr = a b / sqrt(b^2 cos^2 psi + a^2 sin^2 psi) - b. The double-angle form needs only
    cos/sin of omega t (carried by the caller) and cos/sin of 2 phi (``cos2p``, ``sin2p``).
    """
    if dr_max == 0.0:
        return 0.0
    a = r + dr_max
    # cos(2 psi) = -cos(2 omega t + 2 phi)
    cos2wt = cos_wt * cos_wt - sin_wt * sin_wt
    sin2wt = 2.0 * sin_wt * cos_wt
    cos2psi = -(cos2wt * cos2p - sin2wt * sin2p)
    cos_sq = 0.5 * (1.0 + cos2psi)
    sin_sq = 0.5 * (1.0 - cos2psi)
    return a * r / math.sqrt(r * r * cos_sq + a * a * sin_sq) - r


@njit(nogil=True, cache=True, inline="always")
def axle_excitations(cw, sw, ax, n_axles, u_out, dr_out):
    """Unbalance force U_k = (m e)_k omega_k^2 sin(omega_k t - phi_k) and run-out dr_k of every
    axle at its own wheel angle (cos, sin)(omega_k t) = (``cw[k]``, ``sw[k]``) (docs/model.md
    sections 4 and 10.6). All arguments are `contact.data_pointer` pointers but ``n_axles``;
    ``ax`` is `pack_axle_excitations`, row-major."""
    for k in range(n_axles):
        b = AX_WIDTH * k
        c = cw[k]
        s = sw[k]
        u_out[k] = ax[b + AX_ME_W2] * (s * ax[b + AX_COS_PHI] - c * ax[b + AX_SIN_PHI])
        dr_out[k] = runout(c, s, ax[b + AX_DR], ax[b + AX_R], ax[b + AX_COS_2PHR],
                           ax[b + AX_SIN_2PHR])


# Before any cached function of this folder is loaded (core/jitcache.py says why).
refresh_cache_of(axle_excitations)

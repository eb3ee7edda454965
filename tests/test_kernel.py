"""Validation of the simulation core (docs/model.md sections 1-6) against independent results.

Every test names the source of its expected number and its tolerance.
"""

from __future__ import annotations

import dataclasses
import decimal
import math

import numpy as np
import pytest
from numba import njit

from truckride_sweep.core.errors import InputError
from truckride_sweep.core.pointers import data_pointer, keep_alive
from truckride_sweep.measures.metrics import job_measures
from truckride_sweep.measures.stream import stream_layout
from truckride_sweep.model import kernel
from truckride_sweep.model.assembly import kernel_tables_of, model_of
from truckride_sweep.model.contact import footprint_geometry, road_tables
from truckride_sweep.model.excitations import (
    pack_axle_excitations,
    resolve_excitations,
    runout,
)
from truckride_sweep.model.modes import system_matrices
from truckride_sweep.model.simulate import (
    fast_length_at_most,
    prepare_road,
    simulate,
)
from truckride_sweep.model.vehicle import get_preset
from truckride_sweep.roads.profile import RoadProfile
from truckride_sweep.roads.shipped import load_road

TRUCK = get_preset()
R = TRUCK.wheel_radius_m
MODEL = model_of(TRUCK)
#: Static loads, half-angles and radial stiffnesses of the front and rear tire sets.
P_F, P_R = (t.load_n for t in MODEL.tire_sets)


def flat_road(length_m: float = 800.0, spacing_m: float = 0.05) -> RoadProfile:
    return RoadProfile("flat", spacing_m, np.zeros(int(round(length_m / spacing_m)) + 1))


BARE = stream_layout((), (), 1000.0)  # a stream without channels: the kernel alone


def bare_integrate(road_z, dx, aux, speed_ms, x0, dt, n_steps, record_every, tire_model,
                   y_init, vehicle=TRUCK, **excitations):
    """`kernel.integrate` of a vehicle with no streamed measures and no physical bounds
    (infinite); returns the record array, its rows (`kernel.channel_layout`) and the status."""
    tab = kernel_tables_of(vehicle)
    exc = resolve_excitations(excitations, vehicle.n_axles, vehicle.two_axle)
    ax = pack_axle_excitations(np.array([a.tire.radius_m for a in vehicle.axles]), exc,
                               speed_ms)
    rec, status, step, _i, _value = kernel.integrate(
        road_z, dx, aux, tab.n_dof, *tab.arrays(), ax, speed_ms, x0, dt, n_steps, record_every,
        tire_model, y_init, np.full(tab.ts_i.shape[0], np.inf),
        np.full(tab.el_i.shape[0], np.inf), tab.groups, BARE.new_accumulator(), BARE.lay,
        BARE.coef, np.zeros(0), 0)
    rows = kernel.channel_layout(tab.n_dof, tab.n_states, tab.ts_i.shape[0], 0)
    return rec, rows, status


def spectrum_peak_hz(signal: np.ndarray, sample_rate_hz: float, fmin_hz: float = 1.0) -> float:
    """Frequency of the largest Hann-windowed FFT bin above fmin_hz, refined by a parabola."""
    x = (signal - signal.mean()) * np.hanning(signal.size)
    mag = np.abs(np.fft.rfft(x))
    f = np.fft.rfftfreq(signal.size, 1.0 / sample_rate_hz)
    mag[f < fmin_hz] = 0.0
    k = int(np.argmax(mag))
    a, b, c = np.log(mag[k - 1 : k + 2])
    return f[k] + 0.5 * (a - c) / (a - 2 * b + c) * (f[1] - f[0])


# --------------------------------------------------------------------------- static equilibrium
@pytest.mark.parametrize("tire_model", ["footprint", "point"])
def test_rest_on_flat_road_is_equilibrium(tire_model):
    """docs/model.md section 2: at rest on a flat road every acceleration is zero to 1e-9 and both
    tire forces equal the static loads P_f, P_r (to 1e-9 relative)."""
    res = simulate(TRUCK, flat_road(300), speed_kmh=60, duration_s=5, run_in_s=0,
                   tire_model=tire_model)
    for ch in (res.acc_bounce_ms2, res.acc_pitch_rads2, res.acc_unsprung_f_ms2,
               res.acc_unsprung_r_ms2):
        assert np.max(np.abs(ch)) < 1e-9
    np.testing.assert_allclose(res.force_f_n, P_F, rtol=1e-9)
    np.testing.assert_allclose(res.force_r_n, P_R, rtol=1e-9)
    if tire_model == "footprint":
        np.testing.assert_allclose(res.alpha_r_rad, MODEL.tire_sets[1].alpha_rad, rtol=1e-9)


def test_static_loads_and_radial_stiffness():
    """docs/model.md sections 2-3, by hand: P_f = M g l_r / L + m_uf g = 31 304.9 N,
    P_r = M g l_f / L + m_ur g = 49 195.9 N; K_r reproduces P at the static half-angle."""
    g = 9.81
    assert P_F == pytest.approx(7200 * g * 2.44 / 6.19 + 353 * g, rel=1e-12)
    assert P_R == pytest.approx(7200 * g * 3.75 / 6.19 + 653 * g, rel=1e-12)
    for axle, ts in zip("fr", MODEL.tire_sets, strict=True):
        p, a, kr = ts.load_n, ts.alpha_rad, ts.k_radial_npmrad
        assert 2 * kr * R * (math.sin(a) - a * math.cos(a)) == pytest.approx(p, rel=1e-12)
        delta = p / getattr(TRUCK, f"k_tire_{axle}_npm")
        assert math.cos(a) == pytest.approx((R - delta) / R, rel=1e-12)


# --------------------------------------------------------------------------- contact geometry
def test_contact_flat_road_alpha_from_deflection():
    """Flat road, centre at R - delta: chord at z = 0, cos(alpha) = (R - delta)/R and the patch
    is 2 sqrt(R^2 - (R - delta)^2) long (circle-line geometry)."""
    delta = 0.03
    g = footprint_geometry(np.zeros(201), 0.05, 5.0, R - delta, R)
    assert g["case"] == 1
    assert math.cos(g["alpha_rad"]) == pytest.approx((R - delta) / R, rel=1e-12)
    assert g["patch_length_m"] == pytest.approx(2 * math.sqrt(R**2 - (R - delta) ** 2), rel=1e-12)
    assert g["gamma_rad"] == pytest.approx(0.0, abs=1e-14)


def test_contact_ramp():
    """Road z = s x: the chord lies on the line, so gamma = atan(s) and cos(alpha) is the
    distance from the centre to the line over R: |s xc - zc| / (R sqrt(1 + s^2))."""
    s = 0.04
    x = np.arange(201) * 0.05
    xc, zc = 5.0, s * 5.0 + R - 0.025
    g = footprint_geometry(s * x, 0.05, xc, zc, R)
    d = abs(s * xc - zc) / math.sqrt(1 + s * s)
    assert g["case"] == 1
    assert math.cos(g["alpha_rad"]) == pytest.approx(d / R, rel=1e-12)
    assert g["gamma_rad"] == pytest.approx(math.atan(s), rel=1e-12)
    # Both end points are on the circle and on the road line.
    for xe, ze in ((g["x1_m"], g["z1_m"]), (g["x2_m"], g["z2_m"])):
        assert (xe - xc) ** 2 + (ze - zc) ** 2 == pytest.approx(R * R, rel=1e-12)
        assert ze == pytest.approx(s * xe, abs=1e-12)


def test_contact_single_step():
    """A 20 mm step up between x = 5.00 and 5.05 m under a wheel at rest on the lower level:
    P1 is on the flat z = 0 at x = xc - sqrt(R^2 - zc^2); P2 is on the upper level z = h at
    x = xc + sqrt(R^2 - (zc - h)^2), because the step's segment lies inside the circle."""
    h = 0.02
    z = np.zeros(201)
    z[101:] = h  # x >= 5.05
    xc, zc = 5.02, R - 0.025
    g = footprint_geometry(z, 0.05, xc, zc, R)
    assert g["case"] == 1
    assert g["x1_m"] == pytest.approx(xc - math.sqrt(R**2 - zc**2), abs=1e-12)
    assert g["z1_m"] == pytest.approx(0.0, abs=1e-14)
    assert g["x2_m"] == pytest.approx(xc + math.sqrt(R**2 - (zc - h) ** 2), abs=1e-12)
    assert g["z2_m"] == pytest.approx(h, abs=1e-14)
    chord = math.hypot(g["x2_m"] - g["x1_m"], g["z2_m"] - g["z1_m"])
    assert g["patch_length_m"] == pytest.approx(chord, rel=1e-12)


def test_contact_coarse_profile_no_vertex_inside():
    """Spacing 0.6 m, centre half-way between two vertices, 8 mm deflection: the patch
    (2 sqrt(R^2 - (R - 0.008)^2) = 0.178 m) is shorter than the segment, no vertex is inside,
    and the chord is cut from the segment under the centre (docs/model.md section 3, step 3)."""
    delta = 0.008
    z = np.zeros(41)
    xc = 10 * 0.6 + 0.3
    g = footprint_geometry(z, 0.6, xc, R - delta, R)
    assert g["case"] == 2
    assert g["patch_length_m"] == pytest.approx(2 * math.sqrt(R**2 - (R - delta) ** 2), rel=1e-12)
    # Lifted clear of the road: no contact at all (wheel hop).
    assert footprint_geometry(z, 0.6, xc, R + 1e-4, R)["case"] == 0


def _brute_force_chord(z, dx, xc, zc, r):
    """docs/model.md section 3 read literally, every vertex and every segment of the shadow
    tested: tests/reference_multibody.py's independent `footprint_contact` (decision D3)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from reference_multibody import footprint_contact as reference_contact

    c = reference_contact(z, dx, xc, zc, r)
    return None if c is None else ((c.x1, c.z1), (c.x2, c.z2))


def test_contact_off_centre_cut_on_a_coarse_profile():
    """Spacing 0.5 m, a flat segment under the centre that the circle does not reach, the next
    segment rising 0.3 m: no vertex is inside, and the circle cuts the segment beside the one
    under the centre (distance 0.472 m < R from the centre). The kernel finds that chord (the
    case today's contact search missed, where F was 0) and it equals the brute-force search of
    every shadow segment to 1e-12 m."""
    z = np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.6, 0.9, 1.2])
    xc, zc = 1.45, R + 0.02  # under the flat segment [1.0, 1.5]
    g = footprint_geometry(z, 0.5, xc, zc, R)
    assert g["case"] == 2 and g["patch_length_m"] > 0.05
    assert g["x1_m"] > 1.5  # on the rising segment, not under the centre
    want = _brute_force_chord(z, 0.5, xc, zc, R)
    np.testing.assert_allclose([g["x1_m"], g["z1_m"], g["x2_m"], g["z2_m"]],
                               [*want[0], *want[1]], atol=1e-12)


def test_contact_search_matches_brute_force_on_random_roads():
    """The kernel scans only the part of the shadow that can hold a vertex inside the circle
    (bounded with the shadow maximum). On random rough roads and random wheel heights it must
    find exactly the chord of a literal scan of the whole shadow (to 1e-12 m)."""
    rng = np.random.default_rng(7)
    for trial in range(400):
        dx = rng.choice([0.01, 0.05, 0.25, 0.3, 0.6])
        n = int(12 / dx)
        z = np.cumsum(rng.normal(0, 0.004 * math.sqrt(dx / 0.05), n))
        xc = rng.uniform(3.0, (n - 1) * dx - 3.0)
        i = int(xc // dx)
        zc = max(z[i], z[i + 1]) + R - rng.uniform(-0.005, 0.06)
        g = footprint_geometry(z, dx, xc, zc, R)
        want = _brute_force_chord(z, dx, xc, zc, R)
        if want is None:
            assert g["case"] == 0, trial
            continue
        assert g["case"] in (1, 2), trial
        np.testing.assert_allclose([g["x1_m"], g["z1_m"], g["x2_m"], g["z2_m"]],
                                   [*want[0], *want[1]], atol=1e-12, err_msg=str(trial))


# --------------------------------------------------------------------------- convergence
def test_dt_convergence_on_rough_road():
    """docs/model.md section 6: halving dt (1 ms -> 0.5 ms) changes DLC and rms accelerations by
    less than 0.5 % on the thesis truck at 100 km/h on the rough road, with unbalance and
    run-out on."""
    exc = dict(me_f_kgm=0.4, me_r_kgm=0.8, runout_f_m=1e-3, runout_r_m=2e-3,
               unbalance_phase_r_deg=45.0, runout_phase_r_deg=30.0)

    def metrics(dt_s):
        w = simulate(TRUCK, "rough", speed_kmh=100, dt_s=dt_s, duration_s=10.0, **exc).window()
        return np.array([
            w["force_f_n"].std() / w["force_f_n"].mean(),
            w["force_r_n"].std() / w["force_r_n"].mean(),
            np.sqrt(np.mean(w["acc_bounce_ms2"] ** 2)),
            np.sqrt(np.mean(w["acc_pitch_rads2"] ** 2)),
        ])

    coarse, fine = metrics(1e-3), metrics(5e-4)
    np.testing.assert_allclose(coarse, fine, rtol=5e-3)


def test_rk4_fourth_order_on_free_vibration():
    """Classical RK4 is fourth order: on a free vibration (rear axle released from 5 mm on a
    flat road, point tire so the model is linear) the state error against a dt/8 solution
    falls by 2^4 = 16 per halving of dt (accepted 12-20)."""
    z = np.zeros(4001)
    aux = road_tables(z, R, 0.05)
    y0 = np.zeros(8)
    y0[3] = 0.005

    def final_state(dt, n):
        rec, rows, status = bare_integrate(z, 0.05, aux, 10.0, R, dt, n, n, kernel.TIRE_POINT,
                                           y0)
        assert status == kernel.STATUS_OK
        return rec[rows["state"], -1]

    ref = final_state(0.5e-3 / 8, 8 * 400)
    e1 = np.abs(final_state(2e-3, 100) - ref).max()
    e2 = np.abs(final_state(1e-3, 200) - ref).max()
    assert 12 < e1 / e2 < 20


# --------------------------------------------------------------------------- free vibration
def test_free_vibration_frequency_matches_tangent_stiffness_modes():
    """Released from a small rear-axle displacement on a flat road, the foot-print model rings
    at the rear unsprung damped frequency of the linearised model with the tire's tangent
    stiffness 2 K_r alpha_s (12.61 Hz from `modes`, independent eigen-analysis), within 1 %."""
    from truckride_sweep.model.modes import modal_analysis

    z = np.zeros(int(60 / 0.05) + 1)
    aux = road_tables(z, R, 0.05)
    y0 = np.zeros(8)
    y0[3] = 0.0005
    rec, rows, status = bare_integrate(z, 0.05, aux, 5.0, R, 2.5e-4, 8000, 1,
                                       kernel.TIRE_FOOTPRINT, y0)
    assert status == kernel.STATUS_OK
    zur = rec[rows["state"]][3]
    t = rec[0]
    # Upward zero crossings over the first 0.6 s (the unsprung mode decays by ~8 % per cycle).
    keep = t < 0.6
    s = zur[keep] - np.median(zur[(t > 0.6) & (t < 1.0)])
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    tc = t[up] - s[up] * (t[up + 1] - t[up]) / (s[up + 1] - s[up])
    f_sim = (len(tc) - 1) / (tc[-1] - tc[0])
    f_lin = modal_analysis(TRUCK, "footprint").damped_frequency_hz[3]
    assert f_sim == pytest.approx(f_lin, rel=0.01)


# --------------------------------------------------------------------------- self-excitations
@pytest.mark.parametrize("speed_kmh, wheel_hz", [(60, 5.305), (80, 7.074), (100, 8.842)])
def test_unbalance_and_runout_frequencies(speed_kmh, wheel_hz):
    """docs/model.md section 4: unbalance excites at V/(2 pi R_w) (5.3 / 7.1 / 8.8 Hz at 60 / 80 /
    100 km/h), run-out at twice that. Spectral peak of the tire force on a flat road, to
    0.5 % (FFT over 20 s, 0.05 Hz bins, parabolic interpolation)."""
    v_ms = speed_kmh / 3.6
    assert v_ms / (2 * math.pi * R) == pytest.approx(wheel_hz, abs=1e-3)
    road = flat_road(v_ms * 24 + 10)
    unb = simulate(TRUCK, road, speed_kmh=speed_kmh, duration_s=20, me_r_kgm=0.8)
    w = unb.window()
    assert spectrum_peak_hz(w["force_r_n"], unb.sample_rate_hz) == pytest.approx(wheel_hz,
                                                                                 rel=5e-3)
    ro = simulate(TRUCK, road, speed_kmh=speed_kmh, duration_s=20, runout_f_m=2e-3)
    w = ro.window()
    assert spectrum_peak_hz(w["force_f_n"], ro.sample_rate_hz) == pytest.approx(2 * wheel_hz,
                                                                                rel=5e-3)


def test_unbalance_force_amplitude_and_phase():
    """docs/model.md (2.29)-(2.31): U(t) = (m e) omega^2 sin(omega t - phi). It is recovered from
    the recorded channels through the unsprung equation of motion, U = m_u z_u'' + F_s - (F_t - P),
    and must match the closed form to 1e-6 relative at 60 and 100 km/h: the amplitude grows with the
    square of speed."""
    road = flat_road(300)
    me, phi = 0.6, 35.0
    amps = []
    for speed in (60.0, 100.0):
        res = simulate(TRUCK, road, speed_kmh=speed, duration_s=2, run_in_s=0, me_r_kgm=me,
                       unbalance_phase_r_deg=phi)
        y = res.states
        fsr = TRUCK.k_susp_r_npm * (y[:, 3] - y[:, 0] + TRUCK.l_r_m * y[:, 1]) + \
            TRUCK.c_susp_r_nspm * (y[:, 7] - y[:, 4] + TRUCK.l_r_m * y[:, 5])
        u = TRUCK.unsprung_mass_r_kg * res.acc_unsprung_r_ms2 + fsr - (
            res.force_r_n - P_R)
        omega = speed / 3.6 / R
        want = me * omega**2 * np.sin(omega * res.t_s - math.radians(phi))
        np.testing.assert_allclose(u, want, atol=1e-6 * me * omega**2)
        amps.append(np.abs(u).max())
    assert amps[1] / amps[0] == pytest.approx((100 / 60) ** 2, rel=1e-3)


def test_runout_radius_closed_form():
    """docs/model.md (2.32)-(2.39): dr = a b / sqrt(b^2 cos^2 psi + a^2 sin^2 psi) - b with
    psi = omega t + phi + pi/2; dr is 0 with the major axis horizontal and dr_max with it
    vertical. The kernel's double-angle form must agree to 1e-15 m."""
    dr_max, phi = 0.002, math.radians(25)
    a, b = R + dr_max, R
    for wt in np.linspace(0, 2 * math.pi, 37):
        psi = wt + phi + math.pi / 2
        want = a * b / math.sqrt(b * b * math.cos(psi) ** 2 + a * a * math.sin(psi) ** 2) - b
        got = runout(math.cos(wt), math.sin(wt), dr_max, R, math.cos(2 * phi),
                            math.sin(2 * phi))
        assert got == pytest.approx(want, abs=1e-15)
    assert runout(1.0, 0.0, dr_max, R, 1.0, 0.0) == pytest.approx(0.0, abs=1e-15)
    assert runout(0.0, 1.0, dr_max, R, 1.0, 0.0) == pytest.approx(dr_max, abs=1e-15)


def _linear_runout_peak(axle: str, dr_max: float, speed_kmh: float) -> float:
    """Peak tire-force increase predicted by the linearised 4-DOF model (tangent tire
    stiffness) for the 2-omega harmonic of an elliptical run-out, dr ~ dr_max (1 + cos 2 psi)/2:
    the input k_tan u acts on the unsprung mass; F - P = k_tan (u - z_u) - c_t z_u'."""
    mass, damp, stiff = system_matrices(TRUCK, "footprint")
    k_tan = MODEL.tire_sets[0 if axle == "f" else 1].tangent_stiffness_npm()
    c_t = TRUCK.c_tire_f_nspm if axle == "f" else TRUCK.c_tire_r_nspm
    idx = 2 if axle == "f" else 3
    w = 2 * speed_kmh / 3.6 / R
    b = np.zeros(4)
    b[idx] = k_tan
    h = np.linalg.solve(-(w**2) * mass + 1j * w * damp + stiff, b)
    return abs(k_tan * (1 - h[idx]) - 1j * w * c_t * h[idx]) * dr_max / 2


@pytest.mark.parametrize("axle, dr_max, thesis_n", [("r", 2e-3, 8000.0), ("f", 1e-3, 2000.0)])
def test_runout_peak_force_thesis_section_3_4_1(axle, dr_max, thesis_n):
    """Thesis Section 3.4.1: at 80 km/h on a flat road, 2 mm rear run-out raises the peak rear
    tire force by ~8 kN in the thesis's foot-print model (its estimate k_t dr + m_u dr omega^2
    is ~7 kN), 1 mm front by ~2 kN. Our model gives 12.2 kN rear and 2.37 kN front: run-out
    excites at 2 omega = 14.1 Hz, just above the rear unsprung tangent-stiffness resonance
    (12.6 Hz), so the dynamic amplification is larger than the thesis's quasi-static estimate.

    Checked two ways: (1) against the linearised 4-DOF frequency response with the foot-print
    tangent stiffness, within 10 % (the foot-print force is mildly non-linear and the ellipse
    has higher harmonics); (2) the thesis's number within a factor of 2 (order of magnitude)."""
    road = flat_road(400)
    kw = {"runout_f_m": dr_max} if axle == "f" else {"runout_r_m": dr_max}
    res = simulate(TRUCK, road, speed_kmh=80, duration_s=8, run_in_s=5, **kw)
    w = res.window()
    p = P_F if axle == "f" else P_R
    peak = w[f"force_{axle}_n"].max() - p
    assert peak == pytest.approx(_linear_runout_peak(axle, dr_max, 80.0), rel=0.10)
    assert thesis_n / 2 < peak < thesis_n * 2


# --------------------------------------------------------------------------- wheel hop
@pytest.mark.parametrize("tire_model", ["footprint", "point"])
def test_wheel_hop_on_large_bump(tire_model):
    """An 80 mm half-sine bump 0.5 m long at 80 km/h throws both axles off the road: the tire
    force is exactly zero (compressive-only contact, docs/model.md section 3) for several
    milliseconds, the states stay finite, and the truck settles back to the static loads."""
    z = np.zeros(int(400 / 0.05) + 1)
    x = np.arange(z.size) * 0.05
    bump = (x > 100) & (x < 100.5)
    z[bump] = 0.08 * np.sin(np.pi * (x[bump] - 100) / 0.5)
    res = simulate(TRUCK, RoadProfile("bump", 0.05, z), speed_kmh=80, duration_s=12, run_in_s=0,
                   tire_model=tire_model)
    assert np.all(np.isfinite(res.states))
    for f, p in ((res.force_f_n, P_F), (res.force_r_n, P_R)):
        zero = f == 0.0
        assert zero.sum() >= 5  # at least 5 ms airborne at 1 kHz records
        assert f.max() > 1.5 * p
        assert f[-1] == pytest.approx(p, rel=0.02)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"speed_kmh": -10}, "speed_kmh"),
        ({"speed_kmh": 0}, "speed_kmh"),
        ({"speed_kmh": 80, "duration_s": 500}, "too short"),
        ({"speed_kmh": 80, "runout_r_m": 0.06}, "tenth of the wheel radius"),
        ({"speed_kmh": 80, "me_f_kgm": -0.2}, "me_f_kgm"),
        ({"speed_kmh": 80, "dt_s": 0}, "dt_s"),
        ({"speed_kmh": 80, "tire_model": "ftire"}, "tire_model"),
        ({"speed_kmh": 80, "record_every": 0}, "record_every"),
        ({"speed_kmh": 80, "x0_m": 0.1}, "x0_m"),
    ],
)
def test_bad_input_raises_before_running(kwargs, words):
    with pytest.raises(InputError, match=words):
        simulate(TRUCK, flat_road(200), **kwargs)


def test_bad_vehicle_and_road():
    with pytest.raises(InputError, match="sprung_mass_kg"):
        get_preset(sprung_mass_kg=-7200)
    with pytest.raises(InputError, match="unknown vehicle parameter"):
        get_preset(mass=1.0)
    z = np.zeros(2001)
    z[500] = np.nan
    with pytest.raises(InputError, match="non-finite elevation at sample 500"):
        simulate(TRUCK, RoadProfile("nan", 0.05, z), speed_kmh=80)


def test_nan_road_array_rejected_by_simulate():
    """A road-like object that bypassed RoadProfile's validation is still checked."""

    class Bare:
        name = "bare"
        spacing_m = 0.05
        elevation_m = np.r_[np.zeros(1000), np.nan, np.zeros(1000)]
        length_m = 100.0

    with pytest.raises(InputError, match="non-finite elevation at sample 1000"):
        simulate(TRUCK, Bare(), speed_kmh=50)


def test_default_duration_uses_whole_road():
    """docs/model.md section 6: without duration_s the run ends when the front wheel's shadow
    reaches the profile's end: x0 + L + V T + R <= length, within one step."""
    road = load_road("smooth")
    res = simulate(TRUCK, road, speed_kmh=80, record_every=10)
    v = 80 / 3.6
    t_end = res.t_s[-1]
    x_front_edge = R + TRUCK.wheelbase_m + v * t_end + R
    assert x_front_edge <= road.length_m + 1e-9
    # The window's length in records is trimmed to a fast FFT length: at most 1 % shorter.
    n_window = res.t_s.size - res.window_start
    assert road.length_m - x_front_edge < 0.01 * n_window * 10 * v * 1e-3 + 10 * v * 1e-3
    assert res.params["duration_s"] == pytest.approx(t_end - 3.0, abs=1e-9)
    assert n_window == pytest.approx(res.params["duration_s"] * 100, abs=1e-6)


def test_fast_length_at_most():
    """Brute force: the largest n' <= n whose prime factors are all <= 13."""

    def smooth(m):
        for p in (2, 3, 5, 7, 11, 13):
            while m % p == 0:
                m //= p
        return m == 1

    for n in (1, 2, 17, 997, 30001, 33001, 45677):
        want = max(m for m in range(1, n + 1) if smooth(m))
        assert fast_length_at_most(n) == want


def test_prepare_road_taper():
    """docs/model.md section 5: z_used = (z - z(0)) (1 - cos(pi x / taper))/2 for x < taper."""
    x = np.arange(1001) * 0.05
    z = 0.01 + 0.002 * np.sin(x)
    out = prepare_road(z, 0.05, 20.0)
    w = np.where(x < 20.0, 0.5 * (1 - np.cos(np.pi * x / 20.0)), 1.0)
    np.testing.assert_allclose(out, (z - z[0]) * w, rtol=0, atol=1e-16)
    assert out[0] == 0.0


def test_window_and_to_pandas():
    res = simulate(TRUCK, flat_road(300), speed_kmh=60, duration_s=2.0, run_in_s=1.0)
    # The window is the last duration_s seconds, (run_in, end]: 2000 records at 1 kHz.
    assert res.t_s[res.window_start - 1] == pytest.approx(1.0)
    assert res.t_s.size - res.window_start == 2000
    df = res.to_pandas()
    assert len(df) == res.t_s.size
    assert df["window"].sum() == res.t_s.size - res.window_start
    assert {"force_f_n", "state_z_u2", "patch_length_r_m", "force_axle2_n"} <= set(df.columns)


def test_measures_honour_the_run_in():
    """docs/model.md section 6: the streamed measures take the steps after the run-in, the
    records from `window_start` on: they equal `job_measures` of the recorded channels with that
    window start (1e-12 relative), not with the record at t = run_in_s added; and a spike
    planted in that record changes no force measure of the recorded channels' window."""
    res = simulate(TRUCK, "smooth", speed_kmh=80, duration_s=5.0, run_in_s=2.0)
    k = res.window_start
    assert res.t_s[k - 1] == pytest.approx(2.0) and res.t_s[k] > 2.0

    def recorded(start, force_r):
        return job_measures(
            sample_rate_hz=res.sample_rate_hz, force_f_n=res.force_f_n, force_r_n=force_r,
            acc_bounce_ms2=res.acc_bounce_ms2, acc_pitch_rads2=res.acc_pitch_rads2,
            patch_length_f_m=res.patch_length_f_m, patch_length_r_m=res.patch_length_r_m,
            window_start=start)

    streamed, same, longer = res.measures(), recorded(k, res.force_r_n), recorded(k - 1,
                                                                              res.force_r_n)
    for key, value in same.items():
        if key != "comfort_band":
            assert streamed[key] == pytest.approx(value, rel=1e-12, abs=1e-300), key
    assert longer["dlc_r"] != pytest.approx(streamed["dlc_r"], rel=1e-9)
    spiked = res.force_r_n.copy()
    spiked[k - 1] = 1e7
    assert recorded(k, spiked)["force_max_r_n"] == same["force_max_r_n"]
    spiked[k] = 1e7
    assert recorded(k, spiked)["force_max_r_n"] == 1e7


def _rechunked(tab, min_chunks: int = 3):
    """`tab` with every entry of every row and B vector in a chunk of its own, in order, and
    padding chunks up to `min_chunks` (padding has value 0; a row's reads its chunk's entry, a
    B vector's scatters into sinks of its own past the state, as `assembly.kernel_tables`
    pads): the same vectors in more chunks than the kernel's records hold, so that the kernel
    reads them through the chunk tables."""
    n = tab.n_dof
    chunk_i: list[np.ndarray] = []
    chunk_v: list[np.ndarray] = []
    scatter_chunks: list[int] = []

    def move(c0: int, nc: int, scatter: bool) -> tuple[int, int]:
        first = len(chunk_i)
        idx = tab.chunk_i[c0:c0 + nc].ravel()
        val = tab.chunk_v[c0:c0 + nc].ravel()
        for j, v in zip(idx[val != 0.0], val[val != 0.0], strict=True):
            chunk_i.append(np.full(kernel.CHUNK, j))
            chunk_v.append(np.array([v] + [0.0] * (kernel.CHUNK - 1)))
        while len(chunk_i) - first < min_chunks:
            chunk_i.append(np.full(kernel.CHUNK, idx[0]))
            chunk_v.append(np.zeros(kernel.CHUNK))
        if scatter:
            scatter_chunks.extend(range(first, len(chunk_i)))
        return first, len(chunk_i) - first

    el_i = tab.el_i.copy()
    for row in el_i:
        row[kernel.EL_R0], row[kernel.EL_NR] = move(row[kernel.EL_R0], row[kernel.EL_NR], False)
        row[kernel.EL_B0], row[kernel.EL_NB] = move(row[kernel.EL_B0], row[kernel.EL_NB], True)
    ts_i = tab.ts_i.copy()
    for row in ts_i:
        row[kernel.TS_R0], row[kernel.TS_NR] = move(row[kernel.TS_R0], row[kernel.TS_NR], False)
        row[kernel.TS_B0], row[kernel.TS_NB] = move(row[kernel.TS_B0], row[kernel.TS_NB], True)
    ci, cv = np.array(chunk_i), np.array(chunk_v)
    for c in scatter_chunks:
        for m in range(kernel.CHUNK):
            if cv[c, m] == 0.0:
                ci[c, m] = tab.n_states - n + kernel.CHUNK * c + m
    return dataclasses.replace(tab, el_i=el_i, ts_i=ts_i, chunk_i=ci, chunk_v=cv)


@pytest.mark.parametrize("vehicle", ["thesis-truck", "tractor-semitrailer-5axle"])
@pytest.mark.parametrize("tire_model", [kernel.TIRE_FOOTPRINT, kernel.TIRE_POINT])
def test_long_rows_through_the_chunk_tables_give_the_same_results(vehicle, tire_model):
    """Rows and B vectors too long for the kernel's records (more than two chunks; no preset
    has one) take the chunked path; spread over more chunks, a vehicle's vectors are the same,
    and the run equals the one through the records bit for bit (exact: the sums and their
    order are the same, padding adds exact zeros)."""
    truck = get_preset(vehicle)
    tab = kernel_tables_of(truck)
    road = load_road("rough")
    z = prepare_road(road.elevation_m, road.spacing_m, 20.0)
    aux = road_tables(z, truck.wheel_radius_m, road.spacing_m)
    exc = resolve_excitations(
        {"me_axle1_kgm": 0.4, "me_axle2_kgm": 0.8, "runout_axle2_m": 2e-3},
        truck.n_axles, truck.two_axle)
    speed_ms = 80.0 / 3.6
    ax = pack_axle_excitations(np.array([a.tire.radius_m for a in truck.axles]), exc, speed_ms)
    out = []
    for t in (tab, _rechunked(tab)):
        rec, status, step, _i, _v = kernel.integrate(
            z, road.spacing_m, aux, t.n_dof, *t.arrays(), ax, speed_ms, 25.0, 1e-3, 2000, 1,
            tire_model, t.initial_state(), np.full(t.ts_i.shape[0], np.inf),
            np.full(t.el_i.shape[0], np.inf), t.groups, BARE.new_accumulator(), BARE.lay,
            BARE.coef, np.zeros(0), 0)
        assert (status, step) == (kernel.STATUS_OK, 2000)
        out.append(rec)
    assert np.array_equal(out[0], out[1])


@njit(cache=False)
def _polytropic_pair(x0, x, n, c):
    """`kernel.polytropic_power` at stage 0 (x0), then at a later stage (x)."""
    anc = np.zeros(3)
    first = kernel.polytropic_power(x0, n, data_pointer(c), data_pointer(anc), 0)
    later = kernel.polytropic_power(x, n, data_pointer(c), data_pointer(anc), 2)
    keep_alive((anc, c))
    return first, later


def _exact_power(x: float, n: float) -> float:
    """x**n in 50-digit decimal arithmetic (the standard library's, independent of libm)."""
    with decimal.localcontext() as ctx:
        ctx.prec = 50
        return float(decimal.Decimal(x) ** decimal.Decimal(n))


def test_polytropic_series_coefficients_are_the_binomial_ones():
    """The element records of the five-axle vehicle's air springs carry (n choose k),
    k = 1 .. 8 (scipy.special.binom, to 1e-14 relative: products of eight roundings; the
    k-th enters times e**k <= 1.6e-2**k, so this is far below the series' rounding)."""
    from scipy.special import binom

    truck = get_preset("tractor-semitrailer-5axle")
    tables = kernel_tables_of(truck)
    el_i, el_f, ts_i, ts_f, _, _, chunk_i, chunk_v = tables.arrays()
    _, er_f, _, _ = kernel._records(el_i, el_f, ts_i, ts_f, chunk_i, chunk_v, tables.n_dof, 10)
    air = [e for e in range(el_i.shape[0]) if el_i[e, kernel.EL_LAW] == kernel.LAW_AIR]
    assert len(air) == 3
    for e in air:
        n = el_f[e, 4]
        got = er_f[kernel.ER_WIDTH_F * e + kernel.ER_SERIES:][:kernel.POLY_TERMS]
        want = binom(n, np.arange(1, kernel.POLY_TERMS + 1))
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)


@pytest.mark.parametrize("n", [1.0, 1.13, 1.3, 1.4])
def test_polytropic_power_is_the_power_function_to_rounding(n):
    """The air springs' x**n of the RK4 stages after the first (a binomial series about the
    step's start, `kernel.polytropic_power`) against 50-digit decimal arithmetic: within 2
    ulp over the compression ratios of a run (0.6-1.7) and every relative change up to the
    series' limit; at stage 0 and beyond the limit it is the power function itself."""
    from scipy.special import binom

    c = binom(n, np.arange(1, kernel.POLY_TERMS + 1)).astype(np.float64)
    lim = kernel.POLY_SERIES_MAX
    changes = np.concatenate([-np.geomspace(1e-12, lim, 40)[::-1] * 0.999, [0.0],
                              np.geomspace(1e-12, lim, 40) * 0.999])
    worst = 0.0
    for x0 in (0.6, 0.93, 1.0, 1.0 + 2.0**-40, 1.21, 1.7):
        for e in changes:
            x = x0 * (1.0 + e)
            first, later = _polytropic_pair(x0, x, n, c)
            assert first == x0 ** n
            exact = _exact_power(x, n)
            worst = max(worst, abs(later - exact) / math.ulp(exact))
        # Beyond the series' reach: the power function.
        for e in (lim * 1.001, -lim * 1.001, 0.3):
            x = x0 * (1.0 + e)
            assert _polytropic_pair(x0, x, n, c)[1] == x ** n
    assert worst <= 2.0, worst

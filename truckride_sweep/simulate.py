"""Public simulation entry point: validate, convert units, prepare the road, call the kernel.

`simulate` is what users, the sweep engine and the tests call; it returns a `SimulationResult`
holding the recorded channels as numpy arrays, with the measures and PSDs of MODEL.md section 7
one method call away.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from truckride_sweep import kernel
from truckride_sweep.contact import road_tables
from truckride_sweep.errors import InputError, SimulationError
from truckride_sweep.metrics import metric_window
from truckride_sweep.vehicle import Vehicle, get_preset

TIRE_MODELS = {"footprint": kernel.TIRE_FOOTPRINT, "point": kernel.TIRE_POINT}

#: Excitation arguments of `simulate`, with their defaults (all zero: balanced, uniform wheels).
EXCITATION_DEFAULTS: dict[str, float] = {
    "me_f_kgm": 0.0,
    "me_r_kgm": 0.0,
    "unbalance_phase_f_deg": 0.0,
    "unbalance_phase_r_deg": 0.0,
    "runout_f_m": 0.0,
    "runout_r_m": 0.0,
    "runout_phase_f_deg": 0.0,
    "runout_phase_r_deg": 0.0,
}


@dataclass(frozen=True)
class RunSpan:
    """Resolved timing of one run (MODEL.md section 6).

    Attributes
    ----------
    duration_s : float
        Length of the metric window.
    total_s : float
        Simulated time, ``run_in_s + duration_s`` rounded to whole steps.
    n_steps : int
        Number of RK4 steps.
    x0_m : float
        Rear wheel-centre position at t = 0.
    """

    duration_s: float
    total_s: float
    n_steps: int
    x0_m: float


def _positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}.") from None
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        kind = "zero or positive" if allow_zero else "positive"
        raise InputError(f"{name} = {value!r} is not valid; it must be a finite {kind} number.")
    return v


def validate_run(
    vehicle: Vehicle,
    road: Any,
    *,
    speed_kmh: float,
    dt_s: float = 1e-3,
    duration_s: float | None = None,
    run_in_s: float = 3.0,
    x0_m: float | None = None,
) -> RunSpan:
    """Check that both wheels stay on the profile for the whole run and resolve its timing.

    The rear wheel starts at ``x0_m`` (default R_w, so its shadow begins at the profile's first
    point); the front wheel's shadow must not pass the profile's last point.

    Raises
    ------
    InputError
        If the speed or times are not positive, or the road is too short.
    """
    speed_ms = _positive("speed_kmh", speed_kmh) / 3.6
    dt = _positive("dt_s", dt_s)
    run_in = _positive("run_in_s", run_in_s, allow_zero=True)
    r = vehicle.wheel_radius_m
    x0 = r if x0_m is None else float(x0_m)
    if not (math.isfinite(x0) and x0 >= r):
        raise InputError(
            f"x0_m = {x0_m!r} puts the rear wheel's shadow before the road's start; use x0_m >= "
            f"the wheel radius ({r} m)."
        )
    length = float(road.length_m)
    # Distance the rear wheel centre may travel before the front shadow reaches the last point.
    travel = length - r - vehicle.wheelbase_m - x0
    available_s = travel / speed_ms
    name = getattr(road, "name", "road")
    if duration_s is None:
        duration = available_s - run_in
        if duration <= 0.0:
            raise InputError(
                f"road {name!r} ({length:.1f} m) is too short for the {run_in} s run-in at "
                f"{speed_kmh} km/h; use a longer road, a lower speed or a shorter run_in_s."
            )
        n_steps = int(math.floor(available_s / dt + 1e-9))
    else:
        duration = _positive("duration_s", duration_s)
        n_steps = int(round((run_in + duration) / dt))
        if n_steps * dt > available_s + 1e-9:
            need_m = n_steps * dt * speed_ms + r + vehicle.wheelbase_m + x0
            raise InputError(
                f"road {name!r} ({length:.1f} m) is too short for {run_in + duration:g} s at "
                f"{speed_kmh} km/h (needs {need_m:.1f} m); use a longer road, a lower speed or a "
                "shorter duration_s."
            )
    if n_steps < 1:
        raise InputError("the run is shorter than one time step; lengthen it or reduce dt_s.")
    total = n_steps * dt
    return RunSpan(duration_s=total - run_in, total_s=total, n_steps=n_steps, x0_m=x0)


def fast_length_at_most(n: int) -> int:
    """Largest 13-smooth number (no prime factor above 13) not above ``n >= 1``.

    numpy's FFT (pocketfft) is fast on such lengths and ~15 times slower on lengths with a large
    prime factor. Below 10^6 consecutive 13-smooth numbers are less than 1 % apart.
    """
    best = 1
    stack = [(1, 0)]
    primes = (2, 3, 5, 7, 11, 13)
    while stack:
        value, i = stack.pop()
        best = max(best, value)
        for j in range(i, len(primes)):
            nxt = value * primes[j]
            if nxt <= n:
                stack.append((nxt, j))
    return best


def prepare_road(elevation_m: np.ndarray, spacing_m: float, taper_m: float) -> np.ndarray:
    """Shift a profile to start at 0 and blend in its first `taper_m` metres (MODEL.md section 5).

    ``z_used(x) = (z(x) - z(0)) w(x)`` with the raised cosine ``w(x) = (1 - cos(pi x /
    taper_m)) / 2`` for ``x < taper_m`` and ``w = 1`` beyond.
    """
    z = np.asarray(elevation_m, dtype=np.float64)
    out = z - z[0]
    if taper_m > 0.0:
        x = np.arange(z.size) * spacing_m
        m = x < taper_m
        out[m] *= 0.5 * (1.0 - np.cos(np.pi * x[m] / taper_m))
    return out


_PREPARED_LOCK = threading.Lock()
_PREPARED: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_PREPARED_MAX = 16


def _prepared_road(
    z: np.ndarray, spacing_m: float, taper_m: float, radius_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """`prepare_road` and `contact.road_tables` of a profile, cached for read-only arrays.

    A sweep runs many jobs on the same few roads; a read-only elevation array (as held by
    `RoadProfile`) cannot change, so its prepared form is kept (the cache holds the array
    itself, so its id cannot be reused while cached).
    """
    if z.flags.writeable:
        road_z = prepare_road(z, spacing_m, taper_m)
        return road_z, road_tables(road_z, radius_m, spacing_m)
    key = (id(z), z.size, spacing_m, taper_m, radius_m)
    with _PREPARED_LOCK:
        hit = _PREPARED.get(key)
    if hit is not None and hit[0] is z:
        return hit[1], hit[2]
    road_z = prepare_road(z, spacing_m, taper_m)
    aux = road_tables(road_z, radius_m, spacing_m)
    road_z.setflags(write=False)
    aux.setflags(write=False)
    with _PREPARED_LOCK:
        if len(_PREPARED) >= _PREPARED_MAX:
            _PREPARED.pop(next(iter(_PREPARED)))
        _PREPARED[key] = (z, road_z, aux)
    return road_z, aux


def pack_vehicle(vehicle: Vehicle) -> np.ndarray:
    """Pack a vehicle into the kernel's parameter vector (layout in `truckride_sweep.kernel`)."""
    v = vehicle
    return np.array(
        [
            v.sprung_mass_kg, v.pitch_inertia_kgm2, v.unsprung_mass_f_kg, v.unsprung_mass_r_kg,
            v.k_susp_f_npm, v.k_susp_r_npm, v.c_susp_f_nspm, v.c_susp_r_nspm,
            v.k_tire_f_npm, v.k_tire_r_npm, v.c_tire_f_nspm, v.c_tire_r_nspm,
            v.l_f_m, v.l_r_m, v.wheel_radius_m, v.static_deflection_f_m,
            v.static_deflection_r_m, v.k_radial_f_npmrad, v.k_radial_r_npmrad,
            v.static_load_f_n, v.static_load_r_n,
            1.0 / v.sprung_mass_kg, 1.0 / v.pitch_inertia_kgm2, 1.0 / v.unsprung_mass_f_kg,
            1.0 / v.unsprung_mass_r_kg, 0.5 / v.wheel_radius_m,
        ],
        dtype=np.float64,
    )


def pack_excitations(vehicle: Vehicle, exc: dict[str, float]) -> np.ndarray:
    """Validate the self-excitations and pack them for the kernel (MODEL.md section 4)."""
    unknown = sorted(set(exc) - set(EXCITATION_DEFAULTS))
    if unknown:
        raise InputError(
            f"unknown excitation {unknown[0]!r}; valid: {', '.join(EXCITATION_DEFAULTS)}."
        )
    e = {**EXCITATION_DEFAULTS, **exc}
    for k in ("me_f_kgm", "me_r_kgm", "runout_f_m", "runout_r_m"):
        e[k] = _positive(k, e[k], allow_zero=True)
    for k in ("unbalance_phase_f_deg", "unbalance_phase_r_deg", "runout_phase_f_deg",
              "runout_phase_r_deg"):
        try:
            e[k] = float(e[k])
        except (TypeError, ValueError):
            raise InputError(f"{k} must be a number of degrees, got {e[k]!r}.") from None
        if not math.isfinite(e[k]):
            raise InputError(f"{k} must be a finite number of degrees, got {e[k]!r}.")
    r = vehicle.wheel_radius_m
    for k in ("runout_f_m", "runout_r_m"):
        if e[k] > 0.1 * r:
            raise InputError(
                f"{k} = {e[k]} m is more than a tenth of the wheel radius ({r} m), outside the "
                "small run-out the model is meant for; give the run-out in metres (2 mm = 0.002)."
            )
    d = math.radians
    return np.array(
        [
            e["me_f_kgm"], e["me_r_kgm"],
            d(e["unbalance_phase_f_deg"]), d(e["unbalance_phase_r_deg"]),
            e["runout_f_m"], e["runout_r_m"],
            d(e["runout_phase_f_deg"]), d(e["runout_phase_r_deg"]),
        ],
        dtype=np.float64,
    )


@dataclass
class SimulationResult:
    """Recorded channels of one run (over the whole run, run-in included).

    Attributes
    ----------
    t_s : ndarray
        Time of each record, s.
    force_f_n, force_r_n : ndarray
        Vertical tire forces (total, static included), N.
    acc_bounce_ms2, acc_pitch_rads2 : ndarray
        Sprung-mass bounce (at the CG) and pitch accelerations.
    acc_unsprung_f_ms2, acc_unsprung_r_ms2 : ndarray
        Unsprung-mass accelerations.
    sin_alpha_f, sin_alpha_r : ndarray
        Sines of the contact half-angles (0 for the point-contact tire and in wheel hop); see
        the `alpha_f_rad`, `patch_length_f_m` properties.
    states : ndarray
        (n, 8) states [z, theta, z_uf, z_ur, z', theta', z_uf', z_ur'].
    sample_rate_hz : float
        Recording rate, 1 / (dt_s * record_every).
    window_start : int
        Index of the first record of the metric window, the first after t = run_in_s
        (`truckride_sweep.metrics.metric_window`).
    params : dict
        Every input of the run (vehicle parameters, excitations, simulation settings, road).
    """

    t_s: np.ndarray
    force_f_n: np.ndarray
    force_r_n: np.ndarray
    acc_bounce_ms2: np.ndarray
    acc_pitch_rads2: np.ndarray
    acc_unsprung_f_ms2: np.ndarray
    acc_unsprung_r_ms2: np.ndarray
    sin_alpha_f: np.ndarray
    sin_alpha_r: np.ndarray
    states: np.ndarray
    sample_rate_hz: float
    window_start: int
    vehicle: Vehicle
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def static_load_f_n(self) -> float:
        return self.vehicle.static_load_f_n

    @property
    def static_load_r_n(self) -> float:
        return self.vehicle.static_load_r_n

    @property
    def alpha_f_rad(self) -> np.ndarray:
        """Front contact half-angle, rad."""
        return np.arcsin(self.sin_alpha_f)

    @property
    def alpha_r_rad(self) -> np.ndarray:
        """Rear contact half-angle, rad."""
        return np.arcsin(self.sin_alpha_r)

    @property
    def patch_length_f_m(self) -> np.ndarray:
        """Front contact-patch length 2 R_w sin(alpha_f), m."""
        return 2.0 * self.vehicle.wheel_radius_m * self.sin_alpha_f

    @property
    def patch_length_r_m(self) -> np.ndarray:
        """Rear contact-patch length 2 R_w sin(alpha_r), m."""
        return 2.0 * self.vehicle.wheel_radius_m * self.sin_alpha_r

    def driver_acc_ms2(self, driver_offset_m: float) -> np.ndarray:
        """Vertical acceleration at a point `driver_offset_m` ahead of the CG, z'' + x theta''
        (`truckride_sweep.metrics.point_acceleration`)."""
        from truckride_sweep.metrics import point_acceleration

        return point_acceleration(self.acc_bounce_ms2, self.acc_pitch_rads2, driver_offset_m)

    #: Recorded channels (fields), then derived ones (properties).
    _RECORDED = (
        "t_s", "force_f_n", "force_r_n", "acc_bounce_ms2", "acc_pitch_rads2",
        "acc_unsprung_f_ms2", "acc_unsprung_r_ms2", "sin_alpha_f", "sin_alpha_r",
    )
    _DERIVED = ("alpha_f_rad", "alpha_r_rad", "patch_length_f_m", "patch_length_r_m")
    _STATES = (
        "z_m", "theta_rad", "z_uf_m", "z_ur_m", "vz_ms", "vtheta_rads", "vz_uf_ms", "vz_ur_ms",
    )

    def window(self) -> dict[str, np.ndarray]:
        """The recorded channels restricted to the metric window (MODEL.md section 6).

        Keys: the `_RECORDED` channels (views) plus ``patch_length_f_m`` and
        ``patch_length_r_m``.
        """
        s = slice(self.window_start, None)
        out = {name: getattr(self, name)[s] for name in self._RECORDED}
        two_r = 2.0 * self.vehicle.wheel_radius_m
        out["patch_length_f_m"] = two_r * out["sin_alpha_f"]
        out["patch_length_r_m"] = two_r * out["sin_alpha_r"]
        return out

    def to_pandas(self):
        """All channels and states as a DataFrame indexed by time (a ``window`` column marks the
        metric window)."""
        import pandas as pd

        data = {name: getattr(self, name) for name in self._RECORDED + self._DERIVED}
        for j, name in enumerate(self._STATES):
            data[name] = self.states[:, j]
        df = pd.DataFrame(data)
        df["window"] = np.arange(len(df)) >= self.window_start
        return df.set_index("t_s")

    def measures(self, driver_offset_m: float | None = None) -> dict[str, Any]:
        """Measures of MODEL.md section 7 over the metric window (see `metrics.job_measures`)."""
        from truckride_sweep.metrics import job_measures

        w = self.window()
        driver = None
        if driver_offset_m is None:
            driver_offset_m = self.params.get("driver_offset_m")
        if driver_offset_m is not None:
            driver = self.driver_acc_ms2(driver_offset_m)[self.window_start:]
        return job_measures(
            sample_rate_hz=self.sample_rate_hz,
            force_f_n=w["force_f_n"],
            force_r_n=w["force_r_n"],
            acc_bounce_ms2=w["acc_bounce_ms2"],
            acc_pitch_rads2=w["acc_pitch_rads2"],
            patch_length_f_m=w["patch_length_f_m"],
            patch_length_r_m=w["patch_length_r_m"],
            acc_driver_ms2=driver,
        )

    def psd(self, resolution_hz: float = 0.25):
        """Welch PSDs of forces and accelerations over the metric window (tidy DataFrame)."""
        from truckride_sweep.metrics import job_psds

        w = self.window()
        return job_psds(
            sample_rate_hz=self.sample_rate_hz,
            force_f_n=w["force_f_n"],
            force_r_n=w["force_r_n"],
            acc_bounce_ms2=w["acc_bounce_ms2"],
            acc_pitch_rads2=w["acc_pitch_rads2"],
            resolution_hz=resolution_hz,
        )


def _resolve_road(road: Any):
    if isinstance(road, str) or hasattr(road, "__fspath__"):
        from truckride_sweep.road import load_road

        return load_road(road)
    for attr in ("elevation_m", "spacing_m", "length_m"):
        if not hasattr(road, attr):
            raise InputError("road must be a RoadProfile, a shipped road name or a file path.")
    return road


def simulate(
    vehicle: Vehicle | None = None,
    road: Any = "smooth",
    *,
    speed_kmh: float,
    dt_s: float = 1e-3,
    duration_s: float | None = None,
    run_in_s: float = 3.0,
    taper_m: float = 20.0,
    tire_model: str = "footprint",
    me_f_kgm: float = 0.0,
    me_r_kgm: float = 0.0,
    unbalance_phase_f_deg: float = 0.0,
    unbalance_phase_r_deg: float = 0.0,
    runout_f_m: float = 0.0,
    runout_r_m: float = 0.0,
    runout_phase_f_deg: float = 0.0,
    runout_phase_r_deg: float = 0.0,
    record_every: int = 1,
    x0_m: float | None = None,
    driver_offset_m: float | None = None,
) -> SimulationResult:
    """Simulate the truck over a road at constant speed (MODEL.md sections 1-6).

    Parameters
    ----------
    vehicle : Vehicle, optional
        Default: the thesis truck (`get_preset("thesis-truck")`).
    road : RoadProfile or str or path
        A profile, a shipped road name (``"smooth"``, ``"medium"``, ``"rough"``) or a file.
    speed_kmh : float
        Constant forward speed.
    dt_s : float
        RK4 time step.
    duration_s : float, optional
        Length of the metric window; default: until the front wheel's shadow reaches the end of
        the profile.
    run_in_s : float
        Time simulated before the metric window starts.
    taper_m : float
        Length of the raised-cosine blend at the start of the road.
    tire_model : {"footprint", "point"}
        Adaptive foot-print tire or point-contact tire.
    me_f_kgm, me_r_kgm : float
        Wheel unbalance (m e) per axle, kg m.
    unbalance_phase_f_deg, unbalance_phase_r_deg : float
        Unbalance phases phi_i, degrees.
    runout_f_m, runout_r_m : float
        Peak radial run-out dr_max per axle, m.
    runout_phase_f_deg, runout_phase_r_deg : float
        Angle of each wheel's major axis above the horizontal at t = 0, degrees.
    record_every : int
        Record every this many steps.
    x0_m : float, optional
        Rear wheel-centre start position (default R_w).
    driver_offset_m : float, optional
        Default distance ahead of the CG for driver-position ride measures.

    Returns
    -------
    SimulationResult

    Raises
    ------
    InputError
        Bad input (before anything runs).
    SimulationError
        The integration produced a non-finite state.
    """
    if vehicle is None:
        vehicle = get_preset("thesis-truck")
    if not isinstance(vehicle, Vehicle):
        raise InputError("vehicle must be a truckride_sweep.vehicle.Vehicle (see get_preset).")
    if tire_model not in TIRE_MODELS:
        raise InputError(f"tire_model must be 'footprint' or 'point', not {tire_model!r}.")
    if isinstance(record_every, bool) or not isinstance(record_every, (int, np.integer)) or (
        record_every < 1
    ):
        raise InputError(f"record_every must be a whole number >= 1, got {record_every!r}.")
    road = _resolve_road(road)
    taper = _positive("taper_m", taper_m, allow_zero=True)
    spacing = float(road.spacing_m)
    z = np.asarray(road.elevation_m, dtype=np.float64)
    if z.ndim != 1 or z.size < 3:
        raise InputError("the road profile needs at least 3 points.")
    if not np.all(np.isfinite(z)):
        bad = int(np.flatnonzero(~np.isfinite(z))[0])
        raise InputError(
            f"road {getattr(road, 'name', '')!r} has a non-finite elevation at sample {bad}; "
            "fill or remove the gap before simulating."
        )
    span = validate_run(
        vehicle, road, speed_kmh=speed_kmh, dt_s=dt_s, duration_s=duration_s,
        run_in_s=run_in_s, x0_m=x0_m,
    )
    exc_in = {
        "me_f_kgm": me_f_kgm, "me_r_kgm": me_r_kgm,
        "unbalance_phase_f_deg": unbalance_phase_f_deg,
        "unbalance_phase_r_deg": unbalance_phase_r_deg,
        "runout_f_m": runout_f_m, "runout_r_m": runout_r_m,
        "runout_phase_f_deg": runout_phase_f_deg, "runout_phase_r_deg": runout_phase_r_deg,
    }
    exc = pack_excitations(vehicle, exc_in)
    # The last record must fall on the last step, so the run ends on a whole number of records.
    re_ = int(record_every)
    n_rec = span.n_steps // re_
    if duration_s is None:
        # "As long as the road allows": end the window on a length with small prime factors,
        # which makes the FFTs of the weighted measures ~15 times cheaper (at most 1 % of the
        # window, typically 0.3 %, is given up).
        k0 = int(math.ceil(float(run_in_s) / (float(dt_s) * re_) - 1e-6))
        if n_rec > k0:
            n_rec = k0 + fast_length_at_most(n_rec - k0)
    n_steps = n_rec * re_
    if n_steps < 1:
        raise InputError("the run is shorter than one record; lower record_every or dt_s.")
    span = RunSpan(
        duration_s=n_steps * float(dt_s) - float(run_in_s), total_s=n_steps * float(dt_s),
        n_steps=n_steps, x0_m=span.x0_m,
    )
    if taper > road.length_m:
        raise InputError(
            f"taper_m = {taper} is longer than the road ({road.length_m:.1f} m); shorten it."
        )

    road_z, aux = _prepared_road(z, spacing, taper, vehicle.wheel_radius_m)
    veh = pack_vehicle(vehicle)
    speed_ms = float(speed_kmh) / 3.6
    rec, status, step = kernel.integrate(
        road_z, spacing, aux, veh, exc, speed_ms, span.x0_m, float(dt_s), span.n_steps,
        int(record_every), TIRE_MODELS[tire_model], np.zeros(8),
    )
    if status != kernel.STATUS_OK:
        raise SimulationError(
            f"the integration became non-finite at t = {step * float(dt_s):.4f} s; reduce dt_s "
            "or check the vehicle parameters."
        )
    dt_rec = float(dt_s) * int(record_every)
    t = rec[kernel.CH_T]
    window_start = metric_window(t, float(run_in_s)).start
    params: dict[str, Any] = {
        **vehicle.to_dict(),
        **{k: float(v) for k, v in exc_in.items()},
        "speed_kmh": float(speed_kmh),
        "dt_s": float(dt_s),
        "run_in_s": float(run_in_s),
        "duration_s": span.duration_s,
        "taper_m": taper,
        "tire_model": tire_model,
        "record_every": int(record_every),
        "x0_m": span.x0_m,
        "road": getattr(road, "name", ""),
        "road_spacing_m": spacing,
        "driver_offset_m": driver_offset_m,
    }
    # Rows of the channel-major record array are contiguous: no copies.
    return SimulationResult(
        t_s=t,
        force_f_n=rec[kernel.CH_FF],
        force_r_n=rec[kernel.CH_FR],
        acc_bounce_ms2=rec[kernel.CH_ZDD],
        acc_pitch_rads2=rec[kernel.CH_THDD],
        acc_unsprung_f_ms2=rec[kernel.CH_ZUFDD],
        acc_unsprung_r_ms2=rec[kernel.CH_ZURDD],
        sin_alpha_f=rec[kernel.CH_SIN_ALPHA_F],
        sin_alpha_r=rec[kernel.CH_SIN_ALPHA_R],
        states=rec[kernel.CH_Z:kernel.CH_Z + 8].T,
        sample_rate_hz=1.0 / dt_rec,
        window_start=window_start,
        vehicle=vehicle,
        params=params,
    )

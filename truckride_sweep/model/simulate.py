"""The public simulation entry point (docs/model.md sections 1-7 and 10): check the inputs,
resolve the timing (`validate_run`), prepare the road, run the kernel for any vehicle (it
streams the measures) and return a `SimulationResult` with the measures, the recorded channels
and their PSDs.
"""

from __future__ import annotations

import inspect
import math
import threading
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from truckride_sweep.core.checks import check_bool, check_choice, check_int, check_number
from truckride_sweep.core.errors import InputError, SimulationError, interruption
from truckride_sweep.measures.filters import check_time_step
from truckride_sweep.measures.metrics import (
    MIN_SAMPLES,
    TRUCK_WEIGHTINGS,
    first_window_sample,
    job_measures,
    metric_window,
    point_acceleration,
    vehicle_measures_of_stream,
)
from truckride_sweep.measures.spectra import job_psds
from truckride_sweep.measures.stream import StreamLayout, stream_layout
from truckride_sweep.model import kernel
from truckride_sweep.model.assembly import Assembly, kernel_tables_of, model_of
from truckride_sweep.model.bounds import physical_limits, stop_reason
from truckride_sweep.model.contact import road_tables
from truckride_sweep.model.excitations import (
    EXCITATIONS,
    canonical_name,
    pack_axle_excitations,
    pack_wheel_excitations,
    resolve_excitations,
    resolve_wheel_excitations,
)
from truckride_sweep.model.specialise import KERNEL_VARIANTS, integrate_of
from truckride_sweep.model.vehicle import Vehicle, get_preset
from truckride_sweep.roads.profile import RoadProfile
from truckride_sweep.roads.shipped import load_road


@dataclass(frozen=True)
class RunSpan:
    """Resolved timing of one run (docs/model.md section 6), as the kernel takes it.

    Attributes
    ----------
    speed_ms : float
        Forward speed, m/s.
    dt_s : float
        RK4 step, s.
    run_in_s : float
        Time simulated before the metric window.
    duration_s : float
        Length of the metric window.
    total_s : float
        Simulated time, ``n_steps * dt_s``.
    n_steps : int
        Number of RK4 steps, a whole number of records.
    record_every : int
        Steps per record.
    x0_m : float
        Rear wheel-centre position at t = 0.
    """

    speed_ms: float
    dt_s: float
    run_in_s: float
    duration_s: float
    total_s: float
    n_steps: int
    record_every: int
    x0_m: float


def validate_run(
    vehicle: Vehicle,
    road: Any,
    *,
    speed_kmh: float,
    dt_s: float = 1e-3,
    duration_s: float | None = None,
    run_in_s: float = 3.0,
    x0_m: float | None = None,
    record_every: int = 1,
) -> RunSpan:
    """Check that both wheels stay on the profile for the whole run and resolve its timing.

    The rear wheel starts at ``x0_m`` (default R_w, so its shadow begins at the profile's first
    point); the front wheel's shadow must not pass the profile's last point. The run ends on a
    whole number of records; without `duration_s` it runs as long as the road allows, its
    window trimmed to a length with small prime factors (at most 1 %, typically 0.3 %, is
    given up), on which the FFTs of the weighted measures are ~15 times cheaper.

    Raises
    ------
    InputError
        If the speed or times are not positive, or the road is too short.
    """
    speed_ms = check_number(speed_kmh, "speed_kmh", "positive") / 3.6
    dt = check_number(dt_s, "dt_s", "positive")
    run_in = check_number(run_in_s, "run_in_s", "nonneg")
    every = check_int(record_every, "record_every", 1)
    r = vehicle.wheel_radius_m
    x0 = r if x0_m is None else check_number(x0_m, "x0_m")
    if x0 < r:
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
        duration = check_number(duration_s, "duration_s", "positive")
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
    n_rec = n_steps // every
    if duration_s is None:
        k0 = int(math.ceil(run_in / (dt * every) - 1e-6))  # last record of the run-in
        if n_rec > k0:
            n_rec = k0 + fast_length_at_most(n_rec - k0)
    n_steps = n_rec * every
    if n_steps < 1:
        raise InputError("the run is shorter than one record; lower record_every or dt_s.")
    total = n_steps * dt
    in_window = n_steps + 1 - first_window_sample(run_in, dt)
    if in_window < MIN_SAMPLES:
        raise InputError(
            f"run_in_s = {run_in:g} leaves {max(in_window, 0)} steps of a {total:g} s run in the "
            f"metric window; shorten the run-in or simulate longer (at least {MIN_SAMPLES} steps)."
        )
    return RunSpan(speed_ms=speed_ms, dt_s=dt, run_in_s=run_in, duration_s=total - run_in,
                   total_s=total, n_steps=n_steps, record_every=every, x0_m=x0)


@lru_cache(maxsize=256)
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
    """Shift a profile to start at 0 and blend in its first `taper_m` metres (docs/model.md
    section 5).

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


def prepared_tracks(road: RoadProfile, offsets_m: tuple[float, ...], taper_m: float,
                    radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The stacked prepared wheel paths of a 3-D run (docs/model.md section 11.2): row j the
    road line at lateral offset ``offsets_m[j]`` (`RoadProfile.elevation_at`), each prepared
    and tabled like a pitch-plane road, shapes (n_tracks, n) and (n_tracks, n, 2). A
    single-track road gives identical rows, with a warning (`RoadProfile.tracks_notice`)."""
    notice = road.tracks_notice()
    if notice is not None:
        warnings.warn(notice, UserWarning, stacklevel=4)  # the caller of simulate
    lines = [_prepared_road(road.elevation_at(y), road.spacing_m, taper_m, radius_m)
             for y in offsets_m]
    return (np.ascontiguousarray(np.stack([z for z, _ in lines])),
            np.ascontiguousarray(np.stack([a for _, a in lines])))


@dataclass
class SimulationResult:
    """One run: its streamed measures and, unless run with ``record=False``, its recorded
    channels (over the whole run, run-in included).

    Attributes
    ----------
    t_s : ndarray
        Time of each record, s.
    forces_n : ndarray
        (n_axles, n) vertical tire force of every axle (its tire sets together, static
        included), N.
    sin_alpha : ndarray
        (n_axles, n) sines of the contact half-angles (0 for the point tire and in wheel hop;
        in 3-D the mean of the axle's two sides).
    acc_q : ndarray
        (n_dof, n) accelerations of the generalised coordinates (`dof_names`).
    weighted : dict
        Weighted signals as the kernel's filters (run at 1/dt_s from t = 0) give them:
        "bounce" (Wk), "pitch" (We), "driver" (Wk, with a driver offset), "seat" and "floor"
        (Wk, with a seat).
    states : ndarray
        (n, n_states) states [q, q', gas-mass ratios].
    sample_rate_hz : float
        Recording rate, 1 / (dt_s * record_every).
    window_start : int
        Index of the first record of the metric window, the first after t = run_in_s
        (`measures.metrics.metric_window`).
    vehicle : Vehicle
    model : Assembly
        The assembled vehicle (coordinates, statics, matrices).
    params : dict
        Every input of the run (vehicle parameters, excitations, simulation settings, road).
    streamed : dict
        The measures the kernel streamed at every step; `measures` returns them.
    recorded : bool
        False for a run with ``record=False``: the channel arrays are then empty.
    wheel_forces_n, wheel_sin_alpha : ndarray
        (n_sets, n) force and contact half-angle sine of every tire set (`wheel_names`); the
        same as `forces_n`, `sin_alpha` in the pitch plane.
    kernel_s : float
        Wall seconds of its kernel call (a timing, for the run's metadata: never a measure).

    The two-axle names of the thesis truck (``force_f_n``, ``acc_bounce_ms2``,
    ``acc_unsprung_r_ms2``, ``sin_alpha_f`` ...) are properties; ``_f`` is axle 1 and ``_r``
    the last axle.
    """

    t_s: np.ndarray
    forces_n: np.ndarray
    sin_alpha: np.ndarray
    acc_q: np.ndarray
    weighted: dict[str, np.ndarray]
    states: np.ndarray
    sample_rate_hz: float
    window_start: int
    vehicle: Vehicle
    model: Assembly
    params: dict[str, Any] = field(default_factory=dict)
    streamed: dict[str, Any] = field(default_factory=dict)
    recorded: bool = True
    wheel_forces_n: np.ndarray | None = None
    wheel_sin_alpha: np.ndarray | None = None
    # a timing: two runs of the same inputs are equal whatever their kernels took
    kernel_s: float = field(default=0.0, compare=False)

    @property
    def wheel_names(self) -> tuple[str, ...]:
        """Names of the tire sets (``axle{k}`` in the pitch plane, ``axle{k}_left`` /
        ``_right`` in 3-D): the rows of `wheel_forces_n`."""
        return tuple(t.name for t in self.model.tire_sets)

    def wheel_force_n(self, name: str) -> np.ndarray:
        """Recorded force of one tire set by name (e.g. ``axle2_left``), N."""
        return self.wheel_forces_n[self.wheel_names.index(name)]

    # ------------------------------------------------------------------ named channels
    @property
    def dof_names(self) -> tuple[str, ...]:
        return self.model.dof_names

    def acc_of(self, dof: str) -> np.ndarray:
        """Recorded acceleration of one generalised coordinate (m/s^2 or rad/s^2)."""
        return self.acc_q[self.model.dof(dof)]

    @property
    def force_f_n(self) -> np.ndarray:
        return self.forces_n[0]

    @property
    def force_r_n(self) -> np.ndarray:
        return self.forces_n[-1]

    @property
    def sin_alpha_f(self) -> np.ndarray:
        return self.sin_alpha[0]

    @property
    def sin_alpha_r(self) -> np.ndarray:
        return self.sin_alpha[-1]

    @property
    def acc_bounce_ms2(self) -> np.ndarray:
        """Bounce acceleration of the (front) body at its CG."""
        return self.acc_of("z")

    @property
    def acc_pitch_rads2(self) -> np.ndarray:
        return self.acc_of("theta")

    @property
    def acc_bounce_wk_ms2(self) -> np.ndarray:
        return self.weighted["bounce"]

    @property
    def acc_pitch_we_rads2(self) -> np.ndarray:
        return self.weighted["pitch"]

    @property
    def acc_driver_wk_ms2(self) -> np.ndarray | None:
        return self.weighted.get("driver")

    @property
    def acc_unsprung_f_ms2(self) -> np.ndarray:
        return self.acc_q[self.model.axle_dof(1)]

    @property
    def acc_unsprung_r_ms2(self) -> np.ndarray:
        return self.acc_q[self.model.axle_dof(self.vehicle.n_axles)]

    @property
    def static_loads_n(self) -> np.ndarray:
        """Static load of every axle, N."""
        return self.model.axle_loads_n()

    @property
    def static_load_f_n(self) -> float:
        return float(self.static_loads_n[0])

    @property
    def static_load_r_n(self) -> float:
        return float(self.static_loads_n[-1])

    def patch_length_m(self, k: int) -> np.ndarray:
        """Contact-patch length 2 R sin(alpha) of axle k (1-based), m."""
        return 2.0 * self.vehicle.axle(k).tire.radius_m * self.sin_alpha[k - 1]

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
        return self.patch_length_m(1)

    @property
    def patch_length_r_m(self) -> np.ndarray:
        """Rear contact-patch length 2 R_w sin(alpha_r), m."""
        return self.patch_length_m(self.vehicle.n_axles)

    def driver_acc_ms2(self, driver_offset_m: float) -> np.ndarray:
        """Vertical acceleration at a point `driver_offset_m` ahead of the CG, z'' + x theta''
        (`measures.metrics.point_acceleration`)."""
        self._need_channels("the driver-position acceleration")
        return point_acceleration(self.acc_bounce_ms2, self.acc_pitch_rads2, driver_offset_m)

    #: Recorded channels of the two-axle names, then derived ones.
    _RECORDED = (
        "t_s", "force_f_n", "force_r_n", "acc_bounce_ms2", "acc_pitch_rads2",
        "acc_bounce_wk_ms2", "acc_pitch_we_rads2", "acc_unsprung_f_ms2", "acc_unsprung_r_ms2",
        "sin_alpha_f", "sin_alpha_r",
    )
    _DERIVED = ("alpha_f_rad", "alpha_r_rad", "patch_length_f_m", "patch_length_r_m")

    def _need_channels(self, what: str) -> None:
        if not self.recorded:
            raise InputError(f"{what} needs the recorded channels, and this run recorded none; "
                             "simulate again with record=True.")

    def channels(self) -> dict[str, np.ndarray]:
        """Every recorded channel by name: time, per axle force, patch length and unsprung
        acceleration (``force_axle{k}_n``, ``patch_length_axle{k}_m``; in 3-D also per tire
        set, ``force_axle{k}_left_n`` ...), every coordinate's
        acceleration (``acc_<dof>``), the weighted signals (``<signal>_weighted``) and, on a
        two-axle vehicle, the thesis names (`_RECORDED`, `_DERIVED`)."""
        self._need_channels("the channels")
        out: dict[str, np.ndarray] = {"t_s": self.t_s}
        if self.vehicle.two_axle:
            for name in self._RECORDED[1:] + self._DERIVED:
                out[name] = getattr(self, name)
        for k in range(1, self.vehicle.n_axles + 1):
            out[f"force_axle{k}_n"] = self.forces_n[k - 1]
            out[f"patch_length_axle{k}_m"] = self.patch_length_m(k)
        if self.model.is3d:
            for j, t in enumerate(self.model.tire_sets):
                out[f"force_{t.name}_n"] = self.wheel_forces_n[j]
                out[f"patch_length_{t.name}_m"] = 2.0 * t.radius_m * self.wheel_sin_alpha[j]
        for j, name in enumerate(self.model.dof_names):
            out[f"acc_{name}"] = self.acc_q[j]
        for name, w in self.weighted.items():
            out[f"{name}_weighted"] = w
        return out

    def window(self) -> dict[str, np.ndarray]:
        """The recorded channels (`channels`) restricted to the metric window (docs/model.md
        section 6)."""
        s = slice(self.window_start, None)
        return {name: ch[s] for name, ch in self.channels().items()}

    def to_pandas(self):
        """All channels and states as a DataFrame indexed by time (a ``window`` column marks the
        metric window)."""
        import pandas as pd

        data = self.channels()
        for j, name in enumerate(self.model.state_names):
            data[f"state_{name}"] = self.states[:, j]
        df = pd.DataFrame(data)
        df["window"] = np.arange(len(df)) >= self.window_start
        return df.set_index("t_s")

    def _driver(self, driver_offset_m: float | None) -> tuple[float | None, bool]:
        """(offset, whether it is the run's own) for a requested offset (None: the run's)."""
        own = self.params.get("driver_offset_m")
        if driver_offset_m is None:
            return own, True
        d = check_number(driver_offset_m, "driver_offset_m")
        return d, own is not None and d == own

    def measures(self, driver_offset_m: float | None = None) -> dict[str, Any]:
        """Measures of docs/model.md sections 7 and 10.7 over the metric window, with the
        driver-position ones when there is a driver offset (given, else the run's).

        These are the measures the kernel streamed at every step (the weighting filters run at
        1/dt_s from t = 0), the numbers a sweep stores. For a driver offset other than the
        run's (two-axle vehicles only) they are computed from the recorded channels by
        `job_measures` (at the recording rate; equal to the streamed ones when
        ``record_every = 1``).
        """
        d, own = self._driver(driver_offset_m)
        if own:
            return dict(self.streamed)
        self._need_channels("measures at another driver offset")
        if not self.vehicle.two_axle:
            raise InputError("measures at another driver offset are computed only for two-axle "
                             "vehicles; simulate again with that driver_offset_m.")
        return job_measures(
            sample_rate_hz=self.sample_rate_hz,
            force_f_n=self.force_f_n, force_r_n=self.force_r_n,
            acc_bounce_ms2=self.acc_bounce_ms2, acc_pitch_rads2=self.acc_pitch_rads2,
            patch_length_f_m=self.patch_length_f_m, patch_length_r_m=self.patch_length_r_m,
            acc_driver_ms2=point_acceleration(self.acc_bounce_ms2, self.acc_pitch_rads2, d),
            window_start=self.window_start,
            force_ref_n=(self.static_load_f_n, self.static_load_r_n),
        )

    def axle_tracks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each axle's road position, tire force and static load over the metric window, axles
        front to rear (``axle1`` the front, ``axleN`` the rearmost), for `measures.spatial`.

        The road position of axle k at time t is its wheel centre's ``x_k(t) = x0 + V t +
        (x_N - x_k)`` (docs/model.md sections 1 and 10.1: the rearmost axle starts at ``x0``,
        every other one stands its distance ahead of it, as the kernel's contact search
        places it), the point on which the point-contact tire stands and over which the
        foot-print tire's contact chord lies. The static loads are the assembly's
        (docs/model.md section 10.4).

        Returns
        -------
        positions_m, forces_n : ndarray, shape (n_axles, n_window)
        static_n : ndarray, shape (n_axles,)
        """
        self._need_channels("the axle tracks")
        ahead = np.zeros(self.vehicle.n_axles)
        for t in self.model.tire_sets:
            ahead[t.axle - 1] = t.x_ahead_m
        return (self._window_positions(ahead),
                self.forces_n[:, self.window_start:].copy(), self.static_loads_n.copy())

    def _window_positions(self, ahead_m: np.ndarray) -> np.ndarray:
        """Road positions over the metric window of wheel centres ``ahead_m`` ahead of the
        rearmost axle, whose centre is at ``x0 + V t``; shape (len(ahead_m), n_window)."""
        t = self.t_s[self.window_start:]
        x_last = self.params["x0_m"] + self.params["speed_kmh"] / 3.6 * t
        return x_last[None, :] + np.asarray(ahead_m, dtype=np.float64)[:, None]

    def wheel_tracks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...],
                                    tuple[str | None, ...]]:
        """Each tire set's road position, force and static load over the metric window, for
        `measures.spatial.job_spatial` with wheel paths (docs/spatial.md section 7).

        In the pitch plane the sets are the axles (`axle_tracks`, with no wheel path); in 3-D
        each axle's left and right sets, each on its own wheel path: the force of one side's
        tires and that side's static load (docs/model.md section 11). Positions as in
        `axle_tracks` (a set stands where its axle does).

        Returns
        -------
        positions_m, forces_n : ndarray, shape (n_sets, n_window)
        static_n : ndarray, shape (n_sets,)
        axles : tuple of str
            The axle of each set (``axle1`` ...).
        wheels : tuple
            The wheel path of each set: ``"left"`` / ``"right"`` in 3-D, None in the pitch
            plane.
        """
        # A pitch-plane set is its axle (side None, its load the axle's), so one form serves.
        self._need_channels("the wheel tracks")
        sets = self.model.tire_sets
        return (self._window_positions([t.x_ahead_m for t in sets]),
                self.wheel_forces_n[:, self.window_start:].copy(),
                np.array([t.load_n for t in sets]), tuple(f"axle{t.axle}" for t in sets),
                tuple(t.side for t in sets))

    def psd(self, resolution_hz: float = 0.25, max_frequency_hz: float | None = None,
            driver_offset_m: float | None = None):
        """Welch PSDs over the metric window as a tidy table (`job_psds`): the front (axle 1)
        and rear (last axle) tire forces, accelerations, their weighted versions (as recorded
        from the kernel's filters) and, with a driver offset, the driver's."""
        self._need_channels("psd")
        d, own = self._driver(driver_offset_m)
        driver = driver_wk = None
        if d is not None:
            driver = point_acceleration(self.acc_bounce_ms2, self.acc_pitch_rads2, d)
            driver_wk = self.acc_driver_wk_ms2 if own else None
        return job_psds(
            sample_rate_hz=self.sample_rate_hz,
            resolution_hz=resolution_hz,
            max_frequency_hz=max_frequency_hz,
            window_start=self.window_start,
            force_f_n=self.force_f_n,
            force_r_n=self.force_r_n,
            acc_bounce_ms2=self.acc_bounce_ms2,
            acc_pitch_rads2=self.acc_pitch_rads2,
            acc_bounce_wk_ms2=self.acc_bounce_wk_ms2,
            acc_pitch_we_rads2=self.acc_pitch_we_rads2,
            acc_driver_ms2=driver,
            acc_driver_wk_ms2=driver_wk,
        )


def _resolve_road(road: Any) -> RoadProfile:
    """A RoadProfile from a profile, a shipped road name, a file path or a road-like object
    (``spacing_m`` and ``elevation_m``, checked like a RoadProfile)."""
    if isinstance(road, RoadProfile):
        return road
    if isinstance(road, str) or hasattr(road, "__fspath__"):
        return load_road(road)
    if not all(hasattr(road, attr) for attr in ("elevation_m", "spacing_m")):
        raise InputError("road must be a RoadProfile, a shipped road name or a file path.")
    return RoadProfile(getattr(road, "name", "road"), road.spacing_m, road.elevation_m)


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
    record_every: int = 1,
    x0_m: float | None = None,
    driver_offset_m: float | None = None,
    record: bool = True,
    plane: str | None = None,
    driver_height_m: float | None = None,
    kernel_variant: str = "general",
    **excitations: float,
) -> SimulationResult:
    """Simulate a vehicle over a road at constant speed (docs/model.md sections 1-7 and 10).

    Parameters
    ----------
    vehicle : Vehicle, optional
        Any vehicle description (`model.vehicle.load_vehicle`); default the thesis truck.
    road : RoadProfile or str or path
        A profile, a shipped road name (``"smooth"``, ``"medium"``, ``"rough"``) or a file.
    speed_kmh : float
        Constant forward speed.
    dt_s : float
        RK4 time step. The weighting filters run at 1/dt_s and follow ISO 2631-1 within
        tolerance only for dt_s <= 1/220 s (`measures.filters.MIN_SAMPLE_RATE_HZ`); a coarser
        step runs with a warning (a sweep refuses it).
    duration_s : float, optional
        Length of the metric window; default: until the front wheel's shadow reaches the end of
        the profile.
    run_in_s : float
        Time simulated before the metric window starts.
    taper_m : float
        Length of the raised-cosine blend at the start of the road.
    tire_model : {"footprint", "point"}
        Adaptive foot-print tire or point-contact tire, for every tire.
    record_every : int
        Record every this many steps (the measures are streamed at every step regardless).
    x0_m : float, optional
        Last axle's wheel-centre start position (default the largest wheel radius).
    driver_offset_m : float, optional
        Distance ahead of the (front) body's CG of the driver position whose ride measures are
        streamed.
    record : bool
        Record the channels (default). With False nothing but the measures is kept: memory does
        not grow with the duration, and `SimulationResult.measures` is all there is.
    plane : {"pitch", "3d"}, optional
        The model's plane; default the vehicle's own ``plane``. "3d" adds roll (docs/model.md
        section 11): every tire set runs on its own wheel path at +/- track/2 of a multi-track
        road (`RoadProfile.wheel_paths`); a single-track road gives identical tracks (with a
        warning).
    driver_height_m : float, optional
        3-D only: the driver's height above the ground (m) for the lateral acceleration from
        roll at the driver (streamed with a driver offset); default `DRIVER_HEIGHT_M`.
    kernel_variant : {"general", "specialised"}
        The general kernel (`kernel.integrate`, compiled once for every vehicle) or the
        kernel specialised to this vehicle's structure (`model.specialise`: 12-25 % faster
        per step on foot-print tires, 40 % on point tires; compiled once per structure, 4-46
        s, then loaded from the disk cache). Both give the same results bit for bit.
    **excitations : float
        Per axle k (1 the front): ``me_axle{k}_kgm`` (unbalance m e, kg m),
        ``unbalance_phase_axle{k}_deg``, ``runout_axle{k}_m`` (peak radial run-out) and
        ``runout_phase_axle{k}_deg`` (angle of the major axis above the horizontal at t = 0);
        on two-axle vehicles also ``me_f_kgm``, ``me_r_kgm``, ``unbalance_phase_f_deg`` ...
        (``_f`` axle 1, ``_r`` axle 2). Missing ones are zero. In 3-D also per wheel
        (``me_axle{k}_left_kgm``, ``unbalance_phase_axle{k}_right_deg``, run-outs, and the
        couple unbalance ``couple_axle{k}_left_kgm2``, ``couple_phase_axle{k}_left_deg``); an
        axle-level unbalance gives each wheel half, in phase; a left key without its right
        one gives the right wheel the same (`excitations.resolve_wheel_excitations`).

    Returns
    -------
    SimulationResult

    Raises
    ------
    InputError
        Bad input (before anything runs).
    SimulationError
        The run left the physically possible states (`model.bounds`) or became non-finite; the
        message names the cause (RK4's instability, or the quantity that went out of bounds).
    """
    return finish_run(prepare_run(
        vehicle, road, speed_kmh=speed_kmh, dt_s=dt_s, duration_s=duration_s,
        run_in_s=run_in_s, taper_m=taper_m, tire_model=tire_model, record_every=record_every,
        x0_m=x0_m, driver_offset_m=driver_offset_m, record=record, plane=plane,
        driver_height_m=driver_height_m, kernel_variant=kernel_variant, **excitations))


def simulate_many(runs: Sequence[Mapping[str, Any]]) -> list[SimulationResult | Exception]:
    """Simulate several runs, each given as the keyword arguments of `simulate` (``vehicle``
    and ``road`` among them), and return, in their order, each run's `SimulationResult` or
    the exception it raised (any `Exception`: the other runs go on; a Ctrl-C during a kernel,
    which numba's dispatcher wraps in a `SystemError`, is raised as the KeyboardInterrupt).

    The numbers are those of `simulate`, bit for bit (tests/test_simulate_many.py). The work
    is done in three phases, each over all the runs: every run checked and its kernel's
    arguments built (`prepare_run`), then the kernels called back to back, then the results
    assembled (`finish_run`). One run at a time, the interpreter's code and data leave the
    processor's caches during each kernel call, and the Python around a run costs twice as
    much: 0.39-0.43 ms a run against 0.20-0.22 ms in phases, measured around the kernel calls
    of a sweep's 13 ms jobs (benchmarks/bench_sweep.py's job). Memory is that of all the runs'
    results at once: give few runs that record their channels.
    """
    prepared: list[PreparedRun | Exception] = []
    for kwargs in runs:
        try:
            prepared.append(prepare_run(**kwargs))
        except Exception as exc:  # noqa: BLE001 - returned in the run's place
            prepared.append(exc)
    raw = []
    for p in prepared:
        try:
            raw.append(p if isinstance(p, Exception) else p.run_kernel())
        except Exception as exc:  # noqa: BLE001
            if (stop := interruption(exc)) is not None:
                raise stop from None  # Ctrl-C during a kernel stops them all
            raw.append(exc)
    out: list[SimulationResult | Exception] = []
    for p, r in zip(prepared, raw, strict=True):
        if isinstance(r, Exception):
            out.append(r)
            continue
        try:
            out.append(finish_run(p, r))
        except Exception as exc:  # noqa: BLE001
            out.append(exc)
    return out


@dataclass
class PreparedRun:
    """A checked run with its kernel's arguments (`prepare_run`), ready for its kernel
    (`run_kernel`, once) and for `finish_run`."""

    vehicle: Vehicle
    span: RunSpan
    call: KernelCall
    integrate: Callable
    params: dict[str, Any]
    tire_model: str
    record: bool
    ran: bool = False
    kernel_s: float = field(default=0.0, compare=False)

    def run_kernel(self) -> tuple:
        """Run the kernel (its return value, for `finish_run`).

        Raises
        ------
        InputError
            If it ran already: the kernel accumulates the measures into the run's accumulator,
            so a second run would add to the first's.
        """
        if self.ran:
            raise InputError("this prepared run has run already (its accumulator holds its "
                             "measures); prepare it again with prepare_run().")
        self.ran = True
        t0 = time.perf_counter()
        out = self.integrate(*self.call.args)
        self.kernel_s = time.perf_counter() - t0
        return out


def prepare_run(
    vehicle: Vehicle | None = None,
    road: Any = "smooth",
    *,
    speed_kmh: float,
    dt_s: float = 1e-3,
    duration_s: float | None = None,
    run_in_s: float = 3.0,
    taper_m: float = 20.0,
    tire_model: str = "footprint",
    record_every: int = 1,
    x0_m: float | None = None,
    driver_offset_m: float | None = None,
    record: bool = True,
    plane: str | None = None,
    driver_height_m: float | None = None,
    kernel_variant: str = "general",
    **excitations: float,
) -> PreparedRun:
    """Check one run of `simulate` (the same parameters) and build its kernel's arguments,
    without running it.

    Raises
    ------
    InputError
        Bad input.
    """
    if vehicle is None:
        vehicle = get_preset("thesis-truck")
    if not isinstance(vehicle, Vehicle):
        raise InputError("vehicle must be a Vehicle; build one with get_preset() or "
                         "load_vehicle().")
    if plane is not None:
        check_choice(plane, "plane", ("pitch", "3d"))
        vehicle = vehicle.with_plane(plane)
    check_choice(tire_model, "tire_model", kernel.TIRE_MODELS)
    check_choice(kernel_variant, "kernel_variant", KERNEL_VARIANTS)
    check_bool(record, "record")
    road = _resolve_road(road)
    taper = check_number(taper_m, "taper_m", "nonneg")
    if taper > road.length_m:
        raise InputError(
            f"taper_m = {taper} is longer than the road ({road.length_m:.1f} m); shorten it."
        )
    span = validate_run(vehicle, road, speed_kmh=speed_kmh, dt_s=dt_s, duration_s=duration_s,
                        run_in_s=run_in_s, x0_m=x0_m, record_every=record_every)
    is3d = vehicle.plane == "3d"
    if is3d:
        exc = resolve_wheel_excitations(excitations, vehicle.n_axles, vehicle.two_axle,
                                        vehicle.name)
        ax_f = pack_wheel_excitations(model_of(vehicle).tire_sets, exc, span.speed_ms)
    else:
        exc = resolve_excitations(excitations, vehicle.n_axles, vehicle.two_axle,
                                  vehicle.name)
        radii = np.array([a.tire.radius_m for a in vehicle.axles])
        ax_f = pack_axle_excitations(radii, exc, span.speed_ms)
    if driver_offset_m is not None:
        driver_offset_m = check_number(driver_offset_m, "driver_offset_m")
    if driver_height_m is not None:
        driver_height_m = check_number(driver_height_m, "driver_height_m", "positive")
    if is3d:
        road_z, aux = prepared_tracks(road, model_of(vehicle).track_offsets_m, taper,
                                      vehicle.wheel_radius_m)
    else:
        road_z, aux = _prepared_road(road.elevation_m, road.spacing_m, taper,
                                     vehicle.wheel_radius_m)
    coarse = _weighting_step_warning(span.dt_s)
    call = kernel_call(vehicle, road_z, road.spacing_m, aux, span, ax_f, tire_model,
                       driver_offset_m, span.record_every if record else 0,
                       below_minimum_rate=coarse, driver_height_m=driver_height_m)
    two = vehicle.two_axle
    shown_exc = {}
    for name, v in exc.items():
        shown_exc[name] = float(v)
    if two and not is3d:
        for alias in EXCITATIONS:
            shown_exc[alias] = float(exc[canonical_name(alias, 2, True)])
    params: dict[str, Any] = {
        **_parameter_columns(vehicle),
        "name": vehicle.name,
        **shown_exc,
        "speed_kmh": float(speed_kmh),
        "dt_s": span.dt_s,
        "run_in_s": span.run_in_s,
        "duration_s": span.duration_s,
        "taper_m": taper,
        "tire_model": tire_model,
        "record_every": span.record_every,
        "x0_m": span.x0_m,
        "road": road.name,
        "road_spacing_m": road.spacing_m,
        "driver_offset_m": driver_offset_m,
        "plane": vehicle.plane,
    }
    if is3d:
        params["driver_height_m"] = DRIVER_HEIGHT_M if driver_height_m is None else \
            driver_height_m
    return PreparedRun(
        vehicle=vehicle, span=span, call=call,
        integrate=integrate_of(vehicle, tire_model, kernel_variant, call.args),
        params=params, tire_model=tire_model, record=record)


def finish_run(run: PreparedRun, raw: tuple | None = None) -> SimulationResult:
    """The `SimulationResult` of a prepared run from its kernel's return value `raw` (the
    kernel is called here when it is None).

    Raises
    ------
    SimulationError
        The run left the physically possible states or became non-finite (`simulate`).
    """
    if raw is None:
        raw = run.run_kernel()
    rec, status, step, index, value = raw
    vehicle, span, tire_model, record = run.vehicle, run.span, run.tire_model, run.record
    model, layout, acc = run.call.model, run.call.layout, run.call.acc
    if status != kernel.STATUS_OK:
        raise SimulationError(stop_reason(
            status, step, index, value, model=model, dt_s=span.dt_s, speed_ms=span.speed_ms,
            x0_m=span.x0_m, tire_model=tire_model))
    is3d = vehicle.plane == "3d"
    two = vehicle.two_axle
    tables = kernel_tables_of(vehicle)
    rows = kernel.channel_layout(tables.n_dof, tables.n_states, len(model.tire_sets),
                                 len(layout.signals))
    w = rec[rows["weighted"]]
    streamed = vehicle_measures_of_stream(
        layout, acc, groups=tuple((g.name, g.axles) for g in vehicle.groups), two_axle=two)
    t = rec[0]
    set_forces, set_sin = rec[rows["force"]], rec[rows["sin_alpha"]]
    forces, sin_alpha = set_forces, set_sin
    if is3d:
        # Per axle: the sum of its two sets' forces and the mean of their half-angle sines.
        forces = set_forces[0::2] + set_forces[1::2]
        sin_alpha = 0.5 * (set_sin[0::2] + set_sin[1::2])
    return SimulationResult(
        t_s=t,
        forces_n=forces,
        sin_alpha=sin_alpha,
        wheel_forces_n=set_forces,
        wheel_sin_alpha=set_sin,
        acc_q=rec[rows["acc"]],
        weighted={name: w[i] for i, (name, _) in enumerate(layout.signals)},
        states=rec[rows["state"]].T,
        sample_rate_hz=1.0 / (span.dt_s * span.record_every),
        window_start=metric_window(t, span.run_in_s).start if record else 0,
        vehicle=vehicle,
        model=model,
        params=run.params,
        streamed=streamed,
        recorded=record,
        kernel_s=run.kernel_s,
    )


@dataclass
class KernelCall:
    """The arguments of one `kernel.integrate` call (``args``) with the model, the stream
    layout and the accumulator (inside ``args``) they were built from."""

    args: tuple
    model: Assembly
    layout: StreamLayout
    acc: np.ndarray


def kernel_call(vehicle: Vehicle, road_z: np.ndarray, spacing_m: float, aux: np.ndarray,
                span: RunSpan, ax_f: np.ndarray, tire_model: str,
                driver_offset_m: float | None, record_every: int, *,
                stream: bool = True, below_minimum_rate: bool = False,
                driver_height_m: float | None = None) -> KernelCall:
    """Build the arguments of `kernel.integrate` for a checked run (no validation): the
    vehicle's tables, its physical bounds, a fresh stream accumulator (`stream_setup`; with
    ``stream=False`` a layout without channels, the bare kernel), starting at rest."""
    model, tables, layout, mix, refs, lim_force, lim_defl, y0 = _call_parts(
        vehicle, 1.0 / span.dt_s, driver_offset_m, below_minimum_rate, driver_height_m, stream)
    acc = layout.new_accumulator(refs, patch=tire_model == "footprint")
    args = (road_z, spacing_m, aux, tables.n_dof, *tables.arrays(), ax_f, span.speed_ms,
            span.x0_m, span.dt_s, span.n_steps, record_every, kernel.TIRE_MODELS[tire_model],
            y0, lim_force, lim_defl, tables.groups, acc, layout.lay, layout.coef, mix,
            first_window_sample(span.run_in_s, span.dt_s))
    return KernelCall(args=args, model=model, layout=layout, acc=acc)


@lru_cache(maxsize=64)
def _parameter_columns(vehicle: Vehicle) -> dict[str, float]:
    """`Vehicle.parameter_columns`, once per vehicle in a process (callers copy it)."""
    return vehicle.parameter_columns()


@lru_cache(maxsize=64)
def _call_parts(vehicle: Vehicle, sample_rate_hz: float, driver_offset_m: float | None,
                below_minimum_rate: bool, driver_height_m: float | None, stream: bool):
    """What a vehicle's kernel calls share whatever the excitations, speed and road: model,
    tables, stream layout, signal mix, force references, physical bounds and the rest state,
    built once per vehicle and rate in a process (a sweep's jobs share a few). The kernel
    only reads these arrays; they stay writable because a read-only array is another numba
    type, which would compile the kernel again."""
    model = model_of(vehicle)
    tables = kernel_tables_of(vehicle)
    if stream:
        layout, mix = stream_setup(model, sample_rate_hz, driver_offset_m, below_minimum_rate,
                                   driver_height_m=driver_height_m)
        refs = tuple(stream_references_n(model))
    else:
        layout, mix = stream_layout((), (), sample_rate_hz), np.zeros(0)
        refs = None
    lim_force, lim_defl = physical_limits(model)
    y0 = tables.initial_state()
    return model, tables, layout, mix, refs, lim_force, lim_defl, y0


#: Height of the driver above the ground (m) for the lateral acceleration from roll, when a run
#: does not give one: an ASSUMED round value for a cab-over truck (seat about 1.5 m above the
#: ground plus a seated upper body), not taken from a source.
DRIVER_HEIGHT_M = 2.0


def stream_setup(model: Assembly, sample_rate_hz: float, driver_offset_m: float | None,
                 below_minimum_rate: bool = False, *, driver_height_m: float | None = None,
                 ) -> tuple[StreamLayout, np.ndarray]:
    """The stream layout of a vehicle's measures and the kernel's signal ``mix``.

    Force channels ``axle1`` ... ``axleN`` (tire sets in axle order) and ``group:<name>`` per
    axle group; signals "bounce" (Wk, z'' of the front body at its CG), "pitch" (We,
    theta''), with a driver offset d "driver" (Wk, z'' + d theta''), with a seat "seat" (Wk,
    the top mass of the seat: the cushion mass if there is one) and "floor" (Wk, the cab floor
    under the seat).
    """
    n = model.n_dof
    rows = [np.eye(n)[model.dof("z")], np.eye(n)[model.dof("theta")]]
    signals = [("bounce", "Wk"), ("pitch", "We")]
    if driver_offset_m is not None:
        rows.append(rows[0] + float(driver_offset_m) * rows[1])
        signals.append(("driver", "Wk"))
    if model.is3d:
        roll = np.eye(n)[model.dof("phi")]
        rows.append(roll)
        signals.append(("roll", "We"))
        if driver_offset_m is not None:
            rows.append(driver_roll_arm_m(model, driver_height_m) * roll)
            signals.append(("driver_lat", "Wd"))
    if model.floor_row is not None:
        top = "z_cushion" if "z_cushion" in model.dof_names else "z_seat"
        rows.append(np.eye(n)[model.dof(top)])
        signals.append(("seat", "Wk"))
        rows.append(np.asarray(model.floor_row, dtype=float))
        signals.append(("floor", "Wk"))
    if model.is3d:
        # Every tire set, then each axle's summed force (the kernel's first summed channels,
        # `assembly.kernel_tables`), then the groups.
        forces = tuple(t.name for t in model.tire_sets) + tuple(
            f"axle{a.index}" for a in model.vehicle.axles)
    else:
        forces = tuple(f"axle{t.axle}" for t in model.tire_sets)
    forces += tuple(f"group:{g.name}" for g in model.vehicle.groups)
    layout = stream_layout(forces, tuple(signals), float(sample_rate_hz), below_minimum_rate)
    return layout, np.ascontiguousarray(np.vstack(rows).ravel())


def driver_roll_arm_m(model: Assembly, driver_height_m: float | None = None) -> float:
    """Height of the driver above the front body's roll axis (m): `driver_height_m` (default
    `DRIVER_HEIGHT_M`) minus ``roll_axis_height_m`` (else ``cg_height_m``, else 0)."""
    body = model.vehicle.front_body
    axis = body.roll_axis_height_m if body.roll_axis_height_m is not None else (
        body.cg_height_m or 0.0)
    h = DRIVER_HEIGHT_M if driver_height_m is None else driver_height_m
    return float(h - axis)


def stream_references_n(model: Assembly) -> list[float]:
    """Reference of each force channel of `stream_setup`: the static loads."""
    loads = [t.load_n for t in model.tire_sets]
    by_axle: dict[int, float] = {}
    for t in model.tire_sets:
        by_axle[t.axle] = by_axle.get(t.axle, 0.0) + t.load_n
    axles = [by_axle[a.index] for a in model.vehicle.axles] if model.is3d else []
    return loads + axles + [sum(by_axle[k] for k in g.axles) for g in model.vehicle.groups]


def _weighting_step_warning(dt_s: float) -> bool:
    """Warn (once per dt_s and place) if the weighting filters, run at 1/dt_s, fall below their
    minimum rate; a sweep refuses such a step at plan time (`sweep.plan`)."""
    try:
        check_time_step(TRUCK_WEIGHTINGS, dt_s)
    except InputError as exc:
        warnings.warn(f"{exc} The weighted measures of this run are those of filters designed "
                      "below that rate.", UserWarning, stacklevel=4)
        return True
    return False


#: Keyword arguments of `simulate` that define a run, in the column order of the sweep tables;
#: a sweep job is one value of each (the road by name or path).
RUN_PARAMETERS: tuple[str, ...] = (
    "speed_kmh", "road", *EXCITATIONS, "tire_model", "dt_s", "duration_s", "run_in_s", "taper_m",
    "driver_offset_m",
)
#: Their defaults (the road and the speed have none; excitations are zero).
RUN_DEFAULTS: dict[str, Any] = {
    **{k: p.default for k, p in inspect.signature(simulate).parameters.items()
       if k in RUN_PARAMETERS and k not in ("speed_kmh", "road")},
    **dict.fromkeys(EXCITATIONS, 0.0),
}

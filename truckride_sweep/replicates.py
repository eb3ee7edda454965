"""Random draws of a sweep: replicates, road realizations and sampling designs.

Replicates (``[replicates]`` in a spec)
    Every grid point is repeated ``n`` times. Replicate ``r`` draws what the spec marks random
    -- the unbalance and run-out phases, uniform in a given range per axle, and, with
    ``road = true``, a fresh ISO 8608 realization of every synthetic road -- from its own
    random stream ``numpy.random.SeedSequence(seed, spawn_key=(r, k))``, ``k`` numbering the
    quantity (`STREAMS`). The draws depend on the spec's seed, the replicate index and the
    quantity only:

    * they are the same for every grid point of a replicate (*common random numbers*): the
      comparison "DLC at 100 km/h exceeds DLC at 80 km/h" is then a paired comparison, made on
      the same road sample with the same phases, and its replicate-to-replicate differences
      are far less noisy than the two measures themselves;
    * replicate ``r`` is the same whatever ``n`` (raising ``n`` adds replicates, it does not
      change the first ones) and whatever the number of workers (the draws are made in the
      planner, stored in the job rows, and never depend on the order jobs run in);
    * drawing one more quantity random does not change the draws of the others.

    A realized road is stored in the job row as a *synthetic road reference*: the JSON of
    everything `realize_road` needs (the generation settings of the shipped road's sidecar with
    the derived seed). A job can be re-run from its row alone; workers regenerate the profile
    (a few ms, cached per process) and nothing per job is written to disk.

Designs (``[design]`` in a spec)
    Sobol (Saltelli's scheme), Morris and Latin-hypercube samples over ranges of numeric axes,
    drawn by SALib (`SALib.sample.sobol`, `SALib.sample.morris`, `SALib.sample.latin`). The
    design matrix keeps SALib's row order (``design_index``), which is the order
    `SALib.analyze` expects. With ``road_realizations = m`` the road is one more factor,
    ``road_realization``: a uniform variable on [0, m) whose integer part selects realization
    ``k`` of the road (seeded like replicate ``k``). The Sobol indices of that factor are then
    the share of the measure's variance due to the road sample (first order: its main effect;
    total: including its interactions with the parameters), estimated by the same unbiased
    estimators as the parameters' indices: the estimators need independent inputs of any
    distribution, and ``floor(U)`` of a uniform ``U`` is a function of an independent uniform
    input. The indices refer to the population of ``m`` realizations; take ``m`` large (16-64)
    for the population of all roads of that roughness.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from truckride_sweep.errors import InputError

#: Quantities a replicate may draw at random, with their stream number (never renumber: the
#: numbers fix the draws of existing sweeps).
STREAMS: dict[str, int] = {
    "road": 0,
    "unbalance_phase_f_deg": 1,
    "unbalance_phase_r_deg": 2,
    "runout_phase_f_deg": 3,
    "runout_phase_r_deg": 4,
}
PHASE_KEYS: tuple[str, ...] = tuple(k for k in STREAMS if k != "road")
REPLICATE_KEYS: tuple[str, ...] = ("n", "seed", "road", *PHASE_KEYS)

DESIGN_METHODS: tuple[str, ...] = ("sobol", "morris", "lhs")
DESIGN_KEYS: tuple[str, ...] = ("method", "n", "seed", "ranges", "road_realizations",
                                "calc_second_order", "levels")
#: Name of the design factor that selects the road realization.
ROAD_FACTOR = "road_realization"


# --------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class ReplicateSpec:
    """The ``[replicates]`` table of a spec.

    Attributes
    ----------
    n : int
        Replicates of every grid point.
    seed : int
        Root seed of every draw.
    road : bool
        Draw a fresh realization of every synthetic road per replicate.
    phases : dict
        Phase axis -> (low, high) in degrees, drawn uniformly per replicate.
    """

    n: int
    seed: int
    road: bool = False
    phases: dict[str, tuple[float, float]] = field(default_factory=dict)

    def random(self) -> list[str]:
        """Names of the quantities drawn at random (``road`` and phase axes)."""
        return (["road"] if self.road else []) + list(self.phases)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data description (stored in the results' metadata)."""
        return {"n": self.n, "seed": self.seed, "road": self.road,
                "phases": {k: list(v) for k, v in self.phases.items()},
                "random": self.random(), "paired": True}


@dataclass(frozen=True)
class DesignSpec:
    """The ``[design]`` table of a spec (see the module docstring).

    Attributes
    ----------
    method : {"sobol", "morris", "lhs"}
    n : int
        Sobol: base sample size N (a power of two; N (D + 2) points, N (2 D + 2) with second
        order). Morris: trajectories (N (D + 1) points). LHS: points.
    seed : int
    ranges : dict
        Axis name -> (low, high), in spec order.
    road_realizations : int
        0, or the number of road realizations of the ``road_realization`` factor.
    calc_second_order : bool
        Sobol only: also sample for second-order indices.
    levels : int
        Morris only: grid levels p.
    """

    method: str
    n: int
    seed: int
    ranges: dict[str, tuple[float, float]]
    road_realizations: int = 0
    calc_second_order: bool = False
    levels: int = 4

    def factors(self) -> list[str]:
        """Factor names in design-matrix column order."""
        return list(self.ranges) + ([ROAD_FACTOR] if self.road_realizations else [])

    def problem(self) -> dict[str, Any]:
        """The SALib problem dict (``num_vars``, ``names``, ``bounds``)."""
        bounds = [list(v) for v in self.ranges.values()]
        if self.road_realizations:
            bounds.append([0.0, float(self.road_realizations)])
        return {"num_vars": len(bounds), "names": self.factors(), "bounds": bounds}

    def n_points(self) -> int:
        """Rows of the design matrix."""
        d = len(self.factors())
        if self.method == "sobol":
            return self.n * (2 * d + 2 if self.calc_second_order else d + 2)
        if self.method == "morris":
            return self.n * (d + 1)
        return self.n

    def to_dict(self) -> dict[str, Any]:
        """Plain-data description (stored in the results' metadata)."""
        return {"method": self.method, "n": self.n, "seed": self.seed,
                "ranges": {k: list(v) for k, v in self.ranges.items()},
                "road_realizations": self.road_realizations,
                "calc_second_order": self.calc_second_order, "levels": self.levels,
                "problem": self.problem(), "n_points": self.n_points()}


def _int(where: str, v: Any, err, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise err(f"{where} must be an integer of at least {minimum}, got {v!r}.")
    return int(v)


def _range(where: str, v: Any, err, kind: str = "finite") -> tuple[float, float]:
    if (not isinstance(v, list) or len(v) != 2
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
        raise err(f"{where} must be a range [low, high] of two numbers, got {v!r}.")
    lo, hi = float(v[0]), float(v[1])
    if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
        raise err(f"{where} = {v!r} needs finite low < high.")
    if kind == "positive" and lo <= 0.0:
        raise err(f"{where} = {v!r} is not physical; its low end must be positive.")
    if kind == "nonneg" and lo < 0.0:
        raise err(f"{where} = {v!r} is not physical; its low end must be zero or positive.")
    return lo, hi


def parse_replicates(table: Any, err) -> ReplicateSpec:
    """Check a ``[replicates]`` table; `err(message)` builds the InputError (naming the file)."""
    if not isinstance(table, dict):
        raise err("replicates must be a table ([replicates]).")
    for key in table:
        if key not in REPLICATE_KEYS:
            raise err(f"unknown key replicates.{key}; valid keys are {', '.join(REPLICATE_KEYS)}.")
    if "n" not in table:
        raise err("replicates.n is missing; give the number of replicates, e.g. n = 20.")
    n = _int("replicates.n", table["n"], err, 1)
    if "seed" not in table:
        raise err("replicates.seed is missing; give a non-negative integer, e.g. seed = 2026.")
    seed = _int("replicates.seed", table["seed"], err, 0)
    road = table.get("road", False)
    if not isinstance(road, bool):
        raise err(f"replicates.road must be true or false, got {road!r}.")
    phases = {k: _range(f"replicates.{k}", table[k], err) for k in PHASE_KEYS if k in table}
    if n > 1 and not road and not phases:
        raise err("[replicates] draws nothing at random; set road = true or give a phase "
                  "range such as unbalance_phase_f_deg = [0, 90].")
    return ReplicateSpec(n=n, seed=seed, road=road, phases=phases)


def parse_design(table: Any, err, axis_kind) -> DesignSpec:
    """Check a ``[design]`` table.

    `axis_kind(name)` returns the kind of a grid axis (raising for an unknown one).
    """
    if not isinstance(table, dict):
        raise err("design must be a table ([design]).")
    for key in table:
        if key not in DESIGN_KEYS:
            raise err(f"unknown key design.{key}; valid keys are {', '.join(DESIGN_KEYS)}.")
    method = table.get("method")
    if method not in DESIGN_METHODS:
        raise err(f"design.method = {method!r} is unknown; use one of "
                  f"{', '.join(repr(m) for m in DESIGN_METHODS)}.")
    if "n" not in table:
        raise err("design.n is missing; give the sample size, e.g. n = 256.")
    n = _int("design.n", table["n"], err, 2)
    if method == "sobol" and n & (n - 1):
        raise err(f"design.n = {n} must be a power of two for a Sobol design (e.g. 128, 256); "
                  "Sobol sequences lose their balance otherwise.")
    seed = _int("design.seed", table.get("seed", 0), err, 0)
    ranges_in = table.get("ranges")
    if not isinstance(ranges_in, dict) or not ranges_in:
        raise err("design.ranges is missing; give [design.ranges] with at least one axis, "
                  "e.g. speed_kmh = [60, 100].")
    ranges: dict[str, tuple[float, float]] = {}
    items = []
    for key, value in ranges_in.items():
        if key == "vehicle" and isinstance(value, dict):
            items.extend((f"vehicle.{k}", v) for k, v in value.items())
        else:
            items.append((key, value))
    for key, value in items:
        kind = axis_kind(key, f"design.ranges.{key}")
        if kind not in ("positive", "nonneg", "finite"):
            raise err(f"design.ranges.{key}: only numeric axes can be sampled; put {key} in "
                      "[grid] as a fixed value.")
        ranges[key] = _range(f"design.ranges.{key}", value, err, kind)
    m = _int("design.road_realizations", table.get("road_realizations", 0), err, 0)
    if m == 1:
        raise err("design.road_realizations = 1 varies nothing; give 0 (the road as given) or "
                  "at least 2.")
    cso = table.get("calc_second_order", False)
    if not isinstance(cso, bool):
        raise err(f"design.calc_second_order must be true or false, got {cso!r}.")
    if cso and method != "sobol":
        raise err("design.calc_second_order applies to method = 'sobol' only; remove it.")
    levels = _int("design.levels", table.get("levels", 4), err, 2)
    if "levels" in table and method != "morris":
        raise err("design.levels applies to method = 'morris' only; remove it.")
    if len(ranges) + (1 if m else 0) < 2 and method in ("sobol", "morris"):
        raise err(f"a {method} design needs at least two factors; add a range or "
                  "road_realizations.")
    return DesignSpec(method=method, n=n, seed=seed, ranges=ranges, road_realizations=m,
                      calc_second_order=cso, levels=levels)


# --------------------------------------------------------------------------- draws
def _seed_sequence(seed: int, index: int, quantity: str) -> np.random.SeedSequence:
    return np.random.SeedSequence(int(seed), spawn_key=(int(index), STREAMS[quantity]))


def road_seed(seed: int, index: int) -> int:
    """Seed of road realization `index` under root `seed` (a 63-bit non-negative integer)."""
    state = _seed_sequence(seed, index, "road").generate_state(1, dtype=np.uint64)
    return int(state[0] >> np.uint64(1))


def replicate_draws(spec: ReplicateSpec, index: int) -> dict[str, Any]:
    """The random values of replicate `index`: each phase axis drawn (degrees) and
    ``road_seed`` (None when roads are not replicated)."""
    out: dict[str, Any] = {}
    for key, (lo, hi) in spec.phases.items():
        u = np.random.default_rng(_seed_sequence(spec.seed, index, key)).random()
        out[key] = lo + (hi - lo) * float(u)
    out["road_seed"] = road_seed(spec.seed, index) if spec.road else None
    return out


def design_matrix(design: DesignSpec) -> np.ndarray:
    """The design matrix drawn by SALib, shape (n_points, n_factors), in SALib's row order."""
    import warnings

    problem = design.problem()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SALib's notices about sample sizes; checked above
        if design.method == "sobol":
            from SALib.sample import sobol

            x = sobol.sample(problem, design.n, calc_second_order=design.calc_second_order,
                             scramble=True, seed=design.seed)
        elif design.method == "morris":
            from SALib.sample import morris

            x = morris.sample(problem, design.n, num_levels=design.levels, seed=design.seed)
        else:
            from SALib.sample import latin

            x = latin.sample(problem, design.n, seed=design.seed)
    return np.asarray(x, dtype=np.float64)


def realization_index(x: float, m: int) -> int:
    """Road realization selected by the value `x` of the ``road_realization`` factor on [0, m]."""
    return min(int(math.floor(x)), m - 1)


# --------------------------------------------------------------------------- roads
def road_reference(name: str, seed: int) -> str:
    """Synthetic road reference (canonical JSON) of realization `seed` of shipped road `name`.

    The reference holds the generation settings of the road's sidecar ``roads/<name>.json``
    (target RI, length, spacing, ISO 8608 band and level) with ``seed`` replaced.

    Raises
    ------
    InputError
        If `name` is not a shipped synthetic road.
    """
    from truckride_sweep.road import shipped_road_info, shipped_road_names

    if name not in shipped_road_names():
        raise InputError(f"road {name!r} cannot be replicated: only the shipped synthetic roads "
                         "(smooth, medium, rough) have generation settings; set road = false "
                         "or use one of them.")
    info = shipped_road_info(name)
    if info.get("kind") != "iso8608-synthetic" or "generation" not in info:
        raise InputError(f"road {name!r} is measured data and cannot be replicated; set "
                         "road = false or use a synthetic road (smooth, medium, rough).")
    ref = {"kind": "iso8608", "base": name, **info["generation"], "seed": int(seed)}
    return json.dumps(ref, sort_keys=True, separators=(",", ":"))


@functools.lru_cache(maxsize=128)
def realize_road(reference: str):
    """The `RoadProfile` of a synthetic road reference (see `road_reference`); cached.

    The profile is ``scale_to_ri(synthesize_iso8608(...), target_ri_mkm)`` (or
    ``scale_to_iri`` for a ``target_iri_mkm``), as for the shipped roads.
    """
    from truckride_sweep.roughness import scale_to_iri, scale_to_ri, synthesize_iso8608

    try:
        ref = json.loads(reference)
    except (TypeError, ValueError):
        raise InputError(f"road reference {reference!r} is not JSON; re-plan the sweep.") from None
    if not isinstance(ref, dict) or ref.get("kind") != "iso8608":
        raise InputError(f"road reference {reference!r} is not an ISO 8608 road reference.")
    gd = ref.get("synthesis_gd_n0_m3", ref.get("gd_n0_m3"))
    profile = synthesize_iso8608(
        length_m=float(ref["length_m"]), seed=int(ref["seed"]),
        road_class=ref.get("road_class") if gd is None else None,
        gd_n0_m3=None if gd is None else float(gd),
        spacing_m=float(ref.get("spacing_m", 0.05)),
        waviness=float(ref.get("waviness", 2.0)),
        n_min_cpm=float(ref.get("n_min_cpm", 0.011)),
        n_max_cpm=float(ref.get("n_max_cpm", 2.83)),
        name=f"{ref.get('base', 'iso8608')}-r{ref['seed']}",
    )
    if ref.get("target_ri_mkm") is not None:
        profile = scale_to_ri(profile, float(ref["target_ri_mkm"]))
    elif ref.get("target_iri_mkm") is not None:
        profile = scale_to_iri(profile, float(ref["target_iri_mkm"]))
    return profile

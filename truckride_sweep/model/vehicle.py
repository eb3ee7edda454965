"""Vehicles as data (docs/model.md section 10): a vehicle file (TOML) read and checked into an
immutable `Vehicle`, the shipped presets of the ``vehicles/`` folder, and overrides by dotted
path (``axle3.suspension.k_npm``), with the thesis truck's flat names as aliases on two-axle
vehicles. Every error is one sentence naming the file and the key.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from truckride_sweep.core.checks import check_bool, check_number
from truckride_sweep.core.datadirs import shipped_dir
from truckride_sweep.core.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Gravity, m/s^2 (docs/model.md section 1).
G_MS2 = 9.81

_REQUIRED = object()

#: Keys of a body table: kind of value and default (_REQUIRED, or None for an optional key
#: that stays absent). Roll keys are kept for the 3-D model (issue 15).
BODY_KEYS: dict[str, tuple[str, Any]] = {
    "mass_kg": ("positive", _REQUIRED),
    "pitch_inertia_kgm2": ("positive", _REQUIRED),
    "cg_x_m": ("finite", _REQUIRED),
    "roll_inertia_kgm2": ("positive", None),
    "cg_height_m": ("positive", None),
    "roll_axis_height_m": ("nonneg", None),
}
TRAILER_KEYS: dict[str, tuple[str, Any]] = {**BODY_KEYS, "king_pin_x_m": ("finite", _REQUIRED)}
FIFTH_WHEEL_KEYS: dict[str, tuple[str, Any]] = {"roll_stiffness_nmprad": ("nonneg", 0.0)}
TIRE_KEYS: dict[str, tuple[str, Any]] = {
    "radius_m": ("positive", _REQUIRED),
    "k_npm": ("positive", _REQUIRED),
    "c_nspm": ("nonneg", _REQUIRED),
    "count": ("count", 1),
    "track_m": ("positive", None),
}
#: Suspension types and the keys each takes (besides ``type``).
_SUSPENSION_COMMON: dict[str, tuple[str, Any]] = {
    "track_m": ("positive", None),
    "anti_roll_bar_nmprad": ("nonneg", None),
}
SUSPENSION_KEYS: dict[str, dict[str, tuple[str, Any]]] = {
    "linear": {"k_npm": ("positive", _REQUIRED), "c_nspm": ("nonneg", _REQUIRED),
               **_SUSPENSION_COMMON},
    "progressive": {"k_npm": ("positive", _REQUIRED), "c_nspm": ("nonneg", _REQUIRED),
                    "k3_npm3": ("nonneg", 0.0), **_SUSPENSION_COMMON},
    "leaf": {"k_npm": ("positive", _REQUIRED), "c_nspm": ("nonneg", _REQUIRED),
             "friction_n": ("nonneg", 0.0), "friction_velocity_mps": ("positive", 0.01),
             **_SUSPENSION_COMMON},
    "air": {"area_m2": ("positive", _REQUIRED), "volume_m3": ("positive", _REQUIRED),
            "polytropic_index": ("polytropic", 1.3), "c_nspm": ("nonneg", _REQUIRED),
            **_SUSPENSION_COMMON},
}
#: Group types and their keys (besides ``name``, ``axles`` and ``type``).
GROUP_KEYS: dict[str, dict[str, tuple[str, Any]]] = {
    "independent": {},
    "walking-beam": {
        "pivot": ("pivot", "spring"),
        "pivot_x_m": ("finite", None),  # default: midway between the axles
        "beam_mass_kg": ("positive", _REQUIRED),
        "beam_pitch_inertia_kgm2": ("positive", _REQUIRED),
        "k_npm": ("positive", None),    # pivot spring, required when pivot = "spring"
        "c_nspm": ("nonneg", None),
        "track_m": ("positive", None),
    },
    "four-spring": {
        "rocker_x_m": ("finite", None),  # default: midway
        "rocker_arm_m": ("positive", _REQUIRED),
        "rocker_inertia_kgm2": ("positive", _REQUIRED),
        "spring_half_length_m": ("positive", None),  # default: half the spread minus the arm
    },
    "air": {
        "interconnected": ("bool", False),
        "pipe_conductance_m3pspa": ("positive", None),
    },
}
SEAT_KEYS: dict[str, tuple[str, Any]] = {
    "body": ("str", None),  # the front body (the only one a seat may sit on)
    "x_m": ("finite", _REQUIRED),
    "y_m": ("finite", None),
    "mass_kg": ("positive", _REQUIRED),
    "k_npm": ("positive", _REQUIRED),
    "c_nspm": ("nonneg", _REQUIRED),
}
CUSHION_KEYS: dict[str, tuple[str, Any]] = {
    "mass_kg": ("positive", _REQUIRED),
    "k_npm": ("positive", _REQUIRED),
    "c_nspm": ("nonneg", _REQUIRED),
}
AXLE_KEYS: dict[str, tuple[str, Any]] = {
    "name": ("str", None),
    "body": ("str", None),
    "x_m": ("nonneg", _REQUIRED),
    "unsprung_mass_kg": ("positive", _REQUIRED),
    "roll_inertia_kgm2": ("positive", None),
}
TOP_KEYS = ("name", "description", "source", "plane", "body", "tractor", "trailer",
            "fifth_wheel", "axles", "groups", "seat")
PLANES = ("pitch", "3d")
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")
#: Axes per axle are written ``axle{k}``; a path's first part names the table.
_AXLE_RE = re.compile(r"^axle([0-9]+)$")

#: Flat names of the thesis truck (docs/model.md section 8), aliases on every two-axle vehicle
#: with one body: name -> (canonical path, scale per tire set). ``l_f_m``, ``l_r_m`` and
#: ``wheel_radius_m`` are resolved by `Vehicle.replace` (they move or resize two things).
TWO_AXLE_ALIASES: dict[str, str] = {
    "sprung_mass_kg": "body.mass_kg",
    "pitch_inertia_kgm2": "body.pitch_inertia_kgm2",
    "unsprung_mass_f_kg": "axle1.unsprung_mass_kg",
    "unsprung_mass_r_kg": "axle2.unsprung_mass_kg",
    "k_susp_f_npm": "axle1.suspension.k_npm",
    "k_susp_r_npm": "axle2.suspension.k_npm",
    "c_susp_f_nspm": "axle1.suspension.c_nspm",
    "c_susp_r_nspm": "axle2.suspension.c_nspm",
    "k_tire_f_npm": "axle1.tire.k_npm",
    "k_tire_r_npm": "axle2.tire.k_npm",
    "c_tire_f_nspm": "axle1.tire.c_nspm",
    "c_tire_r_nspm": "axle2.tire.c_nspm",
    "l_f_m": "body.cg_x_m",
    "l_r_m": "axle2.x_m",
    "wheel_radius_m": "axle1.tire.radius_m",
}
#: Per-axle aliases: ``axle{k}.<alias>`` -> ``axle{k}.<path>``.
AXLE_ALIASES: dict[str, str] = {
    "k_susp_npm": "suspension.k_npm",
    "c_susp_nspm": "suspension.c_nspm",
}


# --------------------------------------------------------------------------- the description
@dataclass(frozen=True)
class Body:
    """A rigid sprung body: ``role`` is "body", "tractor" or "trailer"; positions are metres
    behind the front axle (docs/model.md section 10.1)."""

    role: str
    mass_kg: float
    pitch_inertia_kgm2: float
    cg_x_m: float
    roll_inertia_kgm2: float | None = None
    cg_height_m: float | None = None
    roll_axis_height_m: float | None = None
    king_pin_x_m: float | None = None


@dataclass(frozen=True)
class Tire:
    """A tire set per side: ``count`` identical tires (1 single, 2 dual) of radius, radial
    stiffness and damping per tire."""

    radius_m: float
    k_npm: float
    c_nspm: float
    count: int = 1
    track_m: float | None = None

    @property
    def n_tires(self) -> int:
        """Tires of the axle in the pitch plane (both sides lumped)."""
        return 2 * self.count


@dataclass(frozen=True)
class Suspension:
    """A per-axle suspension element (both sides together). Fields a type does not take are
    None."""

    type: str
    k_npm: float | None = None
    c_nspm: float | None = None
    k3_npm3: float | None = None
    friction_n: float | None = None
    friction_velocity_mps: float | None = None
    area_m2: float | None = None
    volume_m3: float | None = None
    polytropic_index: float | None = None
    track_m: float | None = None
    anti_roll_bar_nmprad: float | None = None


@dataclass(frozen=True)
class Axle:
    """Axle ``index`` (1 is the front) on body ``body`` at ``x_m`` behind the front axle."""

    index: int
    name: str
    body: str
    x_m: float
    unsprung_mass_kg: float
    tire: Tire
    suspension: Suspension | None
    roll_inertia_kgm2: float | None = None


@dataclass(frozen=True)
class Group:
    """An axle group sharing a suspension mechanism; ``params`` holds its type's keys with
    defaults resolved."""

    name: str
    type: str
    axles: tuple[int, ...]
    params: dict[str, Any]


@dataclass(frozen=True)
class Seat:
    """A suspended seat on the (front) body at ``x_m`` behind the front axle, with an optional
    cushion stage (``cushion`` = (mass_kg, k_npm, c_nspm))."""

    x_m: float
    mass_kg: float
    k_npm: float
    c_nspm: float
    y_m: float | None = None
    cushion: tuple[float, float, float] | None = None


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A checked vehicle description (docs/model.md section 10).

    Build one with `get_preset`, `load_vehicle` or `parse_vehicle`; change it with `replace`.

    Attributes
    ----------
    name, description, source : str
        Label, one-line description and citation(s) of the parameters.
    plane : str
        "pitch" (both sides lumped) or "3d" (roll of every body and axle, tire sets per side;
        docs/model.md section 11).
    bodies : tuple of Body
        The sprung body, or the tractor and the trailer.
    axles : tuple of Axle
        From the front.
    groups : tuple of Group
    seat : Seat or None
    fifth_wheel_roll_nmprad : float
        3-D roll coupling of the fifth wheel (0: rigid).
    origin : str
        The preset name or the file it was read from.
    data : dict
        The normalised description (defaults filled in), from which it was built.
    """

    name: str
    description: str
    source: str
    plane: str
    bodies: tuple[Body, ...]
    axles: tuple[Axle, ...]
    groups: tuple[Group, ...]
    seat: Seat | None
    fifth_wheel_roll_nmprad: float
    origin: str
    data: dict[str, Any]

    # ------------------------------------------------------------------ structure
    @property
    def n_axles(self) -> int:
        return len(self.axles)

    @property
    def articulated(self) -> bool:
        """A tractor and a semitrailer."""
        return len(self.bodies) == 2

    def body(self, role: str) -> Body:
        """The body of that role ("body", "tractor" or "trailer")."""
        for b in self.bodies:
            if b.role == role:
                return b
        raise KeyError(role)

    @property
    def front_body(self) -> Body:
        """The rigid body or the tractor: the body whose bounce and pitch are the ride
        measures."""
        return self.bodies[0]

    def axle(self, k: int) -> Axle:
        """Axle k, 1-based from the front."""
        return self.axles[k - 1]

    def group_of(self, k: int) -> Group | None:
        """The group axle k belongs to, if any."""
        for g in self.groups:
            if k in g.axles:
                return g
        return None

    @property
    def axle_span_m(self) -> float:
        """Distance from the front axle to the rearmost one."""
        return self.axles[-1].x_m - self.axles[0].x_m

    @property
    def two_axle(self) -> bool:
        """Two axles on one body: the thesis truck's flat names and ``_f``/``_r`` apply."""
        return self.n_axles == 2 and not self.articulated

    # ------------------------------------------------------------------ parameters
    def parameters(self) -> dict[str, float]:
        """Every numeric field by its canonical path (``body.mass_kg``,
        ``axle2.tire.k_npm``, ``groups.rear.k_npm``, ...), in file order."""
        out: dict[str, float] = {}
        _flatten(self.data, "", out)
        return out

    def parameter_paths(self) -> tuple[str, ...]:
        """Canonical paths of the numeric fields (`parameters`)."""
        return tuple(self.parameters())

    def alias_names(self) -> tuple[str, ...]:
        """Alias names this vehicle accepts besides its canonical paths."""
        names = [f"axle{a.index}.{alias}" for a in self.axles for alias, target in
                 AXLE_ALIASES.items() if a.suspension is not None
                 and _get(self.data, f"axle{a.index}.{target}") is not None]
        if self.two_axle:
            names = list(TWO_AXLE_ALIASES) + names
        return tuple(names)

    def value(self, name: str) -> float:
        """The value of a parameter by canonical path or alias."""
        if self.two_axle and name in TWO_AXLE_ALIASES:
            return self.thesis_parameters()[name]
        path = _axle_alias(name)
        got = _get(self.data, path)
        if not isinstance(got, (int, float)) or isinstance(got, bool):
            raise InputError(self._unknown(name))
        return float(got)

    def thesis_parameters(self) -> dict[str, float]:
        """The thesis truck's flat parameters (docs/model.md section 8) of a two-axle vehicle
        with one body: per-axle tire stiffness and damping (all tires of the axle), l_f, l_r."""
        if not self.two_axle:
            raise InputError(f"vehicle {self.name!r} has {self.n_axles} axles on "
                             f"{len(self.bodies)} bodies; the flat two-axle names apply only to "
                             "two axles on one body.")
        b = self.front_body
        f, r = self.axles
        if f.suspension is None or r.suspension is None:
            raise InputError(f"vehicle {self.name!r} has a walking beam; the flat two-axle "
                             "names need a suspension on each axle.")
        return {
            "sprung_mass_kg": b.mass_kg,
            "pitch_inertia_kgm2": b.pitch_inertia_kgm2,
            "unsprung_mass_f_kg": f.unsprung_mass_kg,
            "unsprung_mass_r_kg": r.unsprung_mass_kg,
            "k_susp_f_npm": _num(f.suspension.k_npm),
            "k_susp_r_npm": _num(r.suspension.k_npm),
            "c_susp_f_nspm": _num(f.suspension.c_nspm),
            "c_susp_r_nspm": _num(r.suspension.c_nspm),
            "k_tire_f_npm": f.tire.k_npm * f.tire.n_tires,
            "k_tire_r_npm": r.tire.k_npm * r.tire.n_tires,
            "c_tire_f_nspm": f.tire.c_nspm * f.tire.n_tires,
            "c_tire_r_nspm": r.tire.c_nspm * r.tire.n_tires,
            "l_f_m": lever_m(b.cg_x_m, f.x_m),
            "l_r_m": lever_m(r.x_m, b.cg_x_m),
            "wheel_radius_m": f.tire.radius_m if f.tire.radius_m == r.tire.radius_m
            else math.nan,
        }

    def replace(self, **overrides: Any) -> Vehicle:
        """A copy with some numeric fields changed, by canonical path or alias (checked like a
        file). Dotted paths go through ``**{"axle3.suspension.k_npm": 9e5}``."""
        if not overrides:
            return self
        data = copy.deepcopy(self.data)
        thesis = {k: v for k, v in overrides.items() if k in TWO_AXLE_ALIASES}
        if thesis:
            if not self.two_axle:
                raise InputError(
                    f"vehicle parameter {next(iter(thesis))!r} is a flat two-axle name, but "
                    f"vehicle {self.name!r} has {self.n_axles} axles on {len(self.bodies)} "
                    "bodies; use the per-axle path, e.g. axle2.suspension.k_npm.")
            _apply_thesis_aliases(self, data, thesis)
        for name, value in overrides.items():
            if name in thesis:
                continue
            if name == "name":
                data["name"] = value
                continue
            path = _axle_alias(name)
            if _get(data, path) is None or not _is_number_field(data, path):
                raise InputError(self._unknown(name))
            _set(data, path, value)
        return parse_vehicle(data, source=self.origin, origin=self.origin)

    def with_plane(self, plane: str) -> Vehicle:
        """The same vehicle in another plane ("pitch" or "3d"; docs/model.md section 11)."""
        if plane == self.plane:
            return self
        if plane not in PLANES:
            raise InputError(f"plane = {plane!r} must be 'pitch' or '3d'.")
        data = copy.deepcopy(self.data)
        data["plane"] = plane
        return parse_vehicle(data, source=self.origin, origin=self.origin)

    def _unknown(self, name: str) -> str:
        paths = list(self.parameter_paths())
        shown = ", ".join(paths[:6])
        return (f"unknown vehicle parameter {name!r} for vehicle {self.name!r}; its parameters "
                f"are dotted paths such as {shown} (all of them: sweep vehicles show "
                f"{self.name}).")

    # ------------------------------------------------------------------ identity
    def fingerprint(self) -> dict[str, Any]:
        """What determines the vehicle's numbers: the normalised description without its
        name, description and source."""
        return {k: v for k, v in self.data.items() if k not in ("name", "description", "source")}

    def sha256(self) -> str:
        """16 hex digits of the SHA-256 of `fingerprint` as canonical JSON."""
        # Memoised: the vehicle is frozen and its hash keys the per-process model caches, so
        # it is asked for several times per job.
        cached = self.__dict__.get("_sha256")
        if cached is None:
            text = json.dumps(self.fingerprint(), sort_keys=True, separators=(",", ":"))
            cached = hashlib.sha256(text.encode()).hexdigest()[:16]
            object.__setattr__(self, "_sha256", cached)
        return cached

    def to_dict(self) -> dict[str, Any]:
        """The normalised description as plain data."""
        return copy.deepcopy(self.data)

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Vehicle) and self.name == other.name
                and self.data == other.data)

    def __hash__(self) -> int:
        return hash((self.name, self.sha256()))

    # ------------------------------------------------------------------ thesis-shaped names
    @property
    def thesis_shaped(self) -> bool:
        """The thesis truck's structure (docs/model.md section 8): two axles on one body, linear
        suspensions, equal wheel radii, no group and no seat. Such a vehicle is described by
        the 15 flat names of `FLAT_NAMES`, which are its parameter columns in a sweep."""
        if (not self.two_axle or self.groups or self.seat is not None
                or self.plane != "pitch"):
            return False
        f, r = self.axles
        return (f.suspension is not None and r.suspension is not None
                and f.suspension.type == r.suspension.type == "linear"
                and f.tire.radius_m == r.tire.radius_m)

    def parameter_columns(self) -> dict[str, float]:
        """The vehicle's numbers as a sweep stores them: the flat thesis names for a
        thesis-shaped vehicle (so the thesis study's job ids stay what they were), else every
        canonical path (`parameters`)."""
        return self.thesis_parameters() if self.thesis_shaped else self.parameters()

    @property
    def wheel_radius_m(self) -> float:
        """The largest wheel radius (the road tables are built for it, docs/model.md 10.5)."""
        return max(a.tire.radius_m for a in self.axles)

    @property
    def wheelbase_m(self) -> float:
        """Distance from the front axle to the last one."""
        return self.axle_span_m

    def __getattr__(self, name: str) -> float:
        # The flat thesis names read as attributes on two-axle vehicles (truck.k_susp_f_npm).
        if name in TWO_AXLE_ALIASES and name not in ("wheel_radius_m",):
            try:
                return self.thesis_parameters()[name]
            except InputError:
                pass
        raise AttributeError(name)


def lever_m(x_a_m: float, x_b_m: float) -> float:
    """x_a - x_b rounded to 1e-12 m: a lever arm from two positions given to the millimetre,
    without the round-off of the subtraction (6.19 - 3.75 is 2.44, as the thesis's l_r)."""
    return round(x_a_m - x_b_m, 12)


#: The flat names of a thesis-shaped vehicle (`Vehicle.thesis_shaped`), in column order.
FLAT_NAMES: tuple[str, ...] = tuple(TWO_AXLE_ALIASES)


def parameter_names(vehicle: Vehicle | None = None) -> tuple[str, ...]:
    """Names of a vehicle's parameter columns (`Vehicle.parameter_columns`); without a
    vehicle, the flat names of the thesis truck."""
    if vehicle is None:
        return FLAT_NAMES
    return tuple(vehicle.parameter_columns())


def _num(v: float | None) -> float:
    return math.nan if v is None else float(v)


def _axle_alias(name: str) -> str:
    head, sep, rest = name.partition(".")
    if sep and _AXLE_RE.match(head) and rest in AXLE_ALIASES:
        return f"{head}.{AXLE_ALIASES[rest]}"
    return name


def _apply_thesis_aliases(vehicle: Vehicle, data: dict[str, Any],
                          values: dict[str, Any]) -> None:
    """Write flat thesis-truck names into the normalised data of a two-axle vehicle."""
    current = vehicle.thesis_parameters()
    where = "vehicle parameter"
    for name, v in values.items():
        kind = "positive"
        values[name] = check_number(v, f"{where} {name}", kind, fix="give it in SI units")
    merged = {**current, **values}
    per_axle_tire = {"k_tire_f_npm": ("axle1", "k_npm"), "k_tire_r_npm": ("axle2", "k_npm"),
                     "c_tire_f_nspm": ("axle1", "c_nspm"), "c_tire_r_nspm": ("axle2", "c_nspm")}
    for name, v in values.items():
        if name in per_axle_tire:
            axle, key = per_axle_tire[name]
            n = vehicle.axle(1 if axle == "axle1" else 2).tire.n_tires
            _set(data, f"{axle}.tire.{key}", v / n)
        elif name == "wheel_radius_m":
            _set(data, "axle1.tire.radius_m", v)
            _set(data, "axle2.tire.radius_m", v)
        elif name in ("l_f_m", "l_r_m"):
            x1 = vehicle.axle(1).x_m
            _set(data, "body.cg_x_m", x1 + merged["l_f_m"])
            _set(data, "axle2.x_m", x1 + merged["l_f_m"] + merged["l_r_m"])
        else:
            _set(data, TWO_AXLE_ALIASES[name], v)


# --------------------------------------------------------------------------- dotted paths
def _path_parts(data: dict[str, Any], path: str) -> tuple[Any, str] | None:
    """The container holding the last key of `path`, and that key (None if absent)."""
    parts = path.split(".")
    node: Any = data
    i = 0
    while i < len(parts) - 1:
        p = parts[i]
        m = _AXLE_RE.match(p)
        if m and isinstance(node, dict) and "axles" in node:
            k = int(m.group(1))
            if not 1 <= k <= len(node["axles"]):
                return None
            node = node["axles"][k - 1]
        elif p == "groups" and isinstance(node, dict) and "groups" in node and i + 1 < len(
                parts) - 1:
            gname = parts[i + 1]
            found = [g for g in node["groups"] if g.get("name") == gname]
            if not found:
                return None
            node = found[0]
            i += 1
        elif isinstance(node, dict) and isinstance(node.get(p), dict):
            node = node[p]
        else:
            return None
        i += 1
    if not isinstance(node, dict):
        return None
    return node, parts[-1]


def _get(data: dict[str, Any], path: str) -> Any:
    found = _path_parts(data, path)
    if found is None:
        return None
    node, key = found
    return node.get(key)


def _set(data: dict[str, Any], path: str, value: Any) -> None:
    found = _path_parts(data, path)
    if found is None:
        raise InputError(f"unknown vehicle parameter {path!r}.")
    node, key = found
    node[key] = value


def _is_number_field(data: dict[str, Any], path: str) -> bool:
    v = _get(data, path)
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _flatten(node: Any, prefix: str, out: dict[str, float]) -> None:
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "axles" and not prefix:
                for i, a in enumerate(v):
                    _flatten(a, f"{prefix}axle{i + 1}.", out)
            elif k == "groups" and not prefix:
                for g in v:
                    _flatten(g, f"{prefix}groups.{g['name']}.", out)
            elif k == "axles":
                continue  # a group's axle numbers: its structure, not a parameter
            else:
                _flatten(v, f"{prefix}{k}.", out)
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        out[prefix[:-1]] = float(node)


# --------------------------------------------------------------------------- parsing
def _check_keys(table: Any, where: str, keys: dict[str, tuple[str, Any]],
                extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """Values of a table checked against its schema, defaults filled in (absent optional keys
    stay absent)."""
    if not isinstance(table, dict):
        raise InputError(f"{where} must be a table.")
    for key in table:
        if key not in keys and key not in extra:
            valid = ", ".join([*keys, *extra])
            raise InputError(f"unknown key {where}.{key}; valid keys are {valid}.")
    out: dict[str, Any] = {}
    for key, (kind, default) in keys.items():
        if key in table:
            out[key] = _check_value(table[key], f"{where}.{key}", kind)
        elif default is _REQUIRED:
            raise InputError(f"{where}.{key} is missing; add it (units in its name).")
        elif default is not None:
            out[key] = default
    return out


def _check_value(value: Any, where: str, kind: str) -> Any:
    if kind == "str":
        if not isinstance(value, str):
            raise InputError(f"{where} must be a string, got {value!r}.")
        return value
    if kind == "bool":
        return check_bool(value, where)
    if kind == "count":
        if isinstance(value, bool) or value not in (1, 2) or (
                isinstance(value, float) and not value.is_integer()):
            raise InputError(f"{where} = {value!r} must be 1 (single tires) or 2 (duals).")
        return int(value)
    if kind == "polytropic":
        n = check_number(value, where, "finite")
        if not 1.0 <= n <= 1.4:
            # Also the range in which the kernel's series for the polytropic law is exact to
            # rounding (`kernel.polytropic_power`).
            raise InputError(f"{where} = {value!r} must lie between 1.0 (isothermal) and 1.4 "
                             "(adiabatic air).")
        return n
    if kind == "pivot":
        if value not in ("spring", "body"):
            raise InputError(f"{where} = {value!r} must be 'spring' or 'body'.")
        return value
    return check_number(value, where, kind)


def parse_vehicle(data: dict[str, Any], *, source: str = "<vehicle>",
                  origin: str | None = None) -> Vehicle:
    """Check a vehicle description (the TOML file's tables as a dict) and build a `Vehicle`.

    Raises
    ------
    InputError
        One sentence naming `source` and the key at fault.
    """
    try:
        return _parse(data, origin if origin is not None else source)
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None


def _parse(data: dict[str, Any], origin: str) -> Vehicle:
    if not isinstance(data, dict):
        raise InputError("a vehicle description must be a table of keys.")
    for key in data:
        if key not in TOP_KEYS:
            raise InputError(f"unknown key {key!r}; valid top-level keys are "
                             f"{', '.join(TOP_KEYS)}.")
    norm: dict[str, Any] = {}
    name = data.get("name")
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise InputError(f"name = {name!r} must be a string of letters, digits, '-' or '_' "
                         "(add name = \"my-truck\").")
    norm["name"] = name
    for key in ("description", "source"):
        v = data.get(key, "")
        if not isinstance(v, str):
            raise InputError(f"{key} must be a string.")
        norm[key] = v
    plane = data.get("plane", "pitch")
    if plane not in PLANES:
        raise InputError(f"plane = {plane!r} must be 'pitch' or '3d'.")
    norm["plane"] = plane

    # bodies
    if "body" in data and ("tractor" in data or "trailer" in data):
        raise InputError("give either [body] (a rigid vehicle) or [tractor] and [trailer] (a "
                         "tractor-semitrailer), not both.")
    if "body" in data:
        norm["body"] = _check_keys(data["body"], "body", BODY_KEYS)
        roles = ("body",)
    elif "tractor" in data and "trailer" in data:
        norm["tractor"] = _check_keys(data["tractor"], "tractor", BODY_KEYS)
        norm["trailer"] = _check_keys(data["trailer"], "trailer", TRAILER_KEYS)
        norm["fifth_wheel"] = _check_keys(data.get("fifth_wheel", {}), "fifth_wheel",
                                          FIFTH_WHEEL_KEYS)
        roles = ("tractor", "trailer")
    elif "tractor" in data or "trailer" in data:
        raise InputError("a tractor-semitrailer needs both [tractor] and [trailer].")
    else:
        raise InputError("[body] is missing; describe the sprung body (or [tractor] and "
                         "[trailer]).")
    if "fifth_wheel" in data and roles == ("body",):
        raise InputError("[fifth_wheel] belongs to a tractor-semitrailer; remove it or use "
                         "[tractor] and [trailer].")

    # axles
    axles_in = data.get("axles")
    if not isinstance(axles_in, list) or len(axles_in) < 2:
        raise InputError("[[axles]] must list at least two axles, from the front.")
    group_axles = _group_axles(data.get("groups", []))
    norm["axles"] = []
    for i, a in enumerate(axles_in):
        norm["axles"].append(_axle(a, i + 1, roles, group_axles.get(i + 1)))
    xs = [a["x_m"] for a in norm["axles"]]
    if xs[0] != 0.0:
        raise InputError(f"axle1.x_m = {xs[0]!r}: positions are measured behind the front "
                         "axle, so the front axle is at x_m = 0.")
    for i in range(1, len(xs)):
        if not xs[i] > xs[i - 1]:
            raise InputError(f"axle{i + 1}.x_m = {xs[i]!r} is not behind axle{i}.x_m = "
                             f"{xs[i - 1]!r}; list the axles from the front.")
    if roles == ("tractor", "trailer"):
        kinds = [a["body"] for a in norm["axles"]]
        if "tractor" not in kinds or "trailer" not in kinds:
            raise InputError("a tractor-semitrailer needs axles on both the tractor and the "
                             "trailer (axle body = \"tractor\" or \"trailer\").")
        first_trailer = kinds.index("trailer")
        if "tractor" in kinds[first_trailer:]:
            raise InputError("the tractor's axles must come before the trailer's; list the "
                             "axles from the front.")

    # groups
    norm["groups"] = [_group(g, i, norm["axles"]) for i, g in enumerate(data.get("groups", []))]
    names = [g["name"] for g in norm["groups"]]
    if len(set(names)) != len(names):
        raise InputError("two groups share a name; give every group its own name.")
    for a_idx, a in enumerate(norm["axles"]):
        nm = a["name"]
        if nm in names:
            raise InputError(f"axle{a_idx + 1}.name = {nm!r} is also a group's name; rename "
                             "one of them.")

    # seat
    if "seat" in data:
        seat_in = data["seat"]
        seat = _check_keys(seat_in, "seat", SEAT_KEYS, extra=("cushion",))
        if seat.pop("body", roles[0]) not in ("body", roles[0]):
            raise InputError(f"seat.body = {seat_in['body']!r}: the seat sits in the cab, on "
                             f"the {roles[0]}; remove the key or give {roles[0]!r}.")
        if "cushion" in seat_in:
            seat["cushion"] = _check_keys(seat_in["cushion"], "seat.cushion", CUSHION_KEYS)
        norm["seat"] = seat
    return _build(norm, origin)


def _group_axles(groups_in: Any) -> dict[int, str]:
    """Axle number -> group type, read before the axles are checked (a walking beam's axles
    have no suspension table)."""
    if not isinstance(groups_in, list):
        raise InputError("groups must be a list of tables ([[groups]]).")
    out: dict[int, str] = {}
    for i, g in enumerate(groups_in):
        if not isinstance(g, dict):
            raise InputError(f"groups[{i}] must be a table.")
        gtype = g.get("type")
        for k in g.get("axles", []) if isinstance(g.get("axles"), list) else []:
            if isinstance(k, int) and not isinstance(k, bool):
                if k in out:
                    raise InputError(f"axle {k} is in two groups; put it in one.")
                out[k] = gtype if isinstance(gtype, str) else ""
    return out


def _axle(a: Any, k: int, roles: tuple[str, ...], group_type: str | None) -> dict[str, Any]:
    where = f"axle{k}"
    out = _check_keys(a, where, AXLE_KEYS, extra=("tire", "suspension"))
    out.setdefault("name", where)
    if not _NAME_RE.match(out["name"]):
        raise InputError(f"{where}.name = {out['name']!r} must be letters, digits, '-' or '_'.")
    # An axle without a body, or with body = "body", hangs on the front body (the tractor).
    body = out.get("body", roles[0])
    if body == "body":
        body = roles[0]
    if body not in roles:
        raise InputError(f"{where}.body = {body!r} must be one of "
                         f"{', '.join(repr(r) for r in roles)}.")
    out["body"] = body
    if "tire" not in a:
        raise InputError(f"{where}.tire is missing; add tire = {{ radius_m = ..., k_npm = ..., "
                         "c_nspm = ... }.")
    out["tire"] = _check_keys(a["tire"], f"{where}.tire", TIRE_KEYS)
    if group_type == "walking-beam":
        if "suspension" in a:
            raise InputError(f"{where} sits on a walking beam, whose pivot spring is in the "
                             f"group; remove {where}.suspension.")
    else:
        if "suspension" not in a:
            raise InputError(f"{where}.suspension is missing; add suspension = {{ type = "
                             "\"linear\", k_npm = ..., c_nspm = ... }.")
        s = a["suspension"]
        if not isinstance(s, dict):
            raise InputError(f"{where}.suspension must be a table.")
        stype = s.get("type")
        if stype not in SUSPENSION_KEYS:
            raise InputError(f"{where}.suspension.type = {stype!r} must be one of "
                             f"{', '.join(repr(t) for t in SUSPENSION_KEYS)}.")
        keys = SUSPENSION_KEYS[stype]
        susp = {"type": stype,
                **_check_keys({k: v for k, v in s.items() if k != "type"},
                              f"{where}.suspension", keys)}
        out["suspension"] = susp
        if group_type == "air" and stype != "air":
            raise InputError(f"{where} is in an air group; give it suspension.type = \"air\".")
    return out


def _group(g: dict[str, Any], i: int, axles: list[dict[str, Any]]) -> dict[str, Any]:
    where = f"groups[{i}]"
    name = g.get("name")
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise InputError(f"{where}.name = {name!r} must be a string of letters, digits, '-' "
                         "or '_' (it names the group's measures, e.g. lsc_<name>).")
    where = f"groups.{name}"
    gtype = g.get("type")
    if gtype not in GROUP_KEYS:
        raise InputError(f"{where}.type = {gtype!r} must be one of "
                         f"{', '.join(repr(t) for t in GROUP_KEYS)}.")
    ks = g.get("axles")
    n = len(axles)
    if (not isinstance(ks, list) or len(ks) < 2
            or any(isinstance(k, bool) or not isinstance(k, int) for k in ks)):
        raise InputError(f"{where}.axles must list at least two axle numbers, e.g. [2, 3].")
    for k in ks:
        if not 1 <= k <= n:
            raise InputError(f"{where}.axles names axle {k}, but the vehicle has axles 1 to "
                             f"{n}.")
    if ks != list(range(ks[0], ks[0] + len(ks))):
        raise InputError(f"{where}.axles = {ks} must be neighbouring axles in order, e.g. "
                         "[2, 3].")
    bodies = {axles[k - 1]["body"] for k in ks}
    if len(bodies) > 1:
        raise InputError(f"{where}.axles are on different bodies; a group's axles share one.")
    if gtype in ("walking-beam", "four-spring") and len(ks) != 2:
        raise InputError(f"{where} is a {gtype} group of {len(ks)} axles; it links exactly two.")
    params = _check_keys({k: v for k, v in g.items() if k not in ("name", "type", "axles")},
                         where, GROUP_KEYS[gtype])
    xa, xb = axles[ks[0] - 1]["x_m"], axles[ks[-1] - 1]["x_m"]
    if gtype == "walking-beam":
        params.setdefault("pivot_x_m", 0.5 * (xa + xb))
        if params["pivot"] == "spring":
            for key in ("k_npm", "c_nspm"):
                if key not in params:
                    raise InputError(f"{where}.{key} is missing; a beam pivoted on a spring "
                                     "needs the spring's k_npm and c_nspm.")
        else:
            for key in ("k_npm", "c_nspm"):
                if key in params:
                    raise InputError(f"{where}.{key} is given, but the beam is pivoted on the "
                                     "body (pivot = \"body\"); remove it.")
        if not xa < params["pivot_x_m"] < xb:
            raise InputError(f"{where}.pivot_x_m = {params['pivot_x_m']!r} must lie between "
                             f"the group's axles ({xa} and {xb} m).")
    elif gtype == "four-spring":
        params.setdefault("rocker_x_m", 0.5 * (xa + xb))
        if not xa < params["rocker_x_m"] < xb:
            raise InputError(f"{where}.rocker_x_m = {params['rocker_x_m']!r} must lie between "
                             f"the group's axles ({xa} and {xb} m).")
        if "spring_half_length_m" not in params:
            half = 0.5 * (xb - xa) - params["rocker_arm_m"]
            if half <= 0.0:
                raise InputError(f"{where}.rocker_arm_m = {params['rocker_arm_m']!r} is "
                                 "longer than half the axle spread; shorten it or give "
                                 "spring_half_length_m.")
            params["spring_half_length_m"] = half
        for k in ks:
            st = axles[k - 1]["suspension"]["type"]
            if st == "air":
                raise InputError(f"{where} is a four-spring group; axle{k}.suspension.type "
                                 "must be a spring ('linear', 'progressive' or 'leaf').")
    elif gtype == "air":
        if params["interconnected"] and "pipe_conductance_m3pspa" not in params:
            raise InputError(f"{where}.pipe_conductance_m3pspa is missing; an interconnected "
                             "air group needs the pipe's conductance (m^3/s per Pa).")
        if not params["interconnected"] and "pipe_conductance_m3pspa" in params:
            raise InputError(f"{where}.pipe_conductance_m3pspa is given but interconnected is "
                             "false; set interconnected = true or remove it.")
    return {"name": name, "type": gtype, "axles": list(ks), **params}


def _build(norm: dict[str, Any], origin: str) -> Vehicle:
    if "body" in norm:
        bodies = (Body(role="body", **norm["body"]),)
    else:
        bodies = (Body(role="tractor", **norm["tractor"]),
                  Body(role="trailer", **norm["trailer"]))
    axles = []
    for i, a in enumerate(norm["axles"]):
        susp = a.get("suspension")
        axles.append(Axle(
            index=i + 1, name=a["name"], body=a["body"], x_m=a["x_m"],
            unsprung_mass_kg=a["unsprung_mass_kg"], tire=Tire(**a["tire"]),
            suspension=Suspension(**susp) if susp is not None else None,
            roll_inertia_kgm2=a.get("roll_inertia_kgm2"),
        ))
    groups = tuple(
        Group(name=g["name"], type=g["type"], axles=tuple(g["axles"]),
              params={k: v for k, v in g.items() if k not in ("name", "type", "axles")})
        for g in norm["groups"]
    )
    seat = None
    if "seat" in norm:
        s = norm["seat"]
        c = s.get("cushion")
        seat = Seat(x_m=s["x_m"], mass_kg=s["mass_kg"], k_npm=s["k_npm"], c_nspm=s["c_nspm"],
                    y_m=s.get("y_m"),
                    cushion=None if c is None else (c["mass_kg"], c["k_npm"], c["c_nspm"]))
    fw = norm.get("fifth_wheel", {}).get("roll_stiffness_nmprad", 0.0)
    return Vehicle(name=norm["name"], description=norm["description"], source=norm["source"],
                   plane=norm["plane"], bodies=bodies, axles=tuple(axles), groups=groups,
                   seat=seat, fifth_wheel_roll_nmprad=fw, origin=origin, data=norm)


# --------------------------------------------------------------------------- files and presets
def vehicles_dir() -> Path:
    """Directory of the shipped vehicle presets: ``TRUCKRIDE_VEHICLES_DIR`` if set, else the
    repository's or the installed ``vehicles/`` (`core.datadirs.shipped_dir`)."""
    return shipped_dir("vehicles", "TRUCKRIDE_VEHICLES_DIR")


def preset_names() -> list[str]:
    """Names of the shipped presets (``vehicles/<name>.toml``), the thesis truck first."""
    base = vehicles_dir()
    if not base.is_dir():
        return []
    names = sorted(p.stem for p in base.glob("*.toml") if p.is_file())
    return sorted(names, key=lambda n: (n != "thesis-truck", n))


_CACHE: dict[tuple[str, float], Vehicle] = {}


def read_vehicle_file(path: str | Path, *, origin: str | None = None) -> Vehicle:
    """Read and check a vehicle file (cached by path and modification time)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"vehicle file {p} not found; check the path.")
    key = (str(p.resolve()), p.stat().st_mtime)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: not valid TOML ({exc}); fix the syntax.") from None
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a text file; give a TOML vehicle file.") from None
    vehicle = parse_vehicle(data, source=str(p), origin=origin or str(p))
    if len(_CACHE) > 64:
        _CACHE.clear()
    _CACHE[key] = vehicle
    return vehicle


def get_preset(name: str = "thesis-truck", **overrides: Any) -> Vehicle:
    """A shipped preset (``vehicles/<name>.toml``), optionally with some fields overridden
    (canonical dotted paths or aliases, see `Vehicle.replace`).

    Raises
    ------
    InputError
        If the preset or an override is unknown, or a value is not physical.
    """
    names = preset_names()
    if not isinstance(name, str) or name not in names:
        raise InputError(f"unknown vehicle preset {name!r}; available presets: "
                         f"{', '.join(names) or '(none: set TRUCKRIDE_VEHICLES_DIR)'}.")
    base = read_vehicle_file(vehicles_dir() / f"{name}.toml", origin=name)
    return base.replace(**overrides) if overrides else base


def load_vehicle(name_or_path: str | Path, **overrides: Any) -> Vehicle:
    """A preset by name, or a vehicle file by path, optionally with overrides."""
    s = str(name_or_path)
    if s in preset_names():
        return get_preset(s, **overrides)
    p = Path(s)
    if p.suffix.lower() != ".toml" and not p.is_file():
        raise InputError(f"unknown vehicle preset {s!r} (and not a .toml file); available "
                         f"presets: {', '.join(preset_names())}; check the name.")
    base = read_vehicle_file(p)
    return base.replace(**overrides) if overrides else base

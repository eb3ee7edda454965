"""The several-track road of sweeps/tractor-semitrailer-3d.toml: regenerated bit for bit from
its script, holding the shipped medium and medium-2t tracks, and the five-axle
tractor-semitrailer in 3-D on it (its trailer wheel paths lie outside the shipped two-track
roads)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from truckride_sweep.core.errors import InputError
from truckride_sweep.model.assembly import model_of
from truckride_sweep.model.simulate import simulate
from truckride_sweep.model.vehicle import get_preset
from truckride_sweep.roads.shipped import load_road
from truckride_sweep.roads.synthesis import synthesize_road
from truckride_sweep.sweep.plan import make_plan
from truckride_sweep.sweep.spec import load_spec

SWEEPS = Path(__file__).resolve().parents[1] / "sweeps"
HERE = SWEEPS / "tractor-semitrailer-3d"


def _script():
    spec = importlib.util.spec_from_file_location("make_road", HERE / "make_road.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_study_road_regenerates_and_holds_the_shipped_tracks():
    """medium-mt.parquet is what make_road.py makes (every track to the bit); its tracks at
    +1 and -1 m are medium and medium-2t's right track, and it has a track at every wheel path
    of every preset in 3-D."""
    make = _script()
    road = load_road(HERE / "medium-mt.parquet")
    want = synthesize_road(make.settings(), name="medium-mt")
    np.testing.assert_array_equal(road.track_offsets_m, want.track_offsets_m)
    np.testing.assert_array_equal(road.tracks_m, want.tracks_m)
    np.testing.assert_array_equal(road.elevation_at(1.0), load_road("medium").elevation_m)
    np.testing.assert_array_equal(road.elevation_at(-1.0), load_road("medium-2t").right_m)
    from truckride_sweep.model.vehicle import preset_names

    offsets = set(road.track_offsets_m.tolist())
    for name in preset_names():
        paths = model_of(get_preset(name).with_plane("3d")).track_offsets_m
        assert set(paths) <= offsets, name


def test_the_five_axle_vehicle_runs_in_3d_on_it():
    """On medium-2t the trailer's wheel paths (+-1.0325 m) are outside the road: one sentence;
    on medium-mt the study's jobs run, each tire set on its own track (the per-wheel DLCs of
    the trailer's left and right wheels differ: different tracks)."""
    v = get_preset("tractor-semitrailer-5axle")
    kw = dict(plane="3d", speed_kmh=80.0, duration_s=2.0, run_in_s=1.0, dt_s=5e-4,
              record=False)
    with pytest.raises(InputError, match="lies outside"):
        simulate(v, "medium-2t", **kw)
    m = simulate(v, load_road(HERE / "medium-mt.parquet"), **kw).measures()
    # DLC = std / mean of the force: positive on a rough road; 0.5 is a sanity bound only (a
    # Gaussian force of DLC 0.5 leaves the road 2.3 % of the time, P(Z < -2), far from a
    # loaded trailer axle on a medium road). The check that matters is the run on the tracks.
    assert 0.0 < m["dlc_axle4_left"] < 0.5 and 0.0 < m["dlc_axle4_right"] < 0.5
    assert m["dlc_axle4_left"] != pytest.approx(m["dlc_axle4_right"], rel=1e-3)
    plan = make_plan(load_spec(SWEEPS / "tractor-semitrailer-3d.toml"))
    assert len(plan.jobs) == 6 and set(plan.jobs["plane"]) == {"3d"}

"""Forces along the road on two wheel paths (docs/spatial.md section 5): a 3-D job's left and
right wheels each on their own path, by hand on synthetic forces, against the pitch plane by
symmetry, mirrored by swapping the tracks, and through a sweep to the fleet tables.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from truckride_sweep.cli import app
from truckride_sweep.measures.spatial import job_spatial, spatial_measure_names
from truckride_sweep.model.simulate import simulate
from truckride_sweep.model.vehicle import get_preset
from truckride_sweep.roads.profile import RoadProfile
from truckride_sweep.roads.shipped import load_road
from truckride_sweep.sweep.execute import run_sweep
from truckride_sweep.sweep.plan import make_plan
from truckride_sweep.sweep.spec import parse_spec
from truckride_sweep.sweep.summarize import summarize

BIN_M = 0.5
AXLES = ("axle1", "axle1", "axle2", "axle2")
WHEELS = ("left", "right", "left", "right")


def test_wheel_paths_by_hand():
    """Four wheels sampled 10 times per 0.5 m bin from x = 0 (every bin whole, so every bin is
    kept), forces constant within each bin: each
    path's aggregate is the sum over its own two wheels of F^4 (numpy by hand, 1e-12), the
    job's ratio is the larger path's, per-wheel ratios and static loads are named by wheel,
    and the table carries the wheel path of every row."""
    n_bins, per_bin = 60, 10
    x = np.arange(n_bins * per_bin + 1) * (BIN_M / per_bin)  # the last sample ends bin 59
    k = np.arange(n_bins)
    level = {"left": 1.0 + 0.2 * np.sin(2 * np.pi * k / 17.0),
             "right": 1.0 + 0.1 * np.cos(2 * np.pi * k / 11.0)}
    static = np.array([30e3, 31e3, 50e3, 52e3])
    bins = np.vstack([static[j] * level[w] * (1.0 + 0.05 * j) for j, w in enumerate(WHEELS)])
    forces = np.repeat(bins, per_bin, axis=1)
    forces = np.hstack([forces, forces[:, -1:]])
    table, m = job_spatial(np.tile(x, (4, 1)), forces, static, BIN_M, axles=AXLES,
                           wheels=WHEELS)
    ratio = {}
    for w in ("left", "right"):
        rows = [j for j, s in enumerate(WHEELS) if s == w]
        agg = np.sum(bins[rows] ** 4, axis=0)
        ratio[w] = np.percentile(agg, 95.0) / np.sum(static[rows] ** 4)
        assert m[f"aggregate_p95_ratio_{w}"] == pytest.approx(ratio[w], rel=1e-12)
    assert ratio["left"] != pytest.approx(ratio["right"], rel=1e-3)
    assert m["aggregate_p95_ratio"] == max(ratio.values())
    for j, (a, w) in enumerate(zip(AXLES, WHEELS, strict=True)):
        assert m[f"aggregate_p95_ratio_{a}_{w}"] == pytest.approx(
            np.percentile((bins[j] / static[j]) ** 4, 95.0), rel=1e-12)
        assert m[f"static_load_{a}_{w}_n"] == static[j]
    assert list(m) == spatial_measure_names(2, ("left", "right"))
    df = pd.DataFrame(table)
    assert df.groupby(["axle", "wheel"]).size().to_dict() == {
        (a, w): n_bins for a, w in zip(AXLES, WHEELS, strict=True)}
    with pytest.raises(Exception, match="every row or for none"):
        job_spatial(np.tile(x, (2, 1)), forces[:2], static[:2], BIN_M, axles=AXLES[:2],
                    wheels=("left", None))


def _spatial(result):
    positions, forces, static, axles, wheels = result.wheel_tracks()
    return job_spatial(positions, forces, static, BIN_M, axles=axles, wheels=wheels)[1]


def test_symmetric_3d_paths_equal_the_pitch_plane():
    """The thesis truck in 3-D on identical tracks with axle-level excitations (each wheel
    half the m e): each wheel carries half its axle's force and half its static load, so
    each path's aggregate ratio, each wheel's ratio and the WSF equal the pitch plane's
    (to 1e-9: (F/2)^4 / (P/2)^4 = F^4 / P^4)."""
    kw = dict(speed_kmh=80.0, duration_s=20.0, run_in_s=1.0, me_axle2_kgm=0.8,
              runout_axle2_m=1e-3)
    with pytest.warns(UserWarning, match="one track"):
        r3 = simulate(get_preset("thesis-truck"), "medium", plane="3d", **kw)
    rp = simulate(get_preset("thesis-truck"), "medium", plane="pitch", **kw)
    _, f3, s3, _, w3 = r3.wheel_tracks()
    _, fp, sp_, _, wp = rp.wheel_tracks()
    assert w3 == ("left", "right", "left", "right") and wp == (None, None)
    np.testing.assert_allclose(f3[0::2], 0.5 * fp, rtol=1e-9)
    np.testing.assert_allclose(s3[1::2], 0.5 * sp_, rtol=1e-12)
    m3, mp = _spatial(r3), _spatial(rp)
    for w in ("left", "right"):
        assert m3[f"aggregate_p95_ratio_{w}"] == pytest.approx(mp["aggregate_p95_ratio"],
                                                               rel=1e-9)
        for a in ("axle1", "axle2"):
            assert m3[f"aggregate_p95_ratio_{a}_{w}"] == pytest.approx(
                mp[f"aggregate_p95_ratio_{a}"], rel=1e-9)
    assert m3["wsf"] == pytest.approx(mp["wsf"], rel=1e-9)
    assert m3["spatial_length_m"] == mp["spatial_length_m"] > 300.0


def test_swapping_the_tracks_swaps_the_paths():
    """medium-2t and the same road with its tracks swapped: the left path's measures of one
    are the right path's of the other (1e-9), and the two paths of medium-2t differ (so the
    swap is seen)."""
    road = load_road("medium-2t")
    swapped = RoadProfile.two_track("medium-2t-swapped", road.spacing_m, road.right_m,
                                    road.left_m, road.track_width_m)
    kw = dict(speed_kmh=80.0, duration_s=20.0, run_in_s=1.0, plane="3d", me_axle2_kgm=0.8)
    a = _spatial(simulate(get_preset("thesis-truck"), road, **kw))
    b = _spatial(simulate(get_preset("thesis-truck"), swapped, **kw))
    assert a["aggregate_p95_ratio_left"] != pytest.approx(a["aggregate_p95_ratio_right"],
                                                          rel=1e-3)
    for left, right in (("left", "right"), ("right", "left")):
        assert b[f"aggregate_p95_ratio_{left}"] == pytest.approx(
            a[f"aggregate_p95_ratio_{right}"], rel=1e-9)
        assert b[f"aggregate_p95_ratio_axle2_{left}"] == pytest.approx(
            a[f"aggregate_p95_ratio_axle2_{right}"], rel=1e-9)
    assert b["aggregate_p95_ratio"] == pytest.approx(a["aggregate_p95_ratio"], rel=1e-9)


SPEC_3D = """
name = "sp3"
[simulation]
plane = "3d"
duration_s = 3.0
spatial_bin_m = 0.5
[vehicle]
preset = "thesis-truck"
[grid]
speed_kmh = [60, 80]
road = "medium-2t"
me_axle2_left_kgm = 0.8
unbalance_phase_axle2_right_deg = 180.0
"""


def test_a_3d_sweep_has_wheel_paths_in_its_tables_and_fleet(tmp_path):
    """A two-job 3-D sweep with forces along the road: spatial.parquet holds each wheel's
    bins with its path, the metrics hold the per-path and per-wheel columns, the fleet table
    has one row per wheel path whose ratio equals the one recomputed from the Parquet files
    with pandas (each path's wheels only; 1e-12), and `sweep report` shows both paths with a
    figure each."""
    out = tmp_path / "sp3"
    run_sweep(make_plan(parse_spec(SPEC_3D)), out, n_jobs=1, progress=False)
    s = pd.read_parquet(out / "spatial.parquet")
    m = pd.read_parquet(out / "metrics.parquet").set_index("job_id")
    assert (m["status"] == "ok").all()
    assert set(s["wheel"]) == {"left", "right"} and set(s["axle"]) == {"axle1", "axle2"}
    for c in ("aggregate_p95_ratio_left", "aggregate_p95_ratio_axle2_right",
              "static_load_axle1_left_n"):
        assert m[c].notna().all(), c
    fleet = summarize(out, write=False).tables["sp3_fleet"].set_index("wheel")
    assert sorted(fleet.index) == ["left", "right"]
    for w in ("left", "right"):
        side = s[s["wheel"] == w]
        wide = side.pivot_table(index="x_m", columns=["job_id", "axle"],
                                values="force_n").dropna()
        agg = sum(0.5 * (wide[j] ** 4).sum(axis=1) for j in m.index)
        static = sum(0.5 * sum(m.loc[j, f"static_load_{a}_{w}_n"] ** 4
                               for a in ("axle1", "axle2")) for j in m.index)
        ratio = agg / static
        assert fleet.loc[w, "n_bins"] == len(ratio)
        assert fleet.loc[w, "aggregate_p95_ratio"] == pytest.approx(
            np.percentile(ratio, 95.0), rel=1e-12)
    res = CliRunner().invoke(app, ["report", str(out)])
    assert res.exit_code == 0, res.output
    html = (out / "report.html").read_text()
    for w in ("left", "right"):
        assert f"medium-2t ({w} wheel path)" in html
        assert f"spatial_aggregate_medium-2t_{w}" in html

"""Tests of the `sweep roads` commands (list, show, generate), driven through typer's CliRunner."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from truckride_sweep.cli import app
from truckride_sweep.roads import roughness
from truckride_sweep.roads.roughness import iri_mkm, roughness_index_mkm
from truckride_sweep.roads.shipped import load_road, shipped_road_names

runner = CliRunner()


def _run(*args):
    return runner.invoke(app, ["roads", *args])


def test_roads_list_shows_every_shipped_road_with_ri_and_iri():
    res = _run("list")
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    assert "RI_m/km" in lines[0] and "IRI_m/km" in lines[0] and "ISO" in lines[0]
    for name in shipped_road_names():
        row = next(line for line in lines if line.split()[0] == name)
        ri = float(row.split()[3])
        assert ri == pytest.approx(roughness_index_mkm(load_road(name)), abs=5e-4)
    smooth = next(line for line in lines if line.startswith("smooth"))
    assert smooth.split()[3] == "1.590"


def test_roads_show_prints_segments_and_band_table_and_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = _run("show", "cz-sorel-1")
    assert res.exit_code == 0, res.output
    assert "IRI per 100 m segment" in res.output
    assert "3.298" in res.output  # first 100 m segment (the authors' code: 3.2985, roads/README.md)
    assert "band_centre_cpm" in res.output
    assert "PSD figure" not in res.output
    assert list(tmp_path.iterdir()) == []


def test_roads_show_plot_draws_the_psd_of_roads_roughness(tmp_path, monkeypatch):
    """With --plot FILE the figure is written there, and the curve it draws is the profile's
    PSD from `roughness.profile_psd` (exactly)."""
    drawn = []
    original = roughness.psd_figure

    def spy(*args, **kwargs):
        drawn.append(original(*args, **kwargs))
        return drawn[-1]

    monkeypatch.setattr(roughness, "psd_figure", spy)
    monkeypatch.chdir(tmp_path)
    png = tmp_path / "sub" / "cz.png"
    res = _run("show", "cz-sorel-1", "--plot", str(png))
    assert res.exit_code == 0, res.output
    assert f"PSD figure: {png}" in res.output
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["cz.png", "sub"]
    psd = roughness.profile_psd(load_road("cz-sorel-1"))
    (fig,) = drawn
    line = fig.axes[0].get_lines()[0]
    np.testing.assert_array_equal(line.get_xdata(), psd["wavenumber_cpm"].to_numpy())
    np.testing.assert_array_equal(line.get_ydata(), psd["psd_m3"].to_numpy())


def test_roads_show_a_file_with_units(tmp_path):
    f = tmp_path / "mm.txt"
    f.write_text("".join(f"{i * 0.5} {((i * 7) % 5) * 1.0}\n" for i in range(100)))
    res = _run("show", str(f), "--units", "mm")
    assert res.exit_code == 0, res.output
    assert res.output.splitlines()[1].split()[0] == "mm"


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".erd"])
def test_roads_generate_to_a_target_and_read_back(tmp_path, suffix):
    out = tmp_path / f"g{suffix}"
    res = _run("generate", "--target-ri", "3.0", "--length-m", "120", "--seed", "5", "-o", str(out))
    assert res.exit_code == 0, res.output
    road = load_road(out)
    assert roughness_index_mkm(road) == pytest.approx(3.0, rel=1e-9)
    assert road.length_m == pytest.approx(120.0)


def test_roads_generate_by_class_and_target_iri(tmp_path):
    out = tmp_path / "c.parquet"
    res = _run("generate", "--class", "C", "--length-m", "80", "--seed", "2", "-o", str(out))
    assert res.exit_code == 0, res.output
    assert load_road(out).metadata["gd_n0_m3"] == pytest.approx(256e-6)
    out2 = tmp_path / "i.csv"
    res = _run("generate", "--target-iri", "2.0", "--length-m", "100", "-o", str(out2))
    assert res.exit_code == 0, res.output
    assert iri_mkm(load_road(out2)) == pytest.approx(2.0, rel=1e-9)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["show", "no-such-road"], "neither a shipped road"),
        (["generate", "--target-ri", "2", "--target-iri", "2", "-o", "x.csv"], "not both"),
        (["generate", "-o", "x.csv"], "give --class"),
        (["generate", "--class", "Q", "-o", "x.csv"], "class must be one of A-H"),
        (["generate", "--class", "A", "-o", "x.xlsx"], "unknown format"),
    ],
)
def test_roads_commands_report_bad_input_with_exit_code_2(args, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = _run(*args)
    assert res.exit_code == 2
    assert message in res.output
    assert "Traceback" not in res.output
    assert not list(tmp_path.iterdir())


def test_roads_show_bad_file_names_the_line(tmp_path):
    f = tmp_path / "bad.csv"
    f.write_text("distance_m,elevation_m\n0,1\n0.1,nan\n")
    res = _run("show", str(f))
    assert res.exit_code == 2
    assert "bad.csv line 3" in res.output


# --------------------------------------------------------------------------- tracks
def _rows(output: str, name: str) -> list[list[str]]:
    return [line.split() for line in output.splitlines() if line.split()[:1] == [name]]


def test_roads_list_gives_a_row_per_track():
    """A multi-track road has one row per track, the reference track first; its RI is that
    track's (roads.roughness on the track itself)."""
    res = _run("list")
    assert res.exit_code == 0, res.output
    assert res.output.splitlines()[0].split()[-1] == "track"
    rows = _rows(res.output, "medium-2t")
    assert [r[-2:] for r in rows] == [["left", "(ref)"], ["m", "right"]]
    road = load_road("medium-2t")
    for row, j in zip(rows, (1, 0), strict=True):
        assert float(row[3]) == pytest.approx(roughness_index_mkm(road.track(j)), abs=5e-4)
    assert len(_rows(res.output, "handmade_straight")) == 7
    assert _rows(res.output, "medium")[0][-1] == "-"


def test_roads_show_prints_figures_per_track_and_the_coherence():
    res = _run("show", "medium-2t")
    assert res.exit_code == 0, res.output
    out = res.output
    assert len(_rows(out, "medium-2t")) == 2
    assert "iri_left_mkm  iri_right_mkm" in out
    assert "ISO 8608 of track left" in out and "ISO 8608 of track right" in out
    assert "Coherence of the two tracks" in out and "model_msc" in out
    res = _run("show", "halfround_6in")
    assert res.exit_code == 0, res.output
    assert "3 tracks at y = -3, +0, +3 m" in res.output
    assert "obstacle" in res.output


def test_roads_show_track_options(tmp_path):
    """--track-width-m for a left/right file without it; --channels for an ERD file;
    --offsets and --no-fill-nan for an OpenCRG file (a NaN on a wheel path used: exit 2)."""
    f = tmp_path / "lr.csv"
    f.write_text("distance_m,left_m,right_m\n"
                 + "".join(f"{i * 0.5},{(i % 3) * 1e-3},{(i % 5) * 1e-3}\n" for i in range(60)))
    assert _run("show", str(f)).exit_code == 2
    res = _run("show", str(f), "--track-width-m", "1.8")
    assert res.exit_code == 0, res.output
    assert "y=+0.900 m left (ref)" in res.output
    e = tmp_path / "two.erd"
    e.write_text("ERDFILEV2.00\n    2,     40,     -1,      1,      5, 0.5,     -1,\n"
                 "TITLE   t\nEND\n" + "".join(f"{i % 3} {i % 4}\n" for i in range(40)))
    res = _run("show", str(e), "--channels", "-0.9=1,+0.9=0")
    assert res.exit_code == 0, res.output
    assert "2 tracks at y = -0.9, +0.9 m" in res.output
    res = _run("show", str(e), "--channels", "left=0,right=2", "--track-width-m", "2")
    assert res.exit_code == 2 and "names channel 2, which is not one" in res.output
    res = _run("show", "handmade_straight", "--offsets", "-1.2,0.9", "--no-fill-nan")
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1
    assert "u = 7 m, v = -1.5 m" in res.output
    res = _run("show", "handmade_straight", "--offsets", "-0.9,0.9", "--no-fill-nan")
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("suffix", [".parquet", ".crg"])
def test_roads_generate_two_tracks(tmp_path, suffix):
    """--tracks 2: the left track is the single-track road of the same options, bit for bit;
    the right one is another; --coherence-scale 0 and the exponential model too."""
    common = ["--class", "C", "--length-m", "300", "--seed", "9"]
    one, two = tmp_path / "one.parquet", tmp_path / f"two{suffix}"
    assert _run("generate", *common, "-o", str(one)).exit_code == 0
    res = _run("generate", *common, "--tracks", "2", "--track-width-m", "2.0", "--coherence",
               "isotropic", "-o", str(two))
    assert res.exit_code == 0, res.output
    assert "left (ref)" in res.output and "right" in res.output
    single, pair = load_road(one), load_road(two)
    assert pair.track_width_m == 2.0
    assert pair.left_m.tobytes() == single.elevation_m.tobytes()
    assert not np.array_equal(pair.right_m, pair.left_m)
    for extra in (["--coherence-scale", "0"], ["--coherence", "exponential",
                                               "--coherence-rho", "3.6"]):
        res = _run("generate", *common, "--tracks", "2", "--track-width-m", "2.0", *extra,
                   "-o", str(tmp_path / "x.csv"))
        assert res.exit_code == 0, res.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--coherence-scale", "0.5"], "--coherence-scale applies to two tracks; add --tracks 2"),
        (["--tracks", "3"], "--tracks must be 1 or 2"),
        (["--tracks", "2"], "needs track_width_m"),
        (["--tracks", "2", "--track-width-m", "2", "--coherence", "exponential"],
         "needs coherence_rho"),
    ],
)
def test_roads_generate_bad_track_options(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    res = _run("generate", "--class", "A", "-o", "x.csv", *args)
    assert res.exit_code == 2 and message in res.output
    assert "Traceback" not in res.output and not list(tmp_path.iterdir())


def _coherence_rows(output: str) -> dict[float, list[float]]:
    """The coherence table `roads show` prints: band centre -> [n_bins, msc, model, ...]."""
    lines = output.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Coherence of the two"))
    rows = {}
    for line in lines[start + 2:]:
        if not line.strip():
            break
        values = [float(v) for v in line.split()]
        rows[values[0]] = values[1:]
    return rows


def test_roads_show_coherence_is_scipys_and_the_isotropic_model():
    """medium-2t: the printed msc of each octave band is the band mean of
    scipy.signal.coherence (Hann, 100 m segments, 50 % overlap, linear detrend) of the left
    and right tracks, and model_msc the band mean of (2 pi n B K_1(2 pi n B))^2, B = 2 m,
    computed here with scipy.special.kv; both to the 3 significant digits printed."""
    from scipy.signal import coherence
    from scipy.special import kv

    res = _run("show", "medium-2t")
    assert res.exit_code == 0, res.output
    assert "against the isotropic model" in res.output
    rows = _coherence_rows(res.output)
    assert sorted(rows) == [0.025, 0.05, 0.1, 0.2, 0.4, 0.8, 1.6]
    road = load_road("medium-2t")
    n, msc = coherence(road.left_m, road.right_m, fs=20.0, window="hann", nperseg=2000,
                       noverlap=1000, detrend="linear")
    for centre, (n_bins, measured, model, expected, sd) in rows.items():
        sel = (n >= centre / np.sqrt(2)) & (n < centre * np.sqrt(2))
        assert n_bins == sel.sum()
        x = 2 * np.pi * n[sel] * 2.0
        assert measured == pytest.approx(float(f"{np.mean(msc[sel]):.3g}"), rel=1e-12)
        assert model == pytest.approx(float(f"{np.mean((x * kv(1, x)) ** 2):.3g}"), rel=1e-12)
        assert model <= expected and 0 < sd < 0.2


def test_roads_show_two_track_file_without_a_model_and_a_short_one(tmp_path):
    """A user's left/right CSV records no coherence model: it is compared with the isotropic
    one (w = 2) at its track width, and says so; a road too short for 4 Welch segments gets a
    sentence instead of a table of ones."""
    rng = np.random.default_rng(3)
    n = 8001  # 400 m at 0.05 m: 7 segments of 100 m
    left, right = (np.cumsum(rng.standard_normal((2, n)), axis=1) * 1e-4).tolist()
    f = tmp_path / "lr.csv"
    f.write_text("# track_width_m = 1.8\ndistance_m,left_m,right_m\n"
                 + "".join(f"{0.05 * i!r},{left[i]!r},{right[i]!r}\n" for i in range(n)))
    res = _run("show", str(f))
    assert res.exit_code == 0, res.output
    assert "tracks 1.8 m apart" in res.output
    assert "against the isotropic model (w = 2), not recorded for this road" in res.output
    assert _coherence_rows(res.output)
    g = tmp_path / "short.csv"
    g.write_text("# track_width_m = 1.8\ndistance_m,left_m,right_m\n"
                 + "".join(f"{0.05 * i!r},{left[i]!r},{right[i]!r}\n" for i in range(4001)))
    res = _run("show", str(g))
    assert res.exit_code == 0, res.output
    assert "Coherence of the two tracks: not estimated, the road gives 3 Welch" in res.output


def test_roads_generate_two_tracks_prints_both_tracks_and_their_coherence(tmp_path):
    res = _run("generate", "--class", "C", "--length-m", "800", "--seed", "4", "--tracks", "2",
               "--track-width-m", "1.9", "-o", str(tmp_path / "c.parquet"))
    assert res.exit_code == 0, res.output
    assert len(_rows(res.output, "iso8608-C-4-2t")) == 2
    assert "tracks 1.9 m apart" in res.output and "against the isotropic model:" in res.output
    assert len(_coherence_rows(res.output)) == 7


def test_roads_generate_several_tracks(tmp_path):
    """--track-offsets-m writes a road with a track at each offset whose first track is the
    one-track road of the same options (bit for bit, read back from Parquet); a bad offset
    or a mix with --tracks 2 is one sentence and exit code 2."""
    common = ["--class", "C", "--length-m", "400", "--seed", "6"]
    res = _run("generate", *common, "--track-offsets-m", "1.0,-1.0,0.4",
               "-o", str(tmp_path / "m.parquet"))
    assert res.exit_code == 0, res.output
    assert len(_rows(res.output, "iso8608-C-6-3t")) == 3
    one = _run("generate", *common, "-o", str(tmp_path / "one.parquet"))
    assert one.exit_code == 0, one.output
    many = load_road(tmp_path / "m.parquet")
    assert list(many.track_offsets_m) == [-1.0, 0.4, 1.0]
    np.testing.assert_array_equal(many.elevation_at(1.0),
                                  load_road(tmp_path / "one.parquet").elevation_m)
    for extra, match in ((["--track-offsets-m", "1.0,x"], "--track-offsets-m expects"),
                         (["--track-offsets-m", "1,-1", "--tracks", "2", "--track-width-m", "2"],
                          "not both")):
        bad = _run("generate", *common, *extra, "-o", str(tmp_path / "bad.parquet"))
        assert bad.exit_code == 2 and match in bad.output, bad.output
        assert not (tmp_path / "bad.parquet").exists()

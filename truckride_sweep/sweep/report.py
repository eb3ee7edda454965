"""One self-contained HTML page for a whole sweep (``sweep report DIR`` writes DIR/report.html):
what was run, its roads and failures, and per group the key measures against the swept axes
(PNG figures embedded as base64, and tables), the change against the baseline, PSD figures,
road damage along the road (fleet aggregate force, repeatability) when the sweep stored forces
along the road, and for replicated or designed sweeps the intervals and sensitivity indices.
Built with the standard library's `html.escape`; no script, no style sheet or image outside the
file.
"""

from __future__ import annotations

import base64
import html
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from truckride_sweep import __version__
from truckride_sweep.core.atomic import write_text
from truckride_sweep.core.errors import InputError
from truckride_sweep.measures.metrics import MEASURES, describe_measure
from truckride_sweep.measures.spatial import spatial_measures_doc
from truckride_sweep.roads.roughness import road_summary
from truckride_sweep.roads.shipped import load_road, shipped_road_names
from truckride_sweep.sweep.figures import BAR_DPI, png_bytes, sensitivity_figure
from truckride_sweep.sweep.fleet import road_label
from truckride_sweep.sweep.labels import plain_value
from truckride_sweep.sweep.plan import in_group, road_sha256
from truckride_sweep.sweep.replicates import realize_road
from truckride_sweep.sweep.results import METRICS_FILE, read_metadata, read_metrics, slug
from truckride_sweep.sweep.sensitivity import SENSITIVITY_DIR, sensitivity
from truckride_sweep.sweep.summarize import (
    KEY_MEASURES,
    SPATIAL_KEY_MEASURES,
    GroupSummary,
    Summary,
    draw_figures,
    summarize,
    table_measures,
)

REPORT_FILE = "report.html"
#: Measures whose sensitivity indices the report computes when none are stored, and draws.
HEADLINE_MEASURES: tuple[str, ...] = ("dlc_f", "dlc_r", "rms_bounce_wk_ms2")
#: Simulation settings listed under "What was run", with their column in the metrics.
SETTINGS: tuple[str, ...] = ("dt_s", "duration_s", "run_in_s", "taper_m", "tire_model",
                             "driver_offset_m", "spatial_bin_m")
#: Tables longer than this are folded (a click opens them).
OPEN_ROWS = 30
#: Short names of a group's parts in the table of contents.
NAV_LABELS = {"overview": "key measures", "figures": "figures", "table": "table",
              "change": "change vs baseline", "stats": "means and intervals",
              "comparisons": "comparisons", "distribution": "distribution", "psd": "PSDs",
              "spatial": "along the road", "sensitivity": "sensitivity"}
#: Every measure's "unit: description": the ride measures and those along the road (for
#: vehicles of up to 12 axles).
DESCRIBED: dict[str, str] = {**spatial_measures_doc(12), **MEASURES}


@dataclass
class Report:
    """What `build_report` wrote."""

    path: Path
    n_bytes: int
    n_figures: int
    build_s: float
    notes: list[str] = field(default_factory=list)


def build_report(
    results_dir: str | Path,
    *,
    out: str | Path | None = None,
    n_jobs: int = -1,
    with_sensitivity: bool = True,
    num_resamples: int = 1000,
    notify: Callable[[str], None] | None = None,
) -> Report:
    """Write the report of a finished sweep.

    Parameters
    ----------
    results_dir : path
        Results directory holding ``metrics.parquet`` (and ``psd.parquet``).
    out : path, optional
        The HTML file; default ``results_dir/report.html``.
    n_jobs : int
        Processes drawing figures; -1 for every core.
    with_sensitivity : bool
        Include the sensitivity indices of replicated and designed groups: those stored in
        ``DIR/sensitivity/indices.parquet`` by ``sweep sensitivity`` when newer than the
        metrics, else computed for `HEADLINE_MEASURES` (and stored there, as
        ``sweep sensitivity`` would).
    num_resamples : int
        Bootstrap resamples when the indices are computed.
    notify : callable, optional
        Called with one line before a long step.
    """
    t0 = time.perf_counter()
    rdir = Path(results_dir)
    if not (rdir / METRICS_FILE).is_file():
        raise InputError(f"{rdir / METRICS_FILE} not found; run the sweep first.")
    notes: list[str] = []
    meta = read_metadata(rdir / METRICS_FILE)
    metrics = read_metrics(rdir)
    summary = summarize(rdir, write=False)
    figures = draw_figures(summary, n_jobs)
    indices, sens_text = None, ""
    if with_sensitivity and any(_analysable(g) for g in summary.groups.values()):
        indices, sens_text = _indices(rdir, metrics, num_resamples, notify, notes)
    page = _Page()
    page.add_run(meta, metrics, rdir)
    page.add_roads(metrics, meta)
    page.add_failures(metrics, summary)
    for g in summary.groups.values():
        g_indices = None if indices is None else indices[indices["group"] == g.name]
        page.add_group(g, summary, metrics, figures.get(g.name, {}), g_indices, sens_text)
    text = page.render(meta, rdir, notes)
    path = Path(out) if out is not None else rdir / REPORT_FILE
    write_text(path, text)
    return Report(path=path, n_bytes=path.stat().st_size, n_figures=page.n_figures,
                  build_s=time.perf_counter() - t0, notes=notes)


def _analysable(g: GroupSummary) -> bool:
    return g.kind == "design" or (g.kind == "replicated" and g.info["replicates"]["n"] > 1)


def _indices(rdir: Path, metrics: pd.DataFrame, num_resamples: int,
             notify: Callable[[str], None] | None,
             notes: list[str]) -> tuple[pd.DataFrame | None, str]:
    """Stored sensitivity indices if fresh, else computed ones; and where they come from."""
    stored = rdir / SENSITIVITY_DIR / "indices.parquet"
    if stored.is_file() and stored.stat().st_mtime >= (rdir / METRICS_FILE).stat().st_mtime:
        m = read_metadata(stored)
        return pd.read_parquet(stored), (
            f"from {SENSITIVITY_DIR}/indices.parquet ({m.get('num_resamples', '?')} bootstrap "
            f"resamples, seed {m.get('seed', '?')})")
    measures = [m for m in HEADLINE_MEASURES if m in metrics.columns]
    if notify is not None:
        notify(f"computing the sensitivity indices of {', '.join(measures)} "
               f"({num_resamples} bootstrap resamples) into {rdir / SENSITIVITY_DIR}")
    try:
        res = sensitivity(rdir, measures=measures, figures=False, num_resamples=num_resamples)
    except InputError as exc:
        notes.append(f"no sensitivity indices: {exc}")
        return None, ""
    notes.extend(res.notes)
    return res.indices, (f"computed for this report ({num_resamples} bootstrap resamples, "
                         f"seed 0); `sweep sensitivity` gives every measure")


# --------------------------------------------------------------------------- formatting
def esc(v: Any) -> str:
    return html.escape(str(v), quote=True)


def num(v: Any, digits: int = 4) -> str:
    """A number to `digits` significant digits; ``-`` when missing or not finite."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return esc(v)
    return "-" if not math.isfinite(f) else f"{f:.{digits}g}"


def pct(v: Any) -> str:
    """A percent change to one decimal, with its sign."""
    f = float(v)
    return "-" if not math.isfinite(f) else f"{f:+.1f}"


def pm(mean: Any, low: Any, high: Any) -> str:
    """``mean ± half-width`` of an interval."""
    m, lo, hi = float(mean), float(low), float(high)
    if not math.isfinite(m):
        return "-"
    half = (hi - lo) / 2.0
    return f"{m:.4g} ± {half:.2g}" if math.isfinite(half) else f"{m:.4g}"


def described(measure: str) -> str:
    """"unit: description" of a measure: `DESCRIBED`, else the per-axle, group and seat ones
    (`metrics.describe_measure`); "" for an unknown name."""
    return DESCRIBED.get(measure) or describe_measure(measure)


def unit_of(measure: str) -> str:
    """Unit of a measure (``1`` for a ratio), from its description (`described`)."""
    base = measure[:-4] if measure.endswith("_pct") else measure
    text = described(base)
    return "%" if measure.endswith("_pct") else (text.split(":", 1)[0] if ":" in text else "")


def table(columns: list[tuple[str, str]], rows: list[tuple[dict[str, str], list[str]]],
          *, cls: str = "") -> str:
    """An HTML table. `columns` are (column name, header text); each row is (attributes of the
    ``tr``, cell texts, already escaped). The column name is the header's ``data-col``."""
    head = "".join(f'<th data-col="{esc(c)}" title="{esc(described(c) or c)}">{h}</th>'
                   for c, h in columns)
    body = "".join(
        "<tr" + "".join(f' {k}="{esc(v)}"' for k, v in attrs.items()) + ">"
        + "".join(f"<td>{c}</td>" for c in cells) + "</tr>"
        for attrs, cells in rows)
    return (f'<div class="scroll"><table class="{cls}"><thead><tr>{head}</tr></thead>'
            f"<tbody>{body}</tbody></table></div>")


def folded(title: str, body: str, n_rows: int, *, open_: bool | None = None) -> str:
    is_open = n_rows <= OPEN_ROWS if open_ is None else open_
    return (f"<details{' open' if is_open else ''}><summary>{title}</summary>{body}"
            "</details>")


def png_size(png: bytes) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk."""
    return int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")


def header(col: str) -> str:
    unit = unit_of(col)
    return esc(col) + (f' <span class="u">({esc(unit)})</span>' if unit else "")


# --------------------------------------------------------------------------- the page

class _Page:
    """The report's sections, in order, and its table of contents."""

    def __init__(self) -> None:
        self.sections: list[str] = []
        self.toc: list[tuple[str, str, list[tuple[str, str]]]] = []
        self.n_figures = 0

    def section(self, anchor: str, title: str, body: str,
                sub: list[tuple[str, str]] | None = None, level: int = 2) -> None:
        self.sections.append(f'<section id="{esc(anchor)}"><h{level}>{esc(title)}</h{level}>'
                             f"{body}</section>")
        self.toc.append((anchor, title, sub or []))

    def figure(self, png: bytes, caption: str) -> str:
        self.n_figures += 1
        w, h = png_size(png)
        data = base64.b64encode(png).decode("ascii")
        return (f'<figure><img src="data:image/png;base64,{data}" width="{w}" height="{h}" '
                f'alt="{esc(caption)}" loading="lazy"></figure>')

    # ----------------------------------------------------------------------- run
    def add_run(self, meta: dict[str, Any], metrics: pd.DataFrame, rdir: Path) -> None:
        n_failed = int((metrics["status"] != "ok").sum())
        facts = [
            ("sweep", meta.get("sweep", rdir.name)),
            ("description", meta.get("description", "")),
            ("spec", meta.get("spec_source", "")),
            ("jobs", f"{len(metrics)} ({len(metrics) - n_failed} ok, {n_failed} failed)"),
            ("model version", meta.get("model_version", "")),
            ("package", f"{meta.get('package', '')} {meta.get('package_version', '')}"),
            ("host", meta.get("host", "")),
            ("platform", meta.get("platform", "")),
            ("python / numpy", f"{meta.get('python', '')} / {meta.get('numpy', '')}"),
        ]
        body = _facts(facts)
        timings = meta.get("timings") or {}
        if timings:
            body += "<h3>Timings (last run)</h3>" + _facts(list(timings.items()))
        body += "<h3>Simulation settings</h3>" + _facts(
            [(s, _values(metrics[s], s)) for s in SETTINGS if s in metrics.columns]
            + [("PSDs stored", "yes" if meta.get("psd") else "no")])
        self.section("run", "What was run", body)
        self._vehicle(metrics)
        self._measures(meta, metrics)
        self._specs(meta)

    def _vehicle(self, metrics: pd.DataFrame) -> None:
        presets = ", ".join(sorted(map(str, metrics["vehicle_preset"].unique())))
        fields = [c for c in metrics.columns if c.startswith("vehicle.")]
        rows = [({}, [esc(c[len("vehicle."):]), esc(_values(metrics[c], c))]) for c in fields]
        body = (f"<p>Preset <b>{esc(presets)}</b>; its parameters as run (several values: "
                "a swept parameter).</p>"
                + table([("parameter", "parameter"), ("value", "value")], rows, cls="t"))
        self.section("vehicle", "Vehicle", body)

    def _measures(self, meta: dict[str, Any], metrics: pd.DataFrame) -> None:
        stored = meta.get("measures") or {}
        texts = {**DESCRIBED, **stored}
        shown = [m for m in KEY_MEASURES + SPATIAL_KEY_MEASURES if m in texts
                 and (m in KEY_MEASURES or m in stored)]
        # A vehicle of more axles, with groups or a seat: the per-axle, group and seat
        # measures of its tables too.
        shown += [m for m in table_measures(metrics) if m not in shown and described(m)]
        rows = [({"data-measure": m}, [esc(m), esc(unit_of(m)),
                                        esc((texts.get(m) or described(m)).split(": ", 1)[-1])])
                for m in shown]
        body = ("<p>The key measures of the tables and figures, over the metric window after "
                "the run-in (docs/model.md section 7); every other measure is a column of "
                "<code>metrics.parquet</code>.</p>"
                + table([("measure", "measure"), ("unit", "unit"), ("meaning", "meaning")],
                        rows, cls="t wrap"))
        self.section("measures", "Measures", body)

    def _specs(self, meta: dict[str, Any]) -> None:
        texts: dict[str, str] = meta.get("spec_texts") or {}
        top = meta.get("spec_source", "")
        order = sorted(texts, key=lambda k: (k != top, k))
        body = "".join(folded(f"<code>{esc(k)}</code>", f"<pre>{esc(texts[k])}</pre>", 0,
                              open_=k == top) for k in order)
        self.section("spec", "Spec", body or "<p>No spec text stored.</p>")

    # ----------------------------------------------------------------------- roads
    def add_roads(self, metrics: pd.DataFrame, meta: dict[str, Any]) -> None:
        spec_dirs = [Path(p).parent for p in (meta.get("spec_texts") or {})]
        rows = []
        for name, g in metrics.groupby("road", sort=False):
            summaries, missing = [], 0
            for sha, jobs in g.groupby("road_sha256", sort=False):
                profile = _road_profile(str(name), str(jobs["road_ref"].iloc[0]), spec_dirs)
                if profile is None or road_sha256(profile) != sha:
                    missing += 1
                    continue
                summaries.append(road_summary(profile))
            groups = sorted({x for gs in g["groups"] for x in gs})
            n_real = g["road_sha256"].nunique()
            cells = [esc(name), esc(summaries[0]["kind"] if summaries else "-"),
                     str(n_real)]
            for key in ("length_m", "spacing_m", "ri_mkm", "iri_mkm"):
                cells.append(_range([s[key] for s in summaries]))
            cells.append(esc(", ".join(sorted({s["iso_class"] for s in summaries})) or "-"))
            cells += [str(len(g)), esc(", ".join(groups))]
            if missing:
                cells[1] += (f' <span class="warn">({missing} profile(s) not found or '
                             "changed since the run)</span>")
            rows.append(({"data-road": str(name)}, cells))
        cols = [("road", "road"), ("kind", "kind"), ("profiles", "profiles"),
                ("length_m", "length (m)"), ("spacing_m", "spacing (m)"),
                ("ri_mkm", "RI (m/km)"), ("iri_mkm", "IRI (m/km)"),
                ("iso_class", "ISO 8608 class"), ("jobs", "jobs"), ("groups", "groups")]
        body = ("<p>RI: the thesis's roughness index (eq. 3.1); IRI: ASTM E1926, both from "
                "<code>roads.roughness</code>. A replicated road has one profile per "
                "realization (ranges shown).</p>" + table(cols, rows, cls="t"))
        self.section("roads", "Roads", body)

    # ----------------------------------------------------------------------- failures
    def add_failures(self, metrics: pd.DataFrame, summary: Summary) -> None:
        failed = metrics[metrics["status"] != "ok"]
        if failed.empty:
            body = f"<p>All {len(metrics)} jobs succeeded.</p>"
        else:
            shown = summary.tables.get("failed_jobs", failed[["job_id", "error"]])
            axes = [c for c in shown.columns if c not in ("job_id", "error")]
            groups = metrics.set_index("job_id")["groups"]
            rows = [({"data-job": r["job_id"]},
                     [esc(r["job_id"]), esc(", ".join(groups[r["job_id"]])),
                      *[esc(plain_value(r[a])) for a in axes], esc(r["error"])])
                    for _, r in shown.iterrows()]
            cols = [("job_id", "job"), ("groups", "groups"), *[(a, esc(a)) for a in axes],
                    ("error", "reason")]
            reasons = failed["error"].value_counts()
            body = ("<p>" + esc(f"{len(failed)} of {len(metrics)} jobs failed; they are left "
                                "out of every table and figure.") + "</p><ul>"
                    + "".join(f"<li>{n} &times; {esc(r)}</li>" for r, n in reasons.items())
                    + "</ul>" + folded("Failed jobs", table(cols, rows, cls="t"), len(rows)))
        self.section("failures", "Failures", body)

    # ----------------------------------------------------------------------- groups
    def add_group(self, g: GroupSummary, summary: Summary, metrics: pd.DataFrame,
                  figures: dict[str, bytes], indices: pd.DataFrame | None,
                  sens_text: str) -> None:
        anchor = group_anchor(g.name)
        kind = g.kind_text()
        failed = g.n_jobs - g.n_ok
        parts = [f'<p class="lead">{esc(g.description)}</p>' if g.description else "",
                 _facts([("kind", kind), ("spec", g.info.get("source", "")),
                         ("jobs", f"{g.n_jobs}" + (f" ({failed} failed)" if failed else "")),
                         ("axes", "; ".join(_levels(metrics[in_group(metrics, g.name)], f)
                                            for f in g.factors) or "-")])]
        sub: list[tuple[str, str]] = []

        def part(key: str, title: str, body: str) -> None:
            sub.append((f"{anchor}-{key}", NAV_LABELS.get(key, title)))
            parts.append(f'<h3 id="{esc(anchor)}-{key}">{esc(title)}</h3>{body}')

        if g.overview is not None:
            where = " (of the means over replicates)" if g.kind == "replicated" else ""
            part("overview", "Key measures", f"<p>Range over the group{where} and where "
                 "each measure peaks.</p>" + _overview_table(g.overview))
        bars = [(n, b) for n, b in figures.items()
                if not n.startswith("psd_") and not n.startswith("spatial_")]
        if bars:
            part("figures", "Figures", "".join(
                self.figure(b, f"{g.name}: {n}") for n, b in bars))
        t = summary.tables
        if g.kind == "grid":
            part("table", "Measures against the axes", _job_table(t[g.name], g.axes))
            if f"{g.name}_change_pct" in t:
                part("change", "Change against the balanced and uniform baseline",
                     "<p>100 (value / baseline - 1) in %, the baseline being the job without "
                     "unbalance or run-out under the same conditions (speed, road, vehicle)."
                     "</p>" + _job_table(t[f"{g.name}_change_pct"], g.axes, change=True))
        elif g.kind == "replicated":
            part("stats", "Means and 95 % intervals",
                 "<p>Mean ± half-width of the 95 % Student-t interval over the replicates."
                 "</p>" + _stats_table(t[f"{g.name}_stats"], g.axes))
            if f"{g.name}_change_pct" in t:
                part("change", "Change against the balanced and uniform baseline",
                     "<p>Paired: each replicate against the baseline of the same replicate "
                     "(same road sample and phases); mean ± half-width of the 95 % interval, "
                     "in %.</p>" + _stats_table(t[f"{g.name}_change_pct"], g.axes))
            comp = t.get(f"{g.name}_comparisons")
            if comp is not None and len(comp):
                part("comparisons", "Comparisons of levels", _comparisons(comp))
        else:
            part("distribution", "Distribution of the measures",
                 _distribution_table(t[f"{g.name}_distribution"]))
        if g.fleet is not None:
            part("spatial", "Road damage along the road", self._spatial(g, t, figures))
        psd = [(n, b) for n, b in figures.items() if n.startswith("psd_")]
        if psd:
            part("psd", "PSD figures", folded(
                f"{len(psd)} PSD figures (dotted: wheel frequency, dashed: twice it)",
                "".join(self.figure(b, f"{g.name}: {n}") for n, b in psd), 0, open_=False))
        if indices is not None and len(indices):
            part("sensitivity", "Sensitivity indices", self._sensitivity(g, indices,
                                                                         sens_text))
        self.section(anchor, g.name, "".join(parts), sub)

    def _spatial(self, g: GroupSummary, t: dict[str, pd.DataFrame],
                 figures: dict[str, bytes]) -> str:
        """The group as a fleet on each road (docs/spatial.md): its table, the figures of the
        aggregate force along the road and of the repeatability, and the pairs' table."""
        fleet = t[f"{g.name}_fleet"]
        cols = [("road", "road"), ("n_jobs", "jobs"), ("weights", "weights"),
                ("n_bins", "bins"), ("x_from_m", "from (m)"), ("x_to_m", "to (m)"),
                ("aggregate_p95_ratio", "95th pct / static (1)"), ("wsf_road", "WSF (1)"),
                ("p95_over_mean", "95th pct / mean (1)"), ("x_peak_m", "peak at (m)")]
        rows = [({"data-road": str(r["road"])},
                 [esc(road_label(r)), str(int(r["n_jobs"])), esc(r["weights"]),
                  str(int(r["n_bins"]))] + [num(r[c]) for c, _ in cols[4:]])
                for _, r in fleet.iterrows()]
        body = ("<p>The group's jobs on one road as a fleet: at each bin of the road grid the "
                "aggregate force sum of F<sup>4</sup> over the axles and the jobs (weighted), "
                "over its static value; its 95th percentile over the road, its mean (the "
                "fleet's weighted stress factor on the grid) and their ratio, the "
                "concentration of damage at the worst places.</p>"
                + table(cols, rows, cls="t"))
        figs = [(n, b) for n, b in figures.items() if n.startswith("spatial_")]
        body += "".join(self.figure(b, f"{g.name}: {n}") for n, b in figs)
        pairs = t.get(f"{g.name}_repeatability")
        if pairs is not None and len(pairs):
            r_cols = [c for c in pairs.columns if c.startswith("r_")]
            rows = [({"data-pair": f"{r['job_a']}-{r['job_b']}"},
                     [esc(r["axis"]), esc(r["context"]), esc(r["level_a"]), esc(r["level_b"]),
                      str(int(r["n_bins"]))] + [num(r[c], 3) for c in r_cols])
                    for _, r in pairs.iterrows()]
            cols = ([("axis", "axis"), ("context", "context"), ("level_a", "level a"),
                     ("level_b", "level b"), ("n_bins", "bins")]
                    + [(c, esc(c)) for c in r_cols])
            body += ("<p>Spatial repeatability: the correlation coefficient of two jobs' force "
                     "patterns on the bins both cover (<code>r_aggregate</code>: of their "
                     "aggregate forces; <code>r_axle&lt;k&gt;</code>: of one axle's force), for "
                     "jobs that differ in one axis; <code>r_sd_independent</code> is the "
                     "standard deviation r would have for independent patterns (Bartlett).</p>"
                     + folded(f"{len(rows)} pairs", table(cols, rows, cls="t"), len(rows)))
        return body

    def _sensitivity(self, g: GroupSummary, t: pd.DataFrame, source: str) -> str:
        method = str(t["method"].iloc[0])
        rows = []
        for _, r in t.iterrows():
            if method == "morris":
                cells = [pm(r["mu_star"], r["mu_star"] - r["mu_star_conf"],
                            r["mu_star"] + r["mu_star_conf"]), num(r["mu"]), num(r["sigma"])]
            else:
                cells = [_index(r["S1"], r["S1_conf"]), _index(r["ST"], r["ST_conf"])]
            rows.append(({}, [esc(r["measure"]), esc(r["parameter"]), *cells]))
        cols = ([("mu_star", "mu* ± 95 %"), ("mu", "mu"), ("sigma", "sigma")]
                if method == "morris" else [("S1", "S1 ± 95 %"), ("ST", "ST ± 95 %")])
        what = {"anova": "Exact ANOVA shares of each axis and of the random draws",
                "sobol": "Sobol first-order and total indices (SALib)",
                "morris": "Morris elementary effects (SALib)",
                "rbd_fast": "RBD-FAST first-order indices (SALib)"}.get(method, method)
        body = (f"<p>{esc(what)}, {esc(source)}.</p>"
                + folded("Indices", table([("measure", "measure"), ("parameter", "parameter"),
                                           *cols], rows, cls="t"), len(rows)))
        figs = [self.figure(png_bytes(sensitivity_figure(t[t["measure"] == m], g.name, m),
                                      BAR_DPI), f"{g.name}: sensitivity of {m}")
                for m in HEADLINE_MEASURES if (t["measure"] == m).any()]
        return body + f'<div class="row">{"".join(figs)}</div>'


    # ----------------------------------------------------------------------- output
    def render(self, meta: dict[str, Any], rdir: Path, notes: list[str]) -> str:
        nav = []
        for anchor, title, sub in self.toc:
            items = "".join(f'<li><a href="#{esc(a)}">{esc(t)}</a></li>' for a, t in sub)
            nav.append(f'<li><a href="#{esc(anchor)}">{esc(title)}</a>'
                       + (f"<ul>{items}</ul>" if items else "") + "</li>")
        name = meta.get("sweep", rdir.name)
        note_html = "".join(f'<p class="warn">{esc(n)}</p>' for n in notes)
        stamp = time.strftime("%Y-%m-%d %H:%M")
        return (
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{esc(name)}: sweep report</title><style>{CSS}</style></head><body>"
            f'<nav><p class="brand">{esc(name)}</p><ul>{"".join(nav)}</ul></nav>'
            f"<main><h1>Sweep report: {esc(name)}</h1>"
            f'<p class="lead">{esc(meta.get("description", ""))}</p>{note_html}'
            + "".join(self.sections)
            + f"<footer>Written by truckride-sweep {esc(__version__)} (<code>sweep report"
            f"</code>) on {esc(stamp)} from {esc(rdir / METRICS_FILE)}; the figures are "
            "embedded, nothing is loaded from elsewhere.</footer></main></body></html>\n")


def group_anchor(name: str) -> str:
    """The HTML id of a group's section."""
    return f"group-{slug(name)}"


# --------------------------------------------------------------------------- pieces
def _facts(items: list[tuple[str, Any]]) -> str:
    rows = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in items)
    return f'<table class="facts">{rows}</table>'


def _values(col: pd.Series, name: str) -> str:
    """The values a column takes: one value, or ``min to max (n values)``."""
    vals = [v for v in pd.unique(col) if v is not None and not (isinstance(v, float)
                                                                and math.isnan(v))]
    if not vals:
        return "as long as the road allows" if name == "duration_s" else "-"
    if len(vals) == 1:
        return plain_value(vals[0])
    if all(isinstance(v, (int, float, np.number)) for v in vals):
        return f"{plain_value(min(vals))} to {plain_value(max(vals))} ({len(vals)} values)"
    return ", ".join(map(str, vals))


def _range(values: list[float]) -> str:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    if not vals:
        return "-"
    lo, hi = min(vals), max(vals)
    return f"{lo:.4g}" if lo == hi else f"{lo:.4g} to {hi:.4g}"


def _levels(df: pd.DataFrame, factor: tuple[str, ...], max_levels: int = 12) -> str:
    levels = list(dict.fromkeys(map(tuple, df[list(factor)].itertuples(index=False))))
    shown = ", ".join("/".join(plain_value(v) for v in lv) for lv in levels[:max_levels])
    more = f", ... ({len(levels)} levels)" if len(levels) > max_levels else ""
    return f"{'/'.join(factor)}: {shown}{more}"


def _road_profile(name: str, ref: str, spec_dirs: list[Path]):
    """The profile of a job's road: regenerated from its reference, a shipped road, or a file
    beside one of the specs (or the current folder); None when not found."""
    try:
        if ref:
            return realize_road(ref)
        if name in shipped_road_names():
            return load_road(name)
        for base in [Path(), *spec_dirs]:
            p = Path(name) if Path(name).is_absolute() else base / name
            if p.is_file():
                return load_road(p)
    except InputError:
        return None
    return None


def _overview_table(o: pd.DataFrame) -> str:
    rows = [({"data-measure": r["measure"]},
             [esc(r["measure"]), esc(unit_of(r["measure"])), num(r["min"]), num(r["max"]),
              esc(r["peak_at"])]) for _, r in o.iterrows()]
    return table([("measure", "measure"), ("unit", "unit"), ("min", "min"), ("max", "max"),
                  ("peak_at", "peak at")], rows, cls="t overview")


def _job_table(t: pd.DataFrame, axes: list[str], *, change: bool = False) -> str:
    """One row per job (``data-job``): its axis values and measures to 4 significant digits,
    or (`change`) its percent changes to one decimal, leaving out columns with no value."""
    measures = [c for c in t.columns if c not in axes and c != "job_id"
                and not (change and not np.isfinite(t[c].to_numpy(dtype=float)).any())]
    fmt, what = (pct, "% to one decimal") if change else (num, "4 significant digits")
    rows = [({"data-job": r["job_id"]},
             [esc(plain_value(r[a])) for a in axes] + [fmt(r[m]) for m in measures])
            for _, r in t.iterrows()]
    cols = [(a, esc(a)) for a in axes] + [(m, header(m)) for m in measures]
    return folded(f"{len(rows)} jobs, {what}", table(cols, rows), len(rows))


def _stats_table(t: pd.DataFrame, axes: list[str]) -> str:
    measures = [c[:-5] for c in t.columns if c.endswith("_mean")]
    rows = [({}, [esc(plain_value(r[a])) for a in axes] + [str(int(r["n_replicates"]))]
             + [pm(r[f"{m}_mean"], r[f"{m}_ci_low"], r[f"{m}_ci_high"]) for m in measures])
            for _, r in t.iterrows()]
    cols = ([(a, esc(a)) for a in axes] + [("n_replicates", "n")]
            + [(m, header(m)) for m in measures])
    return folded(f"{len(rows)} grid points", table(cols, rows), len(rows))


def _comparisons(comp: pd.DataFrame) -> str:
    counts = (comp.groupby(["axis", "measure"], sort=False)
              .agg(n=("verdict", "size"),
                   increase=("verdict", lambda v: int((v == "increase").sum())),
                   decrease=("verdict", lambda v: int((v == "decrease").sum())),
                   inconclusive=("verdict", lambda v: int((v == "inconclusive").sum())),
                   overlap=("ci_overlap", "sum"))
              .reset_index())
    rows = [({}, [esc(r["axis"]), esc(r["measure"]), str(int(r["n"])), str(int(r["increase"])),
                  str(int(r["decrease"])), str(int(r["inconclusive"])), str(int(r["overlap"]))])
            for _, r in counts.iterrows()]
    cols = [("axis", "axis"), ("measure", "measure"), ("n", "comparisons"),
            ("increase", "increase"), ("decrease", "decrease"),
            ("inconclusive", "inconclusive"), ("ci_overlap", "intervals overlap")]
    return ("<p>Every pair of levels of one axis, the other axes held fixed: the verdict of "
            "the paired difference over replicates (its 95 % interval excludes 0: increase or "
            "decrease), and how often the two means' intervals overlap. Each comparison is in "
            "<code>sweep summarize</code>'s comparisons CSV.</p>"
            + folded(f"{len(rows)} axis and measure pairs", table(cols, rows, cls="t"),
                     len(rows)))


def _distribution_table(t: pd.DataFrame) -> str:
    rows = [({"data-measure": r["measure"]},
             [esc(r["measure"]), str(int(r["n"])), num(r["mean"]), num(r["sd"]),
              f"{num(r['ci_low'])} to {num(r['ci_high'])}", num(r["p05"]), num(r["p50"]),
              num(r["p95"])]) for _, r in t.iterrows()]
    cols = [("measure", "measure"), ("n", "n"), ("mean", "mean"), ("sd", "sd"),
            ("ci", "95 % interval of the mean"), ("p05", "5 %"), ("p50", "median"),
            ("p95", "95 %")]
    return table(cols, rows, cls="t")


def _index(v: Any, conf: Any) -> str:
    f, c = float(v), float(conf)
    if not math.isfinite(f):
        return "-"
    return f"{f:.3f} ± {c:.3f}" if math.isfinite(c) else f"{f:.3f}"


CSS = """
*{box-sizing:border-box}
body{margin:0;font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,
sans-serif;color:#1d1f23;background:#fff}
nav{position:fixed;top:0;left:0;bottom:0;width:240px;overflow-y:auto;background:#f3f4f6;
border-right:1px solid #d9dce1;padding:14px 12px;font-size:13px}
nav ul{list-style:none;margin:0;padding-left:0}nav ul ul{padding-left:12px;font-size:12px}
nav li{margin:2px 0}nav a{color:#1f4f8f;text-decoration:none}nav a:hover{text-decoration:underline}
.brand{font-weight:600;margin:0 0 8px}
main{margin-left:240px;padding:12px 28px 40px;max-width:1180px}
h1{font-size:24px;margin:10px 0 4px}h2{font-size:20px;margin:30px 0 6px;padding-top:10px;
border-top:2px solid #d9dce1}h3{font-size:15px;margin:18px 0 6px}
.lead{color:#4a4f57;margin:2px 0 10px}.warn{color:#9a3412}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;font-size:12px;margin:6px 0;font-variant-numeric:tabular-nums}
th,td{padding:2px 7px;border-bottom:1px solid #e5e7eb;text-align:right;white-space:nowrap}
thead th{background:#f7f7f9;border-bottom:1px solid #c9ccd2;vertical-align:bottom}
table.t td,table.t th{text-align:left}table.overview td:nth-child(3),
table.overview td:nth-child(4){text-align:right}
table.facts th{text-align:left;font-weight:600;color:#4a4f57;background:none}
table.facts td{text-align:left;white-space:normal}table.wrap td{white-space:normal}
.u{color:#6b7079;font-weight:400}
.row{display:flex;flex-wrap:wrap;gap:0 12px}
figure{margin:10px 0}figure img{max-width:100%;height:auto;border:1px solid #eceef1}
details{margin:6px 0}summary{cursor:pointer;color:#1f4f8f}
pre{background:#f7f7f9;border:1px solid #e5e7eb;padding:8px;overflow:auto;font-size:12px}
footer{margin-top:40px;font-size:12px;color:#6b7079}
@media print{nav{display:none}main{margin-left:0}}
"""

"""Summaries of a finished sweep: tidy tables, changes against the baseline, and figures.

For every group of the sweep (one per spec file, see `truckride_sweep.plan`) `summarize` writes

- ``summary/<group>.csv``: the key measures against the axes the group sweeps;
- ``summary/<group>_change_pct.csv``: the change of each measure, in percent, relative to the
  balanced and uniform vehicle (every unbalance and run-out zero) under the same other
  conditions (speed, road, ...), when the group has such a baseline;
- ``summary/<group>_<measure pair>.png``: grouped bars of the measures against speed, road or
  phase, one bar per excitation set (the style of the thesis's Figures 4.1-4.3);
- ``summary/<group>_psd_<context>.png``: tire-force and acceleration PSDs, one curve per
  excitation set (or per phase), with the wheel and twice-wheel frequencies marked, when the
  sweep stored PSDs.

For a *replicated* group (a spec with ``[replicates]``, see `truckride_sweep.replicates`) the
replicates of a grid point are samples of its measures, and `summarize` writes instead

- ``summary/<group>.csv``: every job (with its ``replicate`` index);
- ``summary/<group>_stats.csv``: per grid point, the number of replicates and, for every key
  measure, the mean, the standard deviation and a 95 % confidence interval of the mean
  (Student t: mean +- t(0.975, n - 1) s / sqrt(n); `replicate_stats`);
- ``summary/<group>_change_pct.csv``: the percent change against the baseline *of the same
  replicate* (same road sample and phases), with its mean and interval over replicates;
- ``summary/<group>_comparisons.csv``: every thesis-style comparison between two levels of one
  axis at fixed other axes ("DLC at 100 km/h against DLC at 80 km/h", `compare_levels`): both
  means and intervals, ``ci_overlap`` (the two intervals overlap: the flag the thesis's
  single-sample reading would miss), and the paired difference over replicates with its
  interval and ``verdict`` ``increase`` / ``decrease`` / ``inconclusive``. The replicates of
  a spec share their random draws across grid points, so the paired interval is the sharper
  test; the overlap flag is the conservative one;
- bar figures of the means with their intervals as error bars (no PSD figures).

A *design* group (``[design]``) gets ``summary/<group>_distribution.csv`` (mean, sd, interval
of the mean and 5/50/95 % quantiles of every key measure over the design); its sensitivity
indices come from ``sweep sensitivity`` (`truckride_sweep.sensitivity`).

Figures use matplotlib's Agg backend (no display needed).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from truckride_sweep.errors import InputError
from truckride_sweep.plan import EXCITATION_AXES
from truckride_sweep.results import METRICS_FILE, PSD_FILE, read_metadata, read_metrics

#: Measures shown in tables, in order.
KEY_MEASURES: tuple[str, ...] = (
    "dlc_f", "dlc_r", "rms_bounce_ms2", "rms_bounce_wk_ms2", "rms_pitch_rads2",
    "rms_pitch_we_rads2", "force_max_f_n", "force_max_r_n", "rsf_f", "rsf_r",
    "hop_fraction_f", "hop_fraction_r",
)

#: Figure name -> (measures of its two panels, panel titles).
FIGURES: dict[str, tuple[tuple[str, str], tuple[str, str]]] = {
    "dlc": (("dlc_f", "dlc_r"), ("DLC, front axle", "DLC, rear axle")),
    "bounce": (("rms_bounce_ms2", "rms_bounce_wk_ms2"),
               ("rms bounce acceleration (m/s²)", "Wk-weighted rms bounce (m/s²)")),
    "pitch": (("rms_pitch_rads2", "rms_pitch_we_rads2"),
              ("rms pitch acceleration (rad/s²)", "We-weighted rms pitch (rad/s²)")),
    "rsf": (("rsf_f", "rsf_r"), ("road stress factor, front", "road stress factor, rear")),
}

#: PSD channels drawn, with panel titles.
PSD_PANELS: tuple[tuple[str, str], ...] = (
    ("force_f", "front tire force (N²/Hz)"),
    ("force_r", "rear tire force (N²/Hz)"),
    ("bounce", "bounce acceleration ((m/s²)²/Hz)"),
    ("bounce_wk", "Wk-weighted bounce ((m/s²)²/Hz)"),
    ("pitch", "pitch acceleration ((rad/s²)²/Hz)"),
    ("pitch_we", "We-weighted pitch ((rad/s²)²/Hz)"),
)

#: Excitation magnitudes: a job with all of them zero is the balanced and uniform baseline.
MAGNITUDE_AXES = ("me_f_kgm", "me_r_kgm", "runout_f_m", "runout_r_m")
PHASE_AXES = ("unbalance_phase_f_deg", "unbalance_phase_r_deg", "runout_phase_f_deg",
              "runout_phase_r_deg")
BASELINE_LABEL = "balanced and uniform"


#: Confidence level of every interval of a replicated summary.
CONF_LEVEL = 0.95


@dataclass
class Summary:
    """What `summarize` produced."""

    out_dir: Path
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)
    csv_files: list[Path] = field(default_factory=list)
    #: Tables listed by name only in the terminal output (long; read the CSV).
    quiet: set[str] = field(default_factory=set)
    notes: list[str] = field(default_factory=list)


def summarize(
    results_dir: str | Path,
    *,
    by: list[str] | None = None,
    out_dir: str | Path | None = None,
    figures: bool = True,
    n_jobs: int = -1,
) -> Summary:
    """Tables and figures of a finished sweep.

    Parameters
    ----------
    results_dir : path
        Directory holding ``metrics.parquet`` (and ``psd.parquet``).
    by : list of str, optional
        Axes to tabulate against (the mean of each measure over every other axis), instead of
        one table per group against that group's own axes.
    out_dir : path, optional
        Where CSV and PNG files go; default ``results_dir/summary``.
    figures : bool
        Draw the PNG figures.
    n_jobs : int
        Processes drawing figures (one group per task); -1 for every core, 1 for none.
    """
    rdir = Path(results_dir)
    if not (rdir / METRICS_FILE).is_file():
        raise InputError(f"{rdir / METRICS_FILE} not found; run the sweep first "
                         "(sweep run SPEC --out DIR).")
    metrics = read_metrics(rdir)
    meta = read_metadata(rdir / METRICS_FILE)
    groups: dict[str, Any] = meta.get("groups") or {
        "sweep": {"axes": _varying(metrics, list(metrics.columns))}
    }
    out = Path(out_dir) if out_dir is not None else rdir / "summary"
    out.mkdir(parents=True, exist_ok=True)
    summary = Summary(out_dir=out)
    ok = metrics[metrics["status"] == "ok"]
    measures = [m for m in KEY_MEASURES if m in metrics.columns]

    failed = metrics[metrics["status"] != "ok"]
    if len(failed):
        ft = failed[["job_id", *[a for a in _all_axes(groups) if a in failed], "error"]]
        _save(summary, "failed_jobs", ft)

    if by:
        unknown = [a for a in by if a not in metrics.columns]
        if unknown:
            raise InputError(f"--by {unknown[0]!r} is not a column of the metrics; use axes such "
                             f"as {', '.join(_all_axes(groups)) or 'speed_kmh'}.")
        table = ok.groupby(by, sort=False)[measures].mean().reset_index()
        table.insert(len(by), "n_jobs", ok.groupby(by, sort=False).size().to_numpy())
        _save(summary, "by_" + "_".join(_slug(a) for a in by), table)
        return summary

    psd_path = rdir / PSD_FILE
    work = []
    for gname, ginfo in groups.items():
        in_group = ok["groups"].str.split(",").map(lambda gs, g=gname: g in gs)
        df = ok[in_group]
        if not df.empty:
            axes = [a for a in ginfo.get("axes", []) if a in df.columns]
            work.append((gname, df.reset_index(drop=True), axes))
    tasks = []
    psd = psd_path if psd_path.is_file() else None
    for gname, df, axes in work:
        ginfo = groups[gname]
        if ginfo.get("design"):
            factors = [f for f in ginfo["design"]["ranges"] if f in df.columns]
            _save(summary, gname, df[["job_id", *factors, *measures]])
            summary.quiet.add(gname)
            _save(summary, f"{gname}_distribution", distribution_stats(df, measures))
            summary.notes.append(f"{gname}: a {ginfo['design']['method']} design; run "
                                 f"`sweep sensitivity {rdir}` for its sensitivity indices.")
        elif ginfo.get("replicates") and "replicate" in df.columns:
            _save(summary, gname, df[["job_id", *axes, "replicate", *measures]])
            summary.quiet.add(gname)
            stats = replicate_stats(df, axes, measures)
            _save(summary, f"{gname}_stats", stats)
            change = change_vs_baseline(df, [*axes, "replicate"], measures)
            if change is not None:
                pct = [f"{m}_pct" for m in measures]
                _save(summary, f"{gname}_change_pct", replicate_stats(change, axes, pct))
                summary.quiet.add(f"{gname}_change_pct")
            factors = _crossed_factors(axes, ginfo.get("zips", []))
            comp = compare_levels(df, factors, measures)
            _save(summary, f"{gname}_comparisons", comp)
            summary.quiet.add(f"{gname}_comparisons")
            if len(comp):
                n_over = int(comp["ci_overlap"].sum())
                n_incon = int((comp["verdict"] == "inconclusive").sum())
                summary.notes.append(
                    f"{gname}: {len(comp)} comparisons between levels of one axis; the 95 % "
                    f"intervals of the two means overlap in {n_over}; the paired difference "
                    f"over replicates is inconclusive in {n_incon} (see "
                    f"{_slug(gname)}_comparisons.csv).")
            if axes:
                tasks.append((stats, gname, axes, out, None))
        else:
            _save(summary, gname, df[["job_id", *axes, *measures]])
            change = change_vs_baseline(df, axes, measures)
            if change is not None:
                _save(summary, f"{gname}_change_pct", change)
            if axes:
                tasks.append((df, gname, axes, out, psd))
    if figures:
        if n_jobs == 1 or len(tasks) < 2:
            results = [_group_figures(*t) for t in tasks]
        else:
            from joblib import Parallel, delayed

            # drawing dominates a summary's time; groups are independent
            results = Parallel(n_jobs=n_jobs, backend="loky")(
                delayed(_group_figures)(*t) for t in tasks)
        for paths in results:
            summary.figures.extend(paths)
    return summary


def _group_figures(df: pd.DataFrame, gname: str, axes: list[str], out: Path,
                   psd_path: Path | None) -> list[Path]:
    paths = _bar_figures(df, gname, axes, out)
    if psd_path is not None:
        paths.extend(_psd_figures(psd_path, df, gname, axes, out))
    return paths


def _save(summary: Summary, name: str, table: pd.DataFrame) -> None:
    summary.tables[name] = table
    path = summary.out_dir / f"{_slug(name)}.csv"
    tmp = path.with_name(f".{path.name}.tmp")
    table.to_csv(tmp, index=False, float_format="%.6g")
    tmp.replace(path)
    summary.csv_files.append(path)


def format_tables(summary: Summary, max_rows: int = 60) -> str:
    """The summary's tables as plain text for the terminal.

    Tables of replicate statistics are shown as ``mean ± half-width of the 95 % interval``.
    """
    chunks = []
    with pd.option_context("display.width", 200, "display.max_columns", 30,
                           "display.float_format", lambda v: f"{v:.4g}"):
        for name, t in summary.tables.items():
            if name in summary.quiet:
                chunks.append(f"== {name} ({len(t)} rows): {_slug(name)}.csv")
                continue
            shown = t.drop(columns=["job_id"], errors="ignore")
            if any(c.endswith("_ci_high") for c in shown.columns):
                shown = _compact_stats(shown)
            chunks.append(f"== {name} ({len(t)} rows)\n"
                          + shown.head(max_rows).to_string(index=False))
    chunks.extend(summary.notes)
    return "\n\n".join(chunks)


def _compact_stats(t: pd.DataFrame) -> pd.DataFrame:
    measures = [c[:-5] for c in t.columns if c.endswith("_mean")]
    keep = [c for c in t.columns
            if not any(c.startswith(f"{m}_") or c == m for m in measures)]
    out = t[keep].copy()
    for m in measures:
        half = (t[f"{m}_ci_high"] - t[f"{m}_ci_low"]) / 2.0
        out[m] = [f"{a:.4g} ± {h:.2g}" for a, h in zip(t[f"{m}_mean"], half, strict=True)]
    return out


# --------------------------------------------------------------------------- replicates
def t_interval(values: np.ndarray, conf: float = CONF_LEVEL) -> tuple[float, float, float]:
    """Mean and Student-t confidence interval of the mean of `values` (NaNs ignored).

    Returns (mean, low, high); the interval is NaN for fewer than two values.
    """
    from scipy import stats

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (math.nan, math.nan, math.nan)
    mean = float(v.mean())
    if v.size < 2:
        return (mean, math.nan, math.nan)
    half = float(stats.t.ppf(0.5 + conf / 2.0, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return (mean, mean - half, mean + half)


def replicate_stats(df: pd.DataFrame, by: list[str], measures: list[str],
                    conf: float = CONF_LEVEL) -> pd.DataFrame:
    """Per value of the `by` columns: ``n_replicates`` and, per measure, ``<m>_mean``,
    ``<m>_sd`` (n - 1 in the denominator), ``<m>_ci_low`` and ``<m>_ci_high``.

    The interval is the Student-t interval of the mean, mean +- t(1/2 + conf/2, n - 1) s /
    sqrt(n): exact for normally distributed replicates, and close for others once n is
    moderate (central limit theorem). Missing values (failed jobs) are left out.
    """
    from scipy import stats

    keys = list(by)
    grouped = df.groupby(keys, sort=False, dropna=False) if keys else None
    out = (grouped.size().rename("n_replicates").reset_index() if keys
           else pd.DataFrame({"n_replicates": [len(df)]}))
    for m in measures:
        col = pd.to_numeric(df[m], errors="coerce")
        g = col.groupby([df[k] for k in keys], sort=False, dropna=False) if keys else None
        if keys:
            mean, sd, n = g.mean().to_numpy(), g.std(ddof=1).to_numpy(), g.count().to_numpy()
        else:
            mean = np.array([col.mean()])
            sd = np.array([col.std(ddof=1)])
            n = np.array([col.count()])
        with np.errstate(invalid="ignore", divide="ignore"):
            tq = np.where(n >= 2, stats.t.ppf(0.5 + conf / 2.0, np.maximum(n - 1, 1)), np.nan)
            half = tq * sd / np.sqrt(n)
        out[f"{m}_mean"] = mean
        out[f"{m}_sd"] = sd
        out[f"{m}_ci_low"] = mean - half
        out[f"{m}_ci_high"] = mean + half
    return out


def distribution_stats(df: pd.DataFrame, measures: list[str],
                       conf: float = CONF_LEVEL) -> pd.DataFrame:
    """One row per measure: n, mean, sd, interval of the mean, 5 / 50 / 95 % quantiles."""
    rows = []
    for m in measures:
        v = pd.to_numeric(df[m], errors="coerce").dropna().to_numpy(dtype=float)
        mean, lo, hi = t_interval(v, conf)
        q = np.quantile(v, [0.05, 0.5, 0.95]) if v.size else [math.nan] * 3
        rows.append({"measure": m, "n": int(v.size), "mean": mean,
                     "sd": float(v.std(ddof=1)) if v.size > 1 else math.nan,
                     "ci_low": lo, "ci_high": hi, "p05": q[0], "p50": q[1], "p95": q[2]})
    return pd.DataFrame(rows)


def _crossed_factors(axes: list[str], zips: list[list[str]]) -> list[tuple[str, ...]]:
    """The group's axes as crossed factors: a zip group is one factor."""
    out: list[tuple[str, ...]] = []
    for a in axes:
        z = next((tuple(n for n in zz if n in axes) for zz in zips if a in zz), (a,))
        if z not in out:
            out.append(z)
    return out


def compare_levels(df: pd.DataFrame, factors: list[tuple[str, ...]], measures: list[str],
                   conf: float = CONF_LEVEL) -> pd.DataFrame:
    """Every comparison between two levels of one factor, the other factors held fixed.

    For factor levels a and b (a before b in the spec's order) in a context (values of the
    other factors), and each measure: the means and t-intervals at a and at b,
    ``ci_overlap``, and the paired difference b - a over the replicates present at both
    (``diff_mean``, ``diff_ci_low``, ``diff_ci_high``). ``verdict`` is ``increase`` or
    ``decrease`` when the paired interval excludes zero, else ``inconclusive``.
    """
    rows = []
    names = [n for f in factors for n in f]
    for f in factors:
        others = [n for n in names if n not in f]
        levels = list(dict.fromkeys(map(tuple, df[list(f)].itertuples(index=False))))
        if len(levels) < 2:
            continue
        contexts = (list(dict.fromkeys(map(tuple, df[others].itertuples(index=False))))
                    if others else [()])
        for ctx in contexts:
            sel = df
            for n, v in zip(others, ctx, strict=True):
                sel = sel[sel[n] == v]
            by_level = {}
            for lv in levels:
                part = sel
                for n, v in zip(f, lv, strict=True):
                    part = part[part[n] == v]
                by_level[lv] = part.set_index("replicate")
            ctx_label = ", ".join(f"{n}={_fmt_x(n, v)}" for n, v in zip(others, ctx,
                                                                          strict=True))
            for i, a in enumerate(levels):
                for b in levels[i + 1:]:
                    pa, pb = by_level[a], by_level[b]
                    if pa.empty or pb.empty:
                        continue
                    common = pa.index.intersection(pb.index)
                    for m in measures:
                        ma, la, ha = t_interval(pa[m].to_numpy(dtype=float), conf)
                        mb, lb, hb = t_interval(pb[m].to_numpy(dtype=float), conf)
                        d = (pb.loc[common, m].to_numpy(dtype=float)
                             - pa.loc[common, m].to_numpy(dtype=float))
                        dm, dl, dh = t_interval(d, conf)
                        verdict = ("increase" if dl > 0 else "decrease" if dh < 0
                                   else "inconclusive")
                        rows.append({
                            "measure": m, "axis": "+".join(f), "context": ctx_label,
                            "level_a": _level_label(f, a), "level_b": _level_label(f, b),
                            "mean_a": ma, "ci_a_low": la, "ci_a_high": ha,
                            "mean_b": mb, "ci_b_low": lb, "ci_b_high": hb,
                            "ci_overlap": bool(not (ha < lb or hb < la)),
                            "n_pairs": int(np.isfinite(d).sum()), "diff_mean": dm,
                            "diff_ci_low": dl, "diff_ci_high": dh, "verdict": verdict,
                        })
    return pd.DataFrame(rows)


def _level_label(names: tuple[str, ...], values: tuple[Any, ...]) -> str:
    return ", ".join(_fmt_x(n, v) for n, v in zip(names, values, strict=True))


# --------------------------------------------------------------------------- baseline
def change_vs_baseline(
    df: pd.DataFrame, axes: list[str], measures: list[str]
) -> pd.DataFrame | None:
    """Percent change of each measure against the balanced and uniform job of the same context.

    The context of a job is its values of the swept axes that are not excitation axes (speed,
    road, vehicle parameters, ...). Returns None when no job of `df` is a baseline.
    """
    is_base = (df[list(MAGNITUDE_AXES)] == 0.0).all(axis=1)
    if not is_base.any():
        return None
    context = [a for a in axes if a not in EXCITATION_AXES]
    base = df[is_base]
    if context:
        base = base.drop_duplicates(context).set_index(context)[measures]
        keys = pd.MultiIndex.from_frame(df[context]) if len(context) > 1 else df[context[0]]
        ref = base.reindex(keys).to_numpy(dtype=float)
    else:
        ref = np.tile(base[measures].iloc[0].to_numpy(dtype=float), (len(df), 1))
    values = df[measures].to_numpy(dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        pct = 100.0 * (values / ref - 1.0)
    out = df[["job_id", *axes]].reset_index(drop=True).copy()
    for k, m in enumerate(measures):
        out[f"{m}_pct"] = pct[:, k]
    return out[~is_base.to_numpy()].reset_index(drop=True)


# --------------------------------------------------------------------------- labels
def excitation_label(row: pd.Series | dict[str, Any], axes: list[str]) -> str:
    """Thesis-style label of a job's excitation set over the given (series) axes.

    For example ``(me)f,r=0.2,0.4 kg·m; (dR)f,r=2,1 mm``, or ``balanced and uniform`` for the
    job with every unbalance and run-out zero.
    """
    if not axes:
        return "all jobs"
    parts = []
    if any(a in MAGNITUDE_AXES for a in axes) and all(
        float(row[a]) == 0.0 for a in MAGNITUDE_AXES if a in row
    ):
        parts.append(BASELINE_LABEL)
    else:
        if "me_f_kgm" in axes or "me_r_kgm" in axes:
            parts.append(f"(me)f,r={row['me_f_kgm']:g},{row['me_r_kgm']:g} kg·m")
        if "runout_f_m" in axes or "runout_r_m" in axes:
            parts.append(f"(dR)f,r={row['runout_f_m'] * 1e3:g},{row['runout_r_m'] * 1e3:g} mm")
        parts.extend(f"{_short(a)}={row[a]:g}" for a in axes if a in PHASE_AXES)
    parts.extend(f"{_short(a)}={_fmt_x(a, row[a])}" for a in axes if a not in EXCITATION_AXES)
    return "; ".join(parts)


def _short(axis: str) -> str:
    return {
        "unbalance_phase_f_deg": "phase(me)f°", "unbalance_phase_r_deg": "phase(me)r°",
        "runout_phase_f_deg": "phase(dR)f°", "runout_phase_r_deg": "phase(dR)r°",
        "speed_kmh": "km/h",
    }.get(axis, axis.replace("vehicle.", ""))


def _x_axis(axes: list[str]) -> str | None:
    for a in ("speed_kmh", "road"):
        if a in axes:
            return a
    for a in axes:
        if a in PHASE_AXES:
            return a
    return axes[0] if axes else None


# --------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _bar_figures(df: pd.DataFrame, gname: str, axes: list[str], out: Path) -> list[Path]:
    """Grouped bars: x = speed, road or phase; one bar per series (excitation set)."""
    plt = _plt()
    x = _x_axis(axes)
    series_axes = [a for a in axes if a != x]
    xs = list(pd.unique(df[x]))
    labels = [excitation_label(r, series_axes) for _, r in df.iterrows()]
    df = df.assign(_series=labels)
    series = list(pd.unique(df["_series"]))
    width = 0.8 / max(1, len(series))
    paths = []
    for fname, (pair, titles) in FIGURES.items():
        if not all(m in df.columns or f"{m}_mean" in df.columns for m in pair):
            continue
        fig, axs = plt.subplots(1, 2, figsize=(11, 4.6))
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.13, top=0.86, wspace=0.22)
        for ax, m, title in zip(axs, pair, titles, strict=True):
            for k, s in enumerate(series):
                rows = df[df["_series"] == s].set_index(x)
                rows = rows[~rows.index.duplicated()]
                col = f"{m}_mean" if f"{m}_mean" in rows.columns else m
                vals = [float(rows[col].get(v, np.nan)) for v in xs]
                yerr = None
                if f"{m}_ci_low" in rows.columns:  # replicated: 95 % interval of the mean
                    lo = [float(rows[f"{m}_ci_low"].get(v, np.nan)) for v in xs]
                    hi = [float(rows[f"{m}_ci_high"].get(v, np.nan)) for v in xs]
                    yerr = np.abs(np.array([np.subtract(vals, lo), np.subtract(hi, vals)]))
                ax.bar(np.arange(len(xs)) + (k - (len(series) - 1) / 2) * width, vals, width,
                       label=s, yerr=yerr, capsize=2 if yerr is not None else 0)
            ax.set_xticks(np.arange(len(xs)), [_fmt_x(x, v) for v in xs])
            ax.set_xlabel(_axis_title(x))
            ax.set_title(title)
            ax.grid(axis="y", alpha=0.3)
        axs[0].legend(fontsize=7, loc="upper left")
        reps = (f" (mean and 95 % interval over {int(df['n_replicates'].max())} replicates)"
                if "n_replicates" in df.columns else "")
        fig.suptitle(f"{gname}: {titles[0].split(',')[0]} against {_axis_title(x)}{reps}")
        path = out / f"{_slug(gname)}_{fname}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def _psd_figures(psd_path: Path, df: pd.DataFrame, gname: str, axes: list[str],
                 out: Path) -> list[Path]:
    """PSD panels per context; curves per excitation set (or per phase in a phase sweep)."""
    from matplotlib import ticker

    from truckride_sweep.results import read_psd

    plt = _plt()
    x = _x_axis(axes)
    if x in PHASE_AXES:
        curve_axes = [x]
        context_axes = [a for a in axes if a != x]
    else:
        context_axes = [x]
        curve_axes = [a for a in axes if a != x]
    psd = read_psd(psd_path, job_ids=list(df["job_id"]))
    if psd.empty:
        return []
    by_key = {k: g for k, g in psd.groupby(["job_id", "channel"], sort=False)}
    paths = []
    ctx_keys = df[context_axes].drop_duplicates() if context_axes else pd.DataFrame([{}])
    for _, ctx in ctx_keys.iterrows():
        sel = df
        for a in context_axes:
            sel = sel[sel[a] == ctx[a]]
        fig, axs = plt.subplots(3, 2, figsize=(11, 10.5))
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.06, top=0.93, wspace=0.2, hspace=0.35)
        for ax, (channel, title) in zip(axs.ravel(), PSD_PANELS, strict=True):
            top = 0.0
            for _, job in sel.iterrows():
                p = by_key.get((job["job_id"], channel))
                if p is None:
                    continue
                p = p[p["frequency_hz"] > 0]
                if p.empty:
                    continue
                label = (_curve_label(job, curve_axes) if x in PHASE_AXES
                         else excitation_label(job, curve_axes))
                ax.semilogy(p["frequency_hz"], p["psd"], lw=1.0, label=label)
                top = max(top, float(p["psd"].max()))
            if top > 0:
                # six decades below the peak: enough to see every resonance, and far fewer
                # log ticks to draw than the full range down to round-off
                ax.set_ylim(top * 1e-6, top * 3.0)
            ax.yaxis.set_minor_locator(ticker.NullLocator())
            ax.set_title(title, fontsize=10)
            ax.set_xlabel("frequency (Hz)")
            ax.grid(alpha=0.3)
        for mark in _wheel_frequencies(sel):
            for ax in axs.ravel():
                ax.axvline(mark[0], color="k", ls=":" if mark[1] == 1 else "--", lw=0.8)
        speeds = sorted(set(sel["speed_kmh"]))
        fw = ", ".join(f"{f:.1f}" for f, n in _wheel_frequencies(sel) if n == 1)
        axs[0, 0].legend(fontsize=7)
        ctx_text = ", ".join(_fmt_x(a, ctx[a]) for a in context_axes) if context_axes else ""
        if x in PHASE_AXES:
            ctx_text = excitation_label(ctx, context_axes)
        speed_text = "" if "speed_kmh" in context_axes else (
            ", " + "/".join(f"{v:g}" for v in speeds) + " km/h")
        fig.suptitle(f"{gname}: PSDs, {ctx_text}{speed_text} (dotted: wheel frequency {fw} Hz, "
                     "dashed: twice)")
        tag = "_".join(_slug(_fmt_x(a, ctx[a])) for a in context_axes) or "all"
        path = out / f"{_slug(gname)}_psd_{tag}.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        paths.append(path)
    return paths


def _wheel_frequencies(df: pd.DataFrame) -> list[tuple[float, int]]:
    """Wheel rotation frequency V / (2 pi R_w) and twice it, for each speed in `df`."""
    out = []
    radius = df.get("vehicle.wheel_radius_m", pd.Series([0.5] * len(df), index=df.index))
    for v, r in sorted(set(zip(df["speed_kmh"], radius, strict=True))):
        f = v / 3.6 / (2.0 * math.pi * r)
        out.extend([(f, 1), (2.0 * f, 2)])
    return out


def _curve_label(row, axes: list[str]) -> str:
    return ", ".join(_fmt_x(a, row[a]) for a in axes)


def _fmt_x(axis: str, v: Any) -> str:
    if axis == "speed_kmh":
        return f"{v:g} km/h"
    if axis.endswith("_deg"):
        return f"{v:g}°"
    return f"{v:g}" if isinstance(v, (float, int, np.floating)) else str(v)


def _axis_title(axis: str) -> str:
    return {"speed_kmh": "speed (km/h)", "road": "road"}.get(axis, axis)


def _varying(df: pd.DataFrame, cols: list[str]) -> list[str]:
    from truckride_sweep.plan import AXES

    return [c for c in cols if (c in AXES or c.startswith("vehicle.")) and df[c].nunique() > 1]


def _all_axes(groups: dict[str, Any]) -> list[str]:
    seen: list[str] = []
    for g in groups.values():
        seen.extend(a for a in g.get("axes", []) if a not in seen)
    return seen


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", str(text)).strip("-")

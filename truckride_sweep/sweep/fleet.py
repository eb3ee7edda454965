"""A sweep group as a fleet on the road (docs/spatial.md): the jobs of a group on one road, with
equal weights or those of ``[fleet] weights``, give the fleet aggregate force along the road,
its 95th percentile against its static value, and the spatial repeatability between jobs that
differ in one swept axis. Tables for `sweep summarize`, figures for it and `sweep report`;
the numbers come from `measures.spatial`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from truckride_sweep.measures.spatial import (
    aggregate_force,
    fleet_aggregate,
    independent_r_sd,
    percentile_ratio,
    repeatability,
)
from truckride_sweep.sweep.figures import new_figure
from truckride_sweep.sweep.labels import fmt_x, level_label
from truckride_sweep.sweep.results import slug

#: Lags of the autocorrelations in Bartlett's bound for independent patterns, at most this
#: many metres (a few correlation lengths of a tire force at highway speed).
MAX_LAG_M = 20.0
_AXLE_RE = re.compile(r"^axle(\d+)(?:_(left|right))?$")
#: Order of the wheel paths of a 3-D job (None: the pitch plane's single path).
_PATH_ORDER = {None: 0, "left": 1, "right": 2}


@dataclass
class FleetResult:
    """What `group_fleet` found for one group."""

    #: One row per road (in 3-D per road and wheel path, ``wheel``; None in the pitch
    #: plane): jobs, bins, length, the fleet's 95th-percentile ratio, WSF and
    #: concentration (95th percentile over the mean).
    fleet: pd.DataFrame
    #: The fleet aggregate force along each road over its static value: road, x_m,
    #: aggregate_ratio.
    along: pd.DataFrame
    #: Repeatability of pairs of jobs that differ in one factor (axis or zip group).
    pairs: pd.DataFrame
    #: Factors of the pairs, in order, with their level order: name -> (axes, levels).
    factors: dict[str, tuple[tuple[str, ...], list[tuple[Any, ...]]]] = field(
        default_factory=dict)


def axle_order(names) -> list[str]:
    """Axle names ``axle1..axleN`` (in 3-D ``axle1_left, axle1_right, ..``) in number
    order."""
    def key(a):
        m = _AXLE_RE.match(a)
        return int(m.group(1)), _PATH_ORDER[m.group(2)]
    return sorted(set(names), key=key)


def path_of(name: str) -> str | None:
    """The wheel path of a pattern column (``axle2_left`` -> ``"left"``; ``axle2`` -> None)."""
    return _AXLE_RE.match(name).group(2)


def road_label(row) -> str:
    """A fleet row's road, with its wheel path in 3-D: ``medium-2t (left wheel path)``."""
    wheel = row.get("wheel")
    return str(row["road"]) if wheel is None or pd.isna(wheel) else (
        f"{row['road']} ({wheel} wheel path)")


def _paths(columns) -> list[str | None]:
    """The wheel paths among a pattern's columns, in order."""
    return sorted({path_of(c) for c in columns}, key=_PATH_ORDER.__getitem__)


def _path_aggregate(pattern: np.ndarray, columns) -> np.ndarray:
    """The aggregate force of a pattern (rows: its columns) with each wheel path summed over
    its own wheels and the paths one after the other (pooled)."""
    cols = list(columns)
    return np.concatenate([aggregate_force(pattern[[path_of(c) == w for c in cols]])
                           for w in _paths(cols)])


def job_weights(df: pd.DataFrame, weights: dict[str, list] | None) -> np.ndarray:
    """Weight of each job (row of `df`): the product of the weights of its levels of every
    weighted axis (``[fleet] weights``, stored as ``{axis: [[value, weight], ...]}``); 1 for
    every job without weights. Not normalised."""
    w = np.ones(len(df))
    for axis, pairs in (weights or {}).items():
        if axis not in df.columns:
            continue
        col = df[axis].to_numpy()
        factor = np.full(len(df), np.nan)
        for value, weight in pairs:
            if isinstance(value, str):
                hit = col == value
            else:
                hit = pd.to_numeric(pd.Series(col), errors="coerce").to_numpy() == float(value)
            factor[hit] = float(weight)
        w *= factor
    return w


def _patterns(spatial: pd.DataFrame, bin_m: float) -> dict[str, pd.DataFrame]:
    """job_id -> its forces on the road grid, bins (index k) by axles (columns; in 3-D by
    wheels, ``axle1_left`` ...)."""
    s = spatial.assign(k=np.rint(spatial["x_m"].to_numpy() / bin_m - 0.5).astype(np.int64))
    if "wheel" in s.columns and s["wheel"].notna().any():
        wheel = s["wheel"].astype(object)
        s = s.assign(axle=np.where(wheel.notna(), s["axle"] + "_" + wheel.fillna(""),
                                   s["axle"]))
    out = {}
    for jid, g in s.groupby("job_id", sort=False):
        wide = g.pivot(index="k", columns="axle", values="force_n")
        out[str(jid)] = wide[axle_order(wide.columns)].sort_index()
    return out


def _common(patterns: list[pd.DataFrame]) -> pd.Index:
    """Bins where every pattern has every axle."""
    idx = None
    for p in patterns:
        k = p.dropna().index
        idx = k if idx is None else idx.intersection(k)
    return idx.sort_values()


def group_fleet(df: pd.DataFrame, spatial: pd.DataFrame, factors: list[tuple[str, ...]],
                weights: dict[str, list] | None = None) -> FleetResult | None:
    """Fleet tables of one group.

    Parameters
    ----------
    df : DataFrame
        The group's successful jobs: metrics rows with ``spatial_bin_m``, ``road_sha256``,
        ``road``, ``static_load_axle<k>_n`` and the group's axes.
    spatial : DataFrame
        Rows of ``spatial.parquet`` (at least those of the jobs of `df`).
    factors : list of tuple of str
        The group's crossed factors (zipped axes together); pairs differ in one of them.
    weights : dict, optional
        ``[fleet] weights`` of the group.

    Returns None when no job of `df` has forces along the road.
    """
    if df.empty or "spatial_bin_m" not in df.columns:
        return None
    spatial = spatial[spatial["job_id"].isin(df["job_id"])]
    if spatial.empty:
        return None
    bin_m = float(df["spatial_bin_m"].iloc[0])
    patterns = _patterns(spatial, bin_m)
    df = df[df["job_id"].isin(patterns)].reset_index(drop=True)
    w_all = job_weights(df, weights)
    fleet_rows, along = [], []
    for sha, jobs in df.groupby("road_sha256", sort=False):
        ids = list(jobs["job_id"])
        w = w_all[jobs.index.to_numpy()]
        k = _common([patterns[j] for j in ids])
        road = str(jobs["road"].iloc[0])
        if k.size == 0 or not np.all(np.isfinite(w)) or w.sum() <= 0:
            continue
        # Each wheel path (in 3-D; the pitch plane has one) is a line of the pavement of its
        # own: its fleet aggregate sums the wheels that run on it.
        for path in _paths(c for j in ids for c in patterns[j].columns):
            cols = [[c for c in patterns[j].columns if path_of(c) == path] for j in ids]
            forces = [patterns[j].loc[k, c].to_numpy().T for j, c in zip(ids, cols,
                                                                         strict=True)]
            statics = [_statics(jobs.loc[i], c) for i, c in zip(jobs.index, cols,
                                                                strict=True)]
            agg, static = fleet_aggregate(forces, statics, w)
            ratio = agg / static
            fleet_rows.append({
                "road": road, "road_sha256": sha, "wheel": path, "n_jobs": len(ids),
                "weights": "equal" if not weights else "[fleet] weights",
                "n_bins": int(k.size), "x_from_m": float(k[0] * bin_m),
                "x_to_m": float((k[-1] + 1) * bin_m),
                "aggregate_p95_ratio": percentile_ratio(agg, static),
                "wsf_road": float(ratio.mean()),
                "p95_over_mean": float(np.percentile(agg, 95.0) / agg.mean()),
                "x_peak_m": float((k[int(np.argmax(agg))] + 0.5) * bin_m),
            })
            along.append(pd.DataFrame({"road": road, "wheel": path,
                                       "x_m": (k.to_numpy() + 0.5) * bin_m,
                                       "aggregate_ratio": ratio}))
    pairs, factor_levels = _pairs(df, patterns, factors, bin_m)
    return FleetResult(
        fleet=pd.DataFrame(fleet_rows),
        along=pd.concat(along, ignore_index=True) if along else pd.DataFrame(
            columns=["road", "wheel", "x_m", "aggregate_ratio"]),
        pairs=pairs, factors=factor_levels)


def _statics(row: pd.Series, axles) -> np.ndarray:
    return np.array([float(row[f"static_load_{a}_n"]) for a in axles])


def _pairs(df: pd.DataFrame, patterns: dict[str, pd.DataFrame],
           factors: list[tuple[str, ...]], bin_m: float):
    """Repeatability of every two jobs that differ in one factor, on one road, the others
    (and the replicate) equal: of their aggregate forces and of each axle's force."""
    rows = []
    levels_of: dict[str, tuple[tuple[str, ...], list[tuple[Any, ...]]]] = {}
    names = [n for f in factors for n in f]
    extra = ["road_sha256"] + (["replicate"] if "replicate" in df.columns else [])
    max_lag = max(1, int(MAX_LAG_M / bin_m))
    for f in factors:
        levels = list(dict.fromkeys(map(tuple, df[list(f)].itertuples(index=False))))
        if len(levels) < 2:
            continue
        label = "+".join(f)
        levels_of[label] = (f, levels)
        others = [n for n in names if n not in f]
        keys = others + extra
        for ctx, sel in df.groupby(keys, sort=False, dropna=False):
            ctx = ctx if isinstance(ctx, tuple) else (ctx,)
            by_level = {}
            for _, r in sel.iterrows():
                by_level.setdefault(tuple(r[n] for n in f), []).append(r["job_id"])
            ctx_label = ", ".join(f"{n}={fmt_x(n, v)}" for n, v in zip(others, ctx,
                                                                        strict=False))
            for i, a in enumerate(levels):
                for b in levels[i + 1:]:
                    if len(by_level.get(a, [])) != 1 or len(by_level.get(b, [])) != 1:
                        continue
                    ja, jb = by_level[a][0], by_level[b][0]
                    pa, pb = patterns[ja], patterns[jb]
                    k = _common([pa, pb])
                    if k.size < 4:
                        continue
                    fa, fb = pa.loc[k].to_numpy().T, pb.loc[k].to_numpy().T
                    aa = _path_aggregate(fa, pa.columns)
                    ab = _path_aggregate(fb, pb.columns)
                    if aa.shape != ab.shape:
                        continue  # a pitch-plane job beside a 3-D one: no common pattern
                    row = {"axis": label, "context": ctx_label,
                           "road": str(sel["road"].iloc[0]),
                           "level_a": level_label(f, a), "level_b": level_label(f, b),
                           "job_a": ja, "job_b": jb, "rank_a": i,
                           "rank_b": levels.index(b), "n_bins": int(k.size),
                           "r_aggregate": repeatability(aa, ab)}
                    for j, axle in enumerate(pa.columns):
                        if axle in pb.columns:
                            row[f"r_{axle}"] = repeatability(fa[j], fb[j])
                    row["r_sd_independent"] = independent_r_sd(aa, ab, max_lag)
                    rows.append(row)
    return pd.DataFrame(rows), levels_of


# --------------------------------------------------------------------------- figures
def fleet_figures(result: FleetResult, gname: str) -> dict[str, Any]:
    """Matplotlib figures: ``spatial_aggregate_<road>`` (the fleet aggregate force along the
    road over its static value, with the static level and the 95th percentile marked) and
    ``spatial_repeatability_<axis>`` (repeatability against each factor's levels, each job
    against the factor's first level, with Bartlett's band for independent patterns). A road
    with several realizations (replicates) is drawn for its first; the repeatability of
    replicates is their mean."""
    out: dict[str, Any] = {}
    along_path = result.along["wheel"].fillna("").astype(str)
    for _, f in result.fleet.drop_duplicates(["road", "wheel"]).iterrows():
        path = "" if pd.isna(f["wheel"]) else str(f["wheel"])
        a = result.along[(result.along["road"] == f["road"]) & (along_path == path)]
        a = a.iloc[:int(f["n_bins"])]  # the first realization's bins
        fig = new_figure(11, 3.8)
        ax = fig.subplots()
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.15, top=0.86)
        ax.plot(a["x_m"], a["aggregate_ratio"], lw=0.9, color="C0",
                label="fleet aggregate force / static")
        ax.axhline(1.0, color="k", lw=1.0, ls="--", label="static level (1)")
        ax.axhline(f["aggregate_p95_ratio"], color="C3", lw=1.0, ls=":",
                   label=f"95th percentile ({f['aggregate_p95_ratio']:.3g})")
        ax.set_xlabel("position along the road (m)")
        ax.set_ylabel("sum of F^4 / static (1)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
        on = f", {path} wheel path" if path else ""
        fig.suptitle(f"{gname}: aggregate fourth-power force along road {f['road']}{on} "
                     f"({int(f['n_jobs'])} jobs, {f['weights']} weights)")
        out[f"spatial_aggregate_{slug(f['road'])}{'_' + path if path else ''}"] = fig
    p = result.pairs
    for label, (names, levels) in result.factors.items():
        sel = p[(p["axis"] == label) & (p["rank_a"] == 0)] if len(p) else p
        if sel.empty:
            continue
        fig = new_figure(10, 4.2)
        ax = fig.subplots()
        fig.subplots_adjust(left=0.08, right=0.6, bottom=0.15, top=0.86)
        numeric = len(names) == 1 and all(isinstance(lv[0], (int, float, np.number))
                                          for lv in levels)
        xs = [float(lv[0]) for lv in levels] if numeric else list(range(len(levels)))
        for ctx, g in sel.groupby(["context", "road"], sort=False):
            ys = [1.0] + [np.nan] * (len(levels) - 1)
            for rank, r in g.groupby("rank_b")["r_aggregate"].mean().items():
                ys[int(rank)] = r
            ax.plot(xs, ys, marker="o", lw=1.0, label=", ".join(c for c in ctx if c))
        band = 2.0 * float(np.nanmedian(sel["r_sd_independent"]))
        ax.axhspan(-band, band, color="0.85", zorder=0,
                   label=f"independent patterns (±2 sd = ±{band:.2g})")
        ax.set_ylim(-0.5 if float(sel["r_aggregate"].min()) > -0.4 else -1.05, 1.05)
        if not numeric:
            ax.set_xticks(xs, [level_label(names, lv) for lv in levels], rotation=20,
                          fontsize=8)
        ax.set_xlabel(("+".join(names)) + f" (reference: {level_label(names, levels[0])})")
        ax.set_ylabel("repeatability r of the aggregate force (1)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
        fig.suptitle(f"{gname}: spatial repeatability against {label}")
        out[f"spatial_repeatability_{slug(label)}"] = fig
    return out


def fleet_note(gname: str, result: FleetResult) -> str:
    """One line per road for the terminal: the fleet's ratio and the repeatability range."""
    parts = []
    fl = result.fleet
    if len(fl) > 3:
        r = fl["aggregate_p95_ratio"]
        parts.append(f"{len(fl)} roads (realizations): 95th percentile of the fleet aggregate "
                     f"force {r.min():.3g} to {r.max():.3g} x static")
        fl = fl.iloc[:0]
    for _, f in fl.iterrows():
        parts.append(f"{road_label(f)}: 95th percentile of the fleet aggregate force "
                     f"{f['aggregate_p95_ratio']:.3g} x static over "
                     f"{f['x_to_m'] - f['x_from_m']:.0f} m ({int(f['n_jobs'])} jobs), "
                     f"WSF {f['wsf_road']:.3g}")
    if len(result.pairs):
        r = result.pairs["r_aggregate"]
        parts.append(f"repeatability between jobs {r.min():.2f} to {r.max():.2f} "
                     f"({len(r)} pairs)")
    return f"{gname}: " + "; ".join(parts) + "."

